"""Taking control, streaming setpoints, handing back: one state machine per autopilot.

The commander is synchronous and clock-injected: the daemon feeds it heartbeats and the
planner's wish (``want`` + target), and sends the messages it returns. That keeps every
transition testable without sockets.

States (:class:`Control`): IDLE -> (PX4: PRESTREAM ->) TAKING_OVER -> ACTIVE -> HANDING_BACK
-> IDLE. Anyone else changing the mode while we are in control -> OVERRIDDEN: we stop at once
and stay out until the conflict is over. A mode change the autopilot never confirms -> FAILED.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from companion.flavours import VELOCITY_YAW_MASK, Flavour


class Control(str, enum.Enum):
    IDLE = "idle"
    PRESTREAM = "prestream"
    TAKING_OVER = "taking-over"
    ACTIVE = "active"
    HANDING_BACK = "handing-back"
    OVERRIDDEN = "overridden"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class Target:
    """What to fly: paper heading (rad, CCW from east), speed (m/s), climb (m/s, up)."""

    heading_rad: float
    speed_m_s: float
    climb_m_s: float = 0.0

    @property
    def course_deg(self) -> float:
        return math.degrees(math.pi / 2 - self.heading_rad) % 360.0

    def velocity_ned(self) -> tuple[float, float, float]:
        return (self.speed_m_s * math.sin(self.heading_rad),
                self.speed_m_s * math.cos(self.heading_rad), -self.climb_m_s)


@dataclass
class Event:
    """Something people should hear about (becomes a STATUSTEXT and a log line)."""

    severity: int
    text: str


class Commander:
    """Mode take-over and hand-back plus setpoint messages for one autopilot."""

    def __init__(self, flavour: Flavour, target_sysid: int, target_compid: int,
                 cfg: dict[str, Any]) -> None:
        self.flavour = flavour
        self.sysid, self.compid = target_sysid, target_compid
        self.cfg = cfg
        self.state = Control.IDLE
        self.mode: int | None = None          # the autopilot's custom_mode, from HEARTBEAT
        self.handback_mode: int | None = None  # the mode we took over from
        self.target: Target | None = None
        self._since = 0.0
        self._tries = 0
        self.setpoints_sent = 0
        self._resume_handback: int | None = None  # hand-back mode kept across a link loss
        self.takeovers = 0   # completed: the autopilot confirmed our mode
        self.handbacks = 0   # completed: the autopilot confirmed the mode we handed back
        self.events: list[Event] = []
        self.armed = True  # from HEARTBEAT base_mode (issue 7: no take-over when disarmed)

    def __repr__(self) -> str:
        return (f"<Commander {self.flavour.kind.value} {self.state.value} "
                f"mode={self._name(self.mode)} handback={self._name(self.handback_mode)}>")

    def _name(self, mode: int | None) -> str:
        return "-" if mode is None else self.flavour.mode_name(mode)

    @property
    def avoid_mode(self) -> int:
        return self.flavour.modes[self.flavour.avoid_mode]

    @property
    def streaming(self) -> bool:
        """Whether setpoints should flow now."""
        return self.state in (Control.PRESTREAM, Control.TAKING_OVER, Control.ACTIVE)

    def _go(self, state: Control, now: float) -> None:
        self.state, self._since, self._tries = state, now, 0

    def _say(self, severity: int, text: str) -> None:
        self.events.append(Event(severity, text))

    # -- inputs -------------------------------------------------------------------------------
    def on_heartbeat(self, custom_mode: int, now: float) -> list[Any]:
        """The autopilot's mode as its HEARTBEAT reports it."""
        self.mode = custom_mode
        if self.state is Control.TAKING_OVER and custom_mode == self.avoid_mode:
            self._go(Control.ACTIVE, now)
            self.takeovers += 1
            self._say(M.MAV_SEVERITY_WARNING, f"evoguard: avoiding traffic in "
                      f"{self.flavour.avoid_mode}, from {self._name(self.handback_mode)}")
        elif self.state is Control.ACTIVE and custom_mode != self.avoid_mode:
            self._go(Control.OVERRIDDEN, now)
            self.target = None
            self._say(M.MAV_SEVERITY_CRITICAL, f"evoguard: mode changed to "
                      f"{self._name(custom_mode)} by someone else; stopped commanding")
        elif self.state is Control.HANDING_BACK and custom_mode == self.handback_mode:
            self._go(Control.IDLE, now)
            self.handbacks += 1
            self._say(M.MAV_SEVERITY_NOTICE, f"evoguard: clear of traffic, control handed back "
                      f"({self._name(custom_mode)})")
        return []

    def update(self, want: bool, target: Target | None, now: float) -> list[Any]:
        """One tick: the planner wants control (with ``target``) or not. Returns messages."""
        if want and target is not None:
            self.target = target
        step = {Control.IDLE: self._idle, Control.PRESTREAM: self._prestream,
                Control.TAKING_OVER: self._taking_over, Control.ACTIVE: self._active,
                Control.HANDING_BACK: self._handing_back, Control.OVERRIDDEN: self._stand_by,
                Control.FAILED: self._stand_by}[self.state]
        return step(want, now)

    def link_lost(self, now: float) -> None:
        """The link went silent: stop streaming and let the autopilot's failsafe act."""
        if self.state in (Control.PRESTREAM, Control.TAKING_OVER, Control.ACTIVE,
                          Control.HANDING_BACK):
            self._say(M.MAV_SEVERITY_CRITICAL, "evoguard: autopilot link lost while in "
                      "control; the autopilot's own failsafe applies")
            self._go(Control.FAILED, now)
            self._resume_handback = self.handback_mode

    def link_restored(self, now: float) -> None:
        """The link is back: ready to take control again; a later hand-back still returns to
        the mode we first took over from (not the failsafe mode the autopilot chose)."""
        if self.state is Control.FAILED and self._resume_handback is not None:
            self._say(M.MAV_SEVERITY_WARNING, "evoguard: autopilot link back")
            self._go(Control.IDLE, now)

    # -- states ---------------------------------------------------------------------------------
    def _idle(self, want: bool, now: float) -> list[Any]:
        if not want or self.mode is None or not self.armed:
            return []
        self.handback_mode = self.mode
        resumed = self._resume_handback is not None
        if resumed:
            self.handback_mode, self._resume_handback = self._resume_handback, None
        if self.mode == self.avoid_mode:  # already in GUIDED/OFFBOARD: nothing to switch
            # Issue 7: after a link loss the vehicle may still be in the mode we put it in
            # (ArduPilot GUIDED stays; PX4 before COM_OF_LOSS_T): that control is ours, and we
            # still hand back to the mode we first took over from.
            if not resumed:
                self.handback_mode = None
            self._go(Control.ACTIVE, now)
            return []
        if self.flavour.kind.value == "px4":
            self._go(Control.PRESTREAM, now)
            return []
        self._go(Control.TAKING_OVER, now)
        return [self.set_mode(self.avoid_mode)]

    def _prestream(self, want: bool, now: float) -> list[Any]:
        if not want:
            self._go(Control.IDLE, now)
            return []
        if now - self._since >= self.cfg["prestream_s"]:
            self._go(Control.TAKING_OVER, now)
            return [self.set_mode(self.avoid_mode)]
        return []

    def _taking_over(self, want: bool, now: float) -> list[Any]:
        if now - self._since < self.cfg["mode_timeout_s"]:
            return []
        if self._tries >= self.cfg["mode_retries"]:
            self._go(Control.FAILED, now)
            self._say(M.MAV_SEVERITY_ERROR, f"evoguard: autopilot refused "
                      f"{self.flavour.avoid_mode}; not in control")
            return []
        self._tries += 1
        self._since = now
        return [self.set_mode(self.avoid_mode)]

    def _active(self, want: bool, now: float) -> list[Any]:
        if want:
            self._since = now
            return []
        if now - self._since < self.cfg.get("clear_hold_s", 0.0):
            return []
        if self.handback_mode is None:  # we never switched: just stop streaming
            self._go(Control.IDLE, now)
            return []
        self._go(Control.HANDING_BACK, now)
        return [self.set_mode(self.handback_mode)]

    def _handing_back(self, want: bool, now: float) -> list[Any]:
        if now - self._since < self.cfg["mode_timeout_s"]:
            return []
        if self._tries >= self.cfg["mode_retries"]:
            self._go(Control.FAILED, now)
            self._say(M.MAV_SEVERITY_ERROR, "evoguard: could not hand control back")
            return []
        self._tries += 1
        self._since = now
        return [self.set_mode(self.handback_mode)]

    def _stand_by(self, want: bool, now: float) -> list[Any]:
        if not want:  # the conflict is over: ready for the next one
            self._go(Control.IDLE, now)
        return []

    # -- messages -----------------------------------------------------------------------------
    def set_mode(self, custom_mode: int) -> Any:
        p1, p2, p3 = self.flavour.do_set_mode_params(custom_mode)
        return M.MAVLink_command_long_message(self.sysid, self.compid, M.MAV_CMD_DO_SET_MODE, 0,
                                              p1, p2, p3, 0, 0, 0, 0)

    def setpoint(self, time_boot_ms: int) -> Any | None:
        """The setpoint to stream now (None when not streaming or no target)."""
        if not self.streaming or self.target is None:
            return None
        t = self.target
        self.setpoints_sent += 1
        if self.flavour.takes_heading_command:
            return M.MAVLink_command_int_message(
                self.sysid, self.compid, M.MAV_FRAME_GLOBAL, M.MAV_CMD_GUIDED_CHANGE_HEADING,
                0, 0, float(M.HEADING_TYPE_COURSE_OVER_GROUND), float(t.course_deg), 0.0, 0.0,
                0, 0, 0.0)
        vn, ve, vd = t.velocity_ned()
        yaw = math.radians(t.course_deg)
        if yaw > math.pi:
            yaw -= 2 * math.pi
        return M.MAVLink_set_position_target_local_ned_message(
            time_boot_ms & 0xFFFFFFFF, self.sysid, self.compid, M.MAV_FRAME_LOCAL_NED,
            VELOCITY_YAW_MASK, 0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, yaw, 0.0)
