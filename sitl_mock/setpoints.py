"""Setpoints as ArduPilot GUIDED and PX4 OFFBOARD take them.

``parse_local`` / ``parse_global`` turn SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT into a
:class:`Target` or a :class:`Rejected` with the reason the real autopilot would give:

- ArduPilot: frames LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED (global: GLOBAL,
  RELATIVE_ALT, TERRAIN_ALT and their _INT twins); a yaw-only mask is invalid; FORCE_SET with
  acceleration is invalid. Velocity targets stop after ``GUID_TIMEOUT`` (3 s); positions do not.
- PX4: frames LOCAL_NED and BODY_NED only (global: GLOBAL_INT, RELATIVE_ALT_INT); FORCE_SET is
  rejected; position, velocity and their combination (acceleration fields are not modelled).
  OFFBOARD needs a stream of >= 2 Hz before it is entered (:class:`StreamMonitor`).

Acceleration-only setpoints are accepted by both autopilots but not modelled by the mock: they
are rejected with that reason, so a test sees it rather than a silent no-op.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from sitl_mock.geo import Origin
from sitl_mock.wire import M

POS_IGNORE = 0x7
VEL_IGNORE = 0x38
ACC_IGNORE = 0x1C0
FORCE_SET = 0x200
YAW_IGNORE = 0x400
YAW_RATE_IGNORE = 0x800

_AP_LOCAL = {M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
             M.MAV_FRAME_BODY_OFFSET_NED}
_PX4_LOCAL = {M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED}
_AP_GLOBAL = {0, 3, 10, 5, 6, 11}   # GLOBAL, RELATIVE_ALT, TERRAIN_ALT and their _INT twins
_PX4_GLOBAL = {5, 6}                # GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT
_BODY = {M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED}


@dataclass(frozen=True, slots=True)
class Target:
    """A setpoint in the local plane: position (east, north, up; m) and/or velocity NED (m/s)."""

    t_s: float
    east_m: float | None = None
    north_m: float | None = None
    up_m: float | None = None
    vn_m_s: float | None = None
    ve_m_s: float | None = None
    vd_m_s: float | None = None
    yaw_rad: float | None = None        # NED yaw: clockwise from north
    yaw_rate_rad_s: float | None = None

    @property
    def has_position(self) -> bool:
        return self.east_m is not None

    @property
    def has_velocity(self) -> bool:
        return self.vn_m_s is not None


@dataclass(frozen=True, slots=True)
class Rejected:
    reason: str


@dataclass(frozen=True, slots=True)
class Pose:
    """What a body or offset frame needs of the vehicle: position (E, N, up) and yaw (NED)."""

    east_m: float
    north_m: float
    up_m: float
    yaw_rad: float


def _check_mask(mask: int, autopilot: str) -> Rejected | None:
    pos, vel, acc = not mask & POS_IGNORE, not mask & VEL_IGNORE, not mask & ACC_IGNORE
    if mask & FORCE_SET and (autopilot == "px4" or acc):
        return Rejected("FORCE_SET is not supported")
    if not (pos or vel or acc):
        return Rejected("yaw-only setpoint is invalid (position, velocity and acceleration "
                        "all ignored)")
    if acc and not (pos or vel):
        return Rejected("acceleration-only setpoints are not modelled by sitl_mock")
    return None


def _yaws(msg, mask: int, pose: Pose, body: bool) -> tuple[float | None, float | None]:
    yaw = None if mask & YAW_IGNORE else float(msg.yaw) + (pose.yaw_rad if body else 0.0)
    rate = None if mask & YAW_RATE_IGNORE else float(msg.yaw_rate)
    return yaw, rate


def _rotate(fwd: float, right: float, yaw_rad: float) -> tuple[float, float]:
    """Body (forward, right) -> (north, east) for a NED yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return fwd * c - right * s, fwd * s + right * c


def parse_local(msg, autopilot: str, pose: Pose, t_s: float) -> Target | Rejected:
    """SET_POSITION_TARGET_LOCAL_NED -> Target, or the reason the autopilot would refuse it."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    if frame not in (_PX4_LOCAL if autopilot == "px4" else _AP_LOCAL):
        return Rejected(f"unsupported coordinate frame {frame}")
    bad = _check_mask(mask, autopilot)
    if bad:
        return bad
    values = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
    if not all(math.isfinite(v) for v in values):
        return Rejected("non-finite position or velocity")
    body = frame in _BODY
    yaw, rate = _yaws(msg, mask, pose, body)
    kw: dict[str, float | None] = {"yaw_rad": yaw, "yaw_rate_rad_s": rate}
    if not mask & POS_IGNORE:
        n, e = (msg.x, msg.y)
        if body:
            n, e = _rotate(msg.x, msg.y, pose.yaw_rad)
        if frame in (M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED,
                     M.MAV_FRAME_BODY_NED):
            kw.update(east_m=pose.east_m + e, north_m=pose.north_m + n, up_m=pose.up_m - msg.z)
        else:
            kw.update(east_m=e, north_m=n, up_m=-msg.z)
    if not mask & VEL_IGNORE:
        vn, ve = _rotate(msg.vx, msg.vy, pose.yaw_rad) if body else (msg.vx, msg.vy)
        kw.update(vn_m_s=vn, ve_m_s=ve, vd_m_s=float(msg.vz))
    return Target(t_s, **kw)


def parse_global(msg, autopilot: str, pose: Pose, origin: Origin, home_up_m: float,
                 t_s: float) -> Target | Rejected:
    """SET_POSITION_TARGET_GLOBAL_INT -> Target (positions converted through the origin)."""
    frame, mask = int(msg.coordinate_frame), int(msg.type_mask)
    if frame not in (_PX4_GLOBAL if autopilot == "px4" else _AP_GLOBAL):
        return Rejected(f"unsupported coordinate frame {frame}")
    bad = _check_mask(mask, autopilot)
    if bad:
        return bad
    if not all(math.isfinite(v) for v in (msg.alt, msg.vx, msg.vy, msg.vz)):
        return Rejected("non-finite altitude or velocity")
    yaw, rate = _yaws(msg, mask, pose, False)
    kw: dict[str, float | None] = {"yaw_rad": yaw, "yaw_rate_rad_s": rate}
    if not mask & POS_IGNORE:
        relative = frame in (3, 6, 10, 11)   # terrain taken as relative: flat ground
        alt_amsl = msg.alt + (origin.alt_m + home_up_m if relative else 0.0)
        e, n, u = origin.to_local(msg.lat_int / 1e7, msg.lon_int / 1e7, alt_amsl)
        kw.update(east_m=e, north_m=n, up_m=u)
    if not mask & VEL_IGNORE:
        kw.update(vn_m_s=float(msg.vx), ve_m_s=float(msg.vy), vd_m_s=float(msg.vz))
    return Target(t_s, **kw)


class StreamMonitor:
    """Arrival times of accepted setpoints, to judge PX4's 'stream of at least 2 Hz'."""

    def __init__(self) -> None:
        self._times_s: deque[float] = deque(maxlen=8)

    def note(self, t_s: float) -> None:
        self._times_s.append(t_s)

    def last_s(self) -> float | None:
        return self._times_s[-1] if self._times_s else None

    def streaming(self, now_s: float, min_rate_hz: float = 2.0) -> bool:
        """At least two setpoints in the last second, the newest within 1/min_rate_hz."""
        recent = [t for t in self._times_s if now_s - t <= 1.0]
        return len(recent) >= 2 and now_s - recent[-1] <= 1.0 / min_rate_hz
