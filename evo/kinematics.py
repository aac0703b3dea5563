"""Point-mass kinematics with turn-rate, acceleration and climb-rate limits (paper frame).

Shared by the offline simulator and by ``sitl_mock``, so both move vehicles the same way.
One step: heading and speed move toward their commands within the limits, then the vehicle
advances at the new velocity (plus wind) for ``dt_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from evo import _validate as v
from evo.angles import wrap_pi


@dataclass(frozen=True, slots=True)
class Limits:
    """Performance limits: turn rate (rad/s), acceleration (m/s^2), climb rate (m/s)."""

    turn_rate_rad_s: float
    accel_m_s2: float = math.inf
    climb_rate_m_s: float = math.inf

    def __post_init__(self) -> None:
        v.positive("turn_rate_rad_s", self.turn_rate_rad_s)
        if not self.accel_m_s2 > 0:
            raise ValueError(f"accel_m_s2: must be > 0, got {self.accel_m_s2}")
        if not self.climb_rate_m_s > 0:
            raise ValueError(f"climb_rate_m_s: must be > 0, got {self.climb_rate_m_s}")


@dataclass(frozen=True, slots=True)
class State:
    """Position (m), altitude (m, up), heading (rad, CCW from +x), speeds (m/s)."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_m_s: float
    z_m: float = 0.0
    climb_m_s: float = 0.0


def _toward(current: float, target: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, target - current))


def step(
    state: State,
    heading_cmd_rad: float,
    speed_cmd_m_s: float,
    limits: Limits,
    dt_s: float,
    *,
    climb_cmd_m_s: float = 0.0,
    wind_x_m_s: float = 0.0,
    wind_y_m_s: float = 0.0,
) -> State:
    """Advance ``state`` by ``dt_s`` toward the commanded heading, speed and climb rate."""
    dt = v.positive("dt_s", dt_s)
    turn = wrap_pi(v.finite("heading_cmd_rad", heading_cmd_rad) - state.heading_rad)
    max_turn = limits.turn_rate_rad_s * dt
    heading = wrap_pi(state.heading_rad + max(-max_turn, min(max_turn, turn)))
    speed = max(0.0, _toward(state.speed_m_s, v.non_negative("speed_cmd_m_s", speed_cmd_m_s),
                             limits.accel_m_s2 * dt))
    climb = max(-limits.climb_rate_m_s, min(limits.climb_rate_m_s, v.finite("climb_cmd_m_s",
                                                                            climb_cmd_m_s)))
    return replace(
        state,
        x_m=state.x_m + (speed * math.cos(heading) + wind_x_m_s) * dt,
        y_m=state.y_m + (speed * math.sin(heading) + wind_y_m_s) * dt,
        heading_rad=heading,
        speed_m_s=speed,
        z_m=state.z_m + climb * dt,
        climb_m_s=climb,
    )
