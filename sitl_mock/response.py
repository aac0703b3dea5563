"""How a real autopilot's velocity controller follows a horizontal velocity setpoint.

Issue 11: the mock used to follow velocity setpoints exactly, so a daemon that commands back
the speed it measures looked fine; on ArduCopter and PX4 SITL that loop decays (6.5 -> 5.5 m/s
in 34 s, 7.6 -> 3.8 m/s in a long crossing). The model here is fitted to both SITLs by
``bench/sitl_response.py`` (figures and commands in docs/sitl_mock.md, "Calibrated to SITL"):

- the setpoint reaches the controller ``delay_s`` late;
- the ground velocity (a vector: a course change is a velocity change, as a copter flies it)
  follows ``ratio`` times the setpoint less ``offset_m_s`` (along it) through two first-order
  lags in parallel, a fast one (``fast_tau_s``) and a slow one (``slow_tau_s``, ``slow_share``
  of the response): PX4 creeps up to its setpoint over seconds (a positive share), ArduCopter
  overshoots by a few per cent and settles back (a negative one);
- the velocity changes by at most ``accel_max_m_s2``.

With ``ratio`` < 1 or an offset, a loop that feeds the measured velocity back loses the shortfall
once per lag time constant, again and again: the decay SITL showed.

Pure: numbers in, numbers out; no clock, no I/O.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Response:
    """A fitted velocity response (s, ratio, m/s^2); ``source`` says where it came from."""

    fast_tau_s: float
    slow_tau_s: float
    slow_share: float
    ratio: float
    accel_max_m_s2: float
    delay_s: float
    #: A constant shortfall (m/s) along the setpoint on top of ``ratio``: ArduCopter's loop lost
    #: ~0.05 m/s each second at 8 m/s and at 4 m/s alike, which a ratio alone cannot give.
    offset_m_s: float = 0.0
    #: Yaw rate in a large yaw change (the 180 deg reversal), from ATTITUDE: measured, not fitted.
    yaw_rate_deg_s: float = 60.0
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("fast_tau_s", "slow_tau_s", "ratio", "accel_max_m_s2", "yaw_rate_deg_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
        if not -1 <= self.slow_share <= 1:
            raise ValueError(f"slow_share: must be in [-1, 1], got {self.slow_share}")
        if not self.delay_s >= 0:
            raise ValueError(f"delay_s: must be >= 0, got {self.delay_s}")
        if not self.offset_m_s >= 0:
            raise ValueError(f"offset_m_s: must be >= 0, got {self.offset_m_s}")

    def steady_m_s(self, speed_m_s: float) -> float:
        """The speed held in the end under a constant setpoint of ``speed_m_s``."""
        return max(self.ratio * speed_m_s - self.offset_m_s, 0.0)


#: The parameters bench/sitl_response.py fits, and the bounds it searches within.
FITTED = ("fast_tau_s", "slow_tau_s", "slow_share", "ratio", "offset_m_s", "accel_max_m_s2",
          "delay_s")
BOUNDS = {"fast_tau_s": (0.05, 5.0), "slow_tau_s": (0.5, 60.0), "slow_share": (-0.5, 1.0),
          "ratio": (0.8, 1.05), "offset_m_s": (0.0, 0.5), "accel_max_m_s2": (0.3, 20.0),
          "delay_s": (0.0, 1.0)}

#: ArduCopter V4.7.0-dev SITL (quad "+", ../shared/sitl, --speedup 10) in GUIDED, fitted by
#: ``bench/sitl_response.py`` (2026-12-15) to its steps/turns/long/feedback/test flights (rms
#: velocity error 0.097 m/s, unweighted). The daemon's loop decayed 7.96 -> 5.99 m/s in 40 s
#: (this model: 5.69) and 3.96 -> 2.63 m/s in 25 s (2.58). It accelerates at ~2.5 m/s^2
#: (WPNAV_ACCEL), overshoots ~3 % and settles a few cm/s short. docs/sitl_mock.md has the table.
ARDUCOPTER = Response(fast_tau_s=0.692, slow_tau_s=7.867, slow_share=-0.0485, ratio=0.9952,
                      accel_max_m_s2=2.538, delay_s=0.4, offset_m_s=0.0294, yaw_rate_deg_s=60.7,
                      source="ArduCopter 4.7.0-dev SITL, bench/sitl_response.py")
#: PX4 v1.16.0 SITL with SIH (../shared/px4-sitl, speed factor 5) in OFFBOARD, same flights:
#: rms 0.169 m/s; the loop decayed 7.57 -> 5.52 m/s in 40 s (this model: 5.50) and 4.20 -> 3.77
#: m/s in 25 s (3.68). It reaches ~70 % of a setpoint within a second and creeps up to the
#: rest over ~20 s.
PX4 = Response(fast_tau_s=0.515, slow_tau_s=8.142, slow_share=0.2934, ratio=0.9979,
               accel_max_m_s2=11.80, delay_s=0.2, offset_m_s=0.074, yaw_rate_deg_s=52.6,
               source="PX4 v1.16.0 SITL (SIH), bench/sitl_response.py")


def for_autopilot(autopilot: str) -> Response:
    """The fitted response of an autopilot ("px4" | "ardupilot")."""
    return PX4 if autopilot == "px4" else ARDUCOPTER


class Tracker:
    """The response's state for one vehicle: ``step`` moves it toward a setpoint.

    Velocities are horizontal, ground-relative, north/east (m/s)."""

    def __init__(self, response: Response, vn_m_s: float = 0.0, ve_m_s: float = 0.0) -> None:
        self.response = response
        self._queue: deque[tuple[float, float]] = deque()
        self._delay_left_s = 0.0
        self.reset(vn_m_s, ve_m_s)

    def reset(self, vn_m_s: float, ve_m_s: float) -> None:
        """Start from a velocity held in steady state (as when a mode takes over)."""
        r = self.response
        share = r.slow_share
        self._fast = ((1 - share) * vn_m_s, (1 - share) * ve_m_s)
        self._slow = (share * vn_m_s, share * ve_m_s)
        speed = math.hypot(vn_m_s, ve_m_s)
        k = (speed + r.offset_m_s) / r.ratio / speed if speed > 1e-9 else 0.0
        held = (vn_m_s * k, ve_m_s * k)     # the setpoint that holds this velocity
        self._queue.clear()
        self._queue.append(held)
        self._held = held

    @property
    def vn_m_s(self) -> float:
        return self._fast[0] + self._slow[0]

    @property
    def ve_m_s(self) -> float:
        return self._fast[1] + self._slow[1]

    def _delayed(self, cmd: tuple[float, float], dt_s: float) -> tuple[float, float]:
        """The setpoint ``delay_s`` ago (steps of ``dt_s``; the first one held until then)."""
        n = max(round(self.response.delay_s / dt_s), 0)
        self._queue.append(cmd)
        while len(self._queue) > n + 1:
            self._queue.popleft()
        return self._queue[0] if len(self._queue) == n + 1 else self._held

    def step(self, vn_cmd_m_s: float, ve_cmd_m_s: float, dt_s: float) -> tuple[float, float]:
        """Advance ``dt_s`` toward the setpoint; returns the new velocity (north, east)."""
        r = self.response
        cn, ce = self._delayed((vn_cmd_m_s, ve_cmd_m_s), dt_s)
        speed = math.hypot(cn, ce)
        k = r.steady_m_s(speed) / speed if speed > 1e-9 else 0.0     # ratio and offset
        cn, ce = cn * k, ce * k
        share = r.slow_share
        kf = 1 - math.exp(-dt_s / r.fast_tau_s)
        ks = 1 - math.exp(-dt_s / r.slow_tau_s)
        df = (((1 - share) * cn - self._fast[0]) * kf, ((1 - share) * ce - self._fast[1]) * kf)
        ds = ((share * cn - self._slow[0]) * ks, (share * ce - self._slow[1]) * ks)
        dv = math.hypot(df[0] + ds[0], df[1] + ds[1])
        cap = r.accel_max_m_s2 * dt_s
        scale = cap / dv if dv > cap else 1.0
        self._fast = (self._fast[0] + df[0] * scale, self._fast[1] + df[1] * scale)
        self._slow = (self._slow[0] + ds[0] * scale, self._slow[1] + ds[1] * scale)
        return self.vn_m_s, self.ve_m_s
