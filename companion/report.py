"""Telling people: COLLISION per threat (rate-limited) and throttled STATUSTEXT.

COLLISION (#247) carries the closest point of approach at current velocities: time to it,
horizontal and vertical miss distance. ``src`` is ADSB (id = ICAO) or MAVLINK_GPS_GLOBAL_INT
(id = sysid); ``action`` says what we do about it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M


@dataclass(frozen=True, slots=True)
class Cpa:
    """Closest point of approach at constant velocities (s, m)."""

    time_s: float
    horizontal_m: float
    vertical_m: float


def closest_approach(rel_xy: tuple[float, float], rel_v_xy: tuple[float, float],
                     rel_z_m: float, rel_vz_m_s: float) -> Cpa:
    """CPA of an intruder relative to own-ship (positions m, velocities m/s; intruder - own).

    Time is clamped at 0 (an intruder already moving away has its CPA now)."""
    (px, py), (vx, vy) = rel_xy, rel_v_xy
    vv = vx * vx + vy * vy
    t = 0.0 if vv == 0.0 else max(0.0, -(px * vx + py * vy) / vv)
    return Cpa(t, math.hypot(px + vx * t, py + vy * t), abs(rel_z_m + rel_vz_m_s * t))


def collision_message(track_id: str, cpa: Cpa, action: int, threat: int) -> Any:
    """COLLISION for a track id (``ICAO hex`` or ``mav:<sysid>``)."""
    if track_id.startswith("mav:"):
        src, ident = M.MAV_COLLISION_SRC_MAVLINK_GPS_GLOBAL_INT, int(track_id[4:])
    else:
        src, ident = M.MAV_COLLISION_SRC_ADSB, int(track_id, 16)
    return M.MAVLink_collision_message(src, ident, action, threat, min(cpa.time_s, 1e6),
                                       min(cpa.vertical_m, 1e6), min(cpa.horizontal_m, 1e6))


class Throttle:
    """At most one emission per key per ``interval_s`` (the clock is the caller's)."""

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._last: dict[str, float] = {}
        self.suppressed = 0

    def allow(self, key: str, now: float) -> bool:
        last = self._last.get(key)
        if last is not None and now - last < self.interval_s:
            self.suppressed += 1
            return False
        self._last[key] = now
        if len(self._last) > 10_000:  # bounded: forget the oldest keys
            for k in sorted(self._last, key=self._last.__getitem__)[:5_000]:
                del self._last[k]
        return True


def statustext(severity: int, text: str) -> Any:
    """STATUSTEXT, cut to the 50 bytes MAVLink allows."""
    return M.MAVLink_statustext_message(severity, text.encode("utf-8")[:50], 0, 0)
