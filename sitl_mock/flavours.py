"""Autopilot flavours: what the heartbeat says and how each encodes its flight modes.

A mode has a flavour-specific name and number and a *behaviour* the vehicle model carries out
(``Behaviour``). ArduPilot puts the mode number itself in ``custom_mode``; PX4 packs
``main_mode << 16 | sub_mode << 24``, and DO_SET_MODE carries main in param2, sub in param3.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass

from sitl_mock import response
from sitl_mock.wire import M


class Behaviour(enum.Enum):
    """What the vehicle does in a mode."""

    HOLD = "hold"            # stop and hover (plane: circle)
    GUIDED = "guided"        # follow external setpoints (ArduPilot GUIDED, PX4 OFFBOARD)
    MISSION = "mission"      # fly the mission items
    RTL = "rtl"              # fly home, then land
    LAND = "land"            # descend and disarm on touchdown
    TAKEOFF = "takeoff"      # climb to the takeoff altitude, then hold
    MANUAL = "manual"        # no pilot here: keeps current velocity (for completeness)


@dataclass(frozen=True, slots=True)
class Mode:
    name: str
    custom_mode: int
    behaviour: Behaviour


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


_PX4_MODES = (
    Mode("MANUAL", _px4(1), Behaviour.MANUAL),
    Mode("ALTCTL", _px4(2), Behaviour.HOLD),
    Mode("POSCTL", _px4(3), Behaviour.HOLD),
    Mode("AUTO.READY", _px4(4, 1), Behaviour.HOLD),
    Mode("AUTO.TAKEOFF", _px4(4, 2), Behaviour.TAKEOFF),
    Mode("HOLD", _px4(4, 3), Behaviour.HOLD),          # AUTO.LOITER
    Mode("MISSION", _px4(4, 4), Behaviour.MISSION),
    Mode("RTL", _px4(4, 5), Behaviour.RTL),
    Mode("LAND", _px4(4, 6), Behaviour.LAND),
    Mode("ACRO", _px4(5), Behaviour.MANUAL),
    Mode("OFFBOARD", _px4(6), Behaviour.GUIDED),
    Mode("STABILIZED", _px4(7), Behaviour.MANUAL),
)

_COPTER_MODES = (
    Mode("STABILIZE", 0, Behaviour.MANUAL), Mode("ACRO", 1, Behaviour.MANUAL),
    Mode("ALT_HOLD", 2, Behaviour.HOLD), Mode("AUTO", 3, Behaviour.MISSION),
    Mode("GUIDED", 4, Behaviour.GUIDED), Mode("LOITER", 5, Behaviour.HOLD),
    Mode("RTL", 6, Behaviour.RTL), Mode("CIRCLE", 7, Behaviour.HOLD),
    Mode("LAND", 9, Behaviour.LAND), Mode("POSHOLD", 16, Behaviour.HOLD),
    Mode("BRAKE", 17, Behaviour.HOLD), Mode("AVOID_ADSB", 19, Behaviour.GUIDED),
    Mode("SMART_RTL", 21, Behaviour.RTL), Mode("FOLLOW", 23, Behaviour.GUIDED),
)

_PLANE_MODES = (
    Mode("MANUAL", 0, Behaviour.MANUAL), Mode("CIRCLE", 1, Behaviour.HOLD),
    Mode("STABILIZE", 2, Behaviour.MANUAL), Mode("FBWA", 5, Behaviour.MANUAL),
    Mode("CRUISE", 7, Behaviour.MANUAL), Mode("AUTO", 10, Behaviour.MISSION),
    Mode("RTL", 11, Behaviour.RTL), Mode("LOITER", 12, Behaviour.HOLD),
    Mode("TAKEOFF", 13, Behaviour.TAKEOFF), Mode("AVOID_ADSB", 14, Behaviour.GUIDED),
    Mode("GUIDED", 15, Behaviour.GUIDED), Mode("QLAND", 20, Behaviour.LAND),
)


@dataclass(frozen=True)
class Flavour:
    """One autopilot and frame: heartbeat identity, mode table, start modes, param encoding."""

    autopilot: str            # "px4" | "ardupilot"
    frame: str                # "copter" | "plane"
    modes: tuple[Mode, ...]

    @property
    def mav_autopilot(self) -> int:
        return M.MAV_AUTOPILOT_PX4 if self.autopilot == "px4" else M.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def mav_type(self) -> int:
        return M.MAV_TYPE_QUADROTOR if self.frame == "copter" else M.MAV_TYPE_FIXED_WING

    @property
    def response(self) -> response.Response | None:
        """How this autopilot follows a velocity setpoint, fitted to its SITL (issue 11;
        sitl_mock/response.py); None for planes (no velocity setpoints: GUIDED slews)."""
        return response.for_autopilot(self.autopilot) if self.frame == "copter" else None

    def by_name(self, name: str) -> Mode:
        for m in self.modes:
            if m.name == name:
                return m
        raise KeyError(name)

    def by_custom_mode(self, custom_mode: int) -> Mode | None:
        return next((m for m in self.modes if m.custom_mode == custom_mode), None)

    def from_do_set_mode(self, p1: float, p2: float, p3: float) -> Mode | None:
        """The mode a MAV_CMD_DO_SET_MODE asks for, or None if it names none of ours."""
        if not int(p1) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        if self.autopilot == "px4":
            return self.by_custom_mode(_px4(int(p2), int(p3)))
        return self.by_custom_mode(int(p2))

    def mode_for(self, behaviour: Behaviour) -> Mode:
        """The mode this flavour enters for a behaviour (failsafes, mission end, takeoff)."""
        names = {("px4", Behaviour.HOLD): "HOLD", ("px4", Behaviour.GUIDED): "OFFBOARD",
                 ("px4", Behaviour.MISSION): "MISSION", ("px4", Behaviour.RTL): "RTL",
                 ("px4", Behaviour.LAND): "LAND", ("px4", Behaviour.TAKEOFF): "AUTO.TAKEOFF"}
        if self.autopilot == "px4":
            return self.by_name(names[("px4", behaviour)])
        plane = {Behaviour.HOLD: "LOITER", Behaviour.GUIDED: "GUIDED", Behaviour.MISSION: "AUTO",
                 Behaviour.RTL: "RTL", Behaviour.LAND: "QLAND", Behaviour.TAKEOFF: "TAKEOFF"}
        copter = {Behaviour.HOLD: "LOITER", Behaviour.GUIDED: "GUIDED",
                  Behaviour.MISSION: "AUTO", Behaviour.RTL: "RTL", Behaviour.LAND: "LAND",
                  Behaviour.TAKEOFF: "GUIDED"}
        return self.by_name((plane if self.frame == "plane" else copter)[behaviour])

    def encode_param(self, value: float, param_type: int) -> float:
        """PARAM_VALUE's float field: PX4 packs integers bytewise, ArduPilot casts."""
        if self.autopilot == "px4" and param_type != M.MAV_PARAM_TYPE_REAL32:
            return struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return float(value)

    def decode_param(self, raw: float, param_type: int) -> float:
        """Inverse of :meth:`encode_param` for PARAM_SET."""
        if self.autopilot == "px4" and param_type != M.MAV_PARAM_TYPE_REAL32:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)


def flavour(autopilot: str, frame: str) -> Flavour:
    """The flavour for an autopilot ("px4" | "ardupilot") and frame ("copter" | "plane")."""
    if autopilot not in ("px4", "ardupilot"):
        raise ValueError(f"autopilot: must be px4 or ardupilot, got {autopilot!r}")
    if frame not in ("copter", "plane"):
        raise ValueError(f"frame: must be copter or plane, got {frame!r}")
    if autopilot == "px4":
        return Flavour(autopilot, frame, _PX4_MODES)
    return Flavour(autopilot, frame, _PLANE_MODES if frame == "plane" else _COPTER_MODES)
