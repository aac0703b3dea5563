"""Telling people: COLLISION per threat (rate-limited) and throttled STATUSTEXT.

COLLISION (#247) carries the closest point of approach at current velocities: time to it,
horizontal and vertical miss distance. ``src`` is ADSB (id = ICAO) or MAVLINK_GPS_GLOBAL_INT
(id = sysid); ``action`` says what we do about it.
"""

from __future__ import annotations

import itertools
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
    """One STATUSTEXT, cut to the 50 bytes of its text field (use :func:`statustexts` for
    anything that may be longer)."""
    return M.MAVLink_statustext_message(severity, text.encode("utf-8")[:50], 0, 0)


STATUSTEXT_BYTES = 50
_chunk_ids = itertools.cycle(range(1, 65536))


def statustexts(severity: int, text: str) -> list[Any]:
    """``text`` as STATUSTEXT messages, as MAVLink 2 defines long texts (issue 14: a hand-back
    line was cut to "...control handed back (A"): up to 50 bytes fit one message with
    ``id`` 0; a longer text goes out in 50-byte chunks sharing one non-zero ``id`` with
    ``chunk_seq`` 0, 1, 2...; the last chunk is shorter than 50 bytes (its text ends with the
    NUL that tells a receiver it is the last), so a text of a multiple of 50 bytes gets an
    empty last chunk. QGroundControl and MAVProxy reassemble them; a MAVLink 1 receiver shows
    the chunks one by one."""
    raw = text.encode("utf-8")
    if len(raw) <= STATUSTEXT_BYTES:
        return [M.MAVLink_statustext_message(severity, raw, 0, 0)]
    msg_id = next(_chunk_ids)
    parts = [raw[i:i + STATUSTEXT_BYTES] for i in range(0, len(raw), STATUSTEXT_BYTES)]
    if len(parts[-1]) == STATUSTEXT_BYTES:
        parts.append(b"")
    return [M.MAVLink_statustext_message(severity, part, msg_id, seq)
            for seq, part in enumerate(parts)]
