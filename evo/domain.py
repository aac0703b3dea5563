"""Protection domains and the paper's head-on sizing rule (Section 3.4).

A domain is an ellipse centred on its vehicle with semi-axis ``a_m`` along the vehicle's
heading and ``b_m`` across it. A circle of radius r is ``Ellipse(r, r)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evo import _validate as v


@dataclass(frozen=True, slots=True)
class Ellipse:
    """Elliptic protection domain: ``a_m`` along the heading, ``b_m`` across it (metres)."""

    a_m: float
    b_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "a_m", v.positive("a_m", self.a_m))
        object.__setattr__(self, "b_m", v.positive("b_m", self.b_m))

    @classmethod
    def circle(cls, radius_m: float) -> Ellipse:
        """A circular domain of the given radius."""
        return cls(radius_m, radius_m)

    def swapped(self) -> Ellipse:
        """The same ellipse with its axes exchanged (major axis across the heading)."""
        return Ellipse(self.b_m, self.a_m)

    def floored(self, floor: Ellipse) -> Ellipse:
        """Each semi-axis raised to at least the floor's (a physical minimum size)."""
        return Ellipse(max(self.a_m, floor.a_m), max(self.b_m, floor.b_m))

    @property
    def area_m2(self) -> float:
        return math.pi * self.a_m * self.b_m


def de_endpoint_error_m(speed_m_s: float, tau_s: float, turn_rate_rad_s: float) -> float:
    """The paper's ``d_e``: endpoint gap between Assumptions 2 and 3 over one step (m).

    ``d_e = v*tau*sqrt(2*(1 - cos(phi*tau/4)))`` (Section 3.3.2, law of cosines).
    """
    v_ = v.positive("speed_m_s", speed_m_s)
    tau = v.positive("tau_s", tau_s)
    phi = v.positive("turn_rate_rad_s", turn_rate_rad_s)
    return v_ * tau * math.sqrt(2.0 * (1.0 - math.cos(phi * tau / 4.0)))


def size_head_on(
    separation_m: float,
    speed_m_s: float,
    tau_s: float,
    turn_rate_rad_s: float,
    *,
    include_de: bool = False,
) -> Ellipse:
    """Custom elliptic domain for a head-on pair, by the paper's Section 3.4.

    Both vehicles start ``separation_m`` apart on a common line, head-on, at ``speed_m_s``, and
    both turn right at once, each step of ``tau_s`` adding ``phi*tau/2`` of deflection
    (Assumption 3) until the deflection would reach pi/2, i.e. for
    ``i = 1 .. floor(pi / (phi*tau))``. Then

    - ``b = min_i d_b(i) / 2`` with ``d_b`` the separation across the heading,
    - ``a = min_i l_v(i) / 2`` with ``l_v`` the separation along the heading,
    - and if ``a <= b`` then ``a = 1.5 b`` (the paper's tie-break; for a head-on pair ``l_v``
      falls to ~0 at the end of the range, so this branch is the one taken in practice).

    ``include_de`` adds the paper's ``2*d_e`` correction to ``d_b`` (about 0.4 m for the paper's
    scenarios). It is off by default because the paper's printed sizes (Table 2) match the
    reading without it: Scenario 1 gives b = 26.13 m, a = 39.20 m.
    """
    d0 = v.positive("separation_m", separation_m)
    v_ = v.positive("speed_m_s", speed_m_s)
    tau = v.positive("tau_s", tau_s)
    phi = v.positive("turn_rate_rad_s", turn_rate_rad_s)
    n_steps = math.floor(math.pi / (phi * tau))
    if n_steps < 1:
        raise ValueError(
            f"turn_rate_rad_s: phi*tau = {phi * tau:.3f} rad reaches pi/2 in under one step"
        )
    dth = phi * tau / 2.0
    i = np.arange(1, n_steps + 1)
    dx = np.cumsum(v_ * tau * np.cos(i * dth))
    dy = np.cumsum(v_ * tau * np.sin(i * dth))
    # A starts at the origin heading +x and turns right; B starts at (d0, 0) heading -x.
    xa, ya = dx, -dy
    xb, yb = d0 - dx, dy
    dist = np.hypot(xb - xa, yb - ya)
    beta = np.arctan2(yb - ya, xb - xa)
    d_b = dist * np.sin(beta + i * dth)
    if include_de:
        d_b = d_b + 2.0 * de_endpoint_error_m(v_, tau, phi)
    l_v = (xb - xa) * np.cos(i * dth)
    b = float(d_b.min()) / 2.0
    a = float(l_v.min()) / 2.0
    if b <= 0.0:
        raise ValueError(
            f"separation_m: {d0} m is too small for this speed and turn rate (b = {b:.3f} m)"
        )
    if a <= b:
        a = 1.5 * b
    return Ellipse(a, b)
