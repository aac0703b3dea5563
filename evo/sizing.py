"""Domain sizing for any encounter: the paper's Section 3.4 idea, computed numerically.

Frame: paper frame (metres, radians CCW from +x, m/s, rad/s). The paper sizes the ellipse from a
head-on pair that both turn right at once, each step of ``tau`` adding ``phi*tau/2`` of
deflection (Assumption 3), over the window in which A's deflection reaches pi/2:

    b = min_i |across_i| / 2,    a = min_i |along_i| / 2,    a := 1.5 b if a <= b

and, beyond the paper, ``a <= 1.5 b``: crossing tracks keep ``|along|`` large (B never gets in
front of A), which would give a domain hundreds of metres long; head-on the cap is inactive.

where ``along_i``/``across_i`` are the components of ``p_B(i) - p_A(i)`` along and across A's
heading at step i. Here both vehicles start from any positions, headings, speeds and turn rates
(each turning right at its own limit), so the same minimum is taken for any crossing angle. For a
head-on pair ``across_i`` is the paper's ``d_b(i)`` exactly and ``along_i`` differs from its
``l_v(i)`` only by a term that vanishes head-on at i = 0; both readings end in ``a = 1.5 b``.

When the intruder crosses A's heading line inside the window, ``min |across|`` is (near) zero:
the turning manoeuvre alone does not separate the pair across A's track. The result is then
below any physical floor and :func:`size_encounter` returns the floor (see
:mod:`evo.uncertainty`); ``SizedDomain.degenerate`` says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evo import _validate as v
from evo.domain import Ellipse, de_endpoint_error_m


@dataclass(frozen=True, slots=True)
class Mover:
    """A vehicle for sizing: position (m), heading (rad), speed (m/s), turn rate (rad/s)."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_m_s: float
    turn_rate_rad_s: float

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "heading_rad"):
            v.finite(name, getattr(self, name))
        v.positive("speed_m_s", self.speed_m_s)
        v.positive("turn_rate_rad_s", self.turn_rate_rad_s)


@dataclass(frozen=True, slots=True)
class SizedDomain:
    """The sized ellipse, the raw minima behind it, and whether the floor had to take over."""

    domain: Ellipse
    min_across_m: float
    min_along_m: float
    degenerate: bool


def _track(m: Mover, tau: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions and headings after steps 1..n, turning right by ``phi*tau/2`` per step."""
    k = np.arange(1, n + 1)
    hdg = m.heading_rad - k * (m.turn_rate_rad_s * tau / 2.0)
    x = m.x_m + np.cumsum(m.speed_m_s * tau * np.cos(hdg))
    y = m.y_m + np.cumsum(m.speed_m_s * tau * np.sin(hdg))
    return x, y, hdg


def projected_separation(own: Mover, intruder: Mover, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(along_i, across_i)`` of ``p_B - p_A`` in A's heading frame for i = 1..floor(pi/(phi_A tau)).

    ``across`` is positive when B is to A's left.
    """
    tau = v.positive("tau_s", tau_s)
    n = math.floor(math.pi / (own.turn_rate_rad_s * tau))
    if n < 1:
        raise ValueError("turn_rate_rad_s: phi*tau reaches pi/2 in under one step")
    xa, ya, ha = _track(own, tau, n)
    xb, yb, _ = _track(intruder, tau, n)
    dx, dy = xb - xa, yb - ya
    return dx * np.cos(ha) + dy * np.sin(ha), -dx * np.sin(ha) + dy * np.cos(ha)


def size_encounter(own: Mover, intruder: Mover, tau_s: float, *, floor: Ellipse | None = None,
                   include_de: bool = False) -> SizedDomain:
    """Section 3.4 for any geometry (module docstring), raised to ``floor`` if given."""
    along, across = projected_separation(own, intruder, tau_s)
    if include_de:
        across = np.abs(across) + 2.0 * de_endpoint_error_m(own.speed_m_s, tau_s,
                                                            own.turn_rate_rad_s)
    b = float(np.min(np.abs(across))) / 2.0
    a = float(np.min(np.abs(along))) / 2.0
    if a <= b:
        a = 1.5 * b
    a = min(a, 1.5 * b)  # crossing tracks keep |along| large: never longer than the paper's 1.5 b
    lo = floor if floor is not None else Ellipse(1e-3, 1e-3)
    degenerate = b < lo.b_m
    dom = Ellipse(max(a, lo.a_m, 1e-3), max(b, lo.b_m, 1e-3))
    return SizedDomain(dom, 2.0 * b, float(np.min(np.abs(along))), degenerate)
