"""Distance between two elliptic domains, exact to solver tolerance (intrusion test).

For convex sets the gap between ``E_A + c_A`` and ``E_B + c_B`` is the distance from
``c = c_B - c_A`` to the Minkowski sum ``S = E_A (+) E_B`` (both centred ellipses are symmetric),
and for a point outside a convex set that distance is ``max_{|n|=1} (n . c - h_S(n))`` with
``h_S`` the support function. The same expression is negative when the domains overlap.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from evo import _validate as v

_GRID = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
_NORMALS = np.column_stack((np.cos(_GRID), np.sin(_GRID)))


def separation_margin_m(center_rel: Sequence[float] | np.ndarray, qs: Sequence[np.ndarray]) -> float:
    """``max_n (n . c - sum_j sqrt(n^T Q_j n))``: > 0 is the gap (m) between the two domains,
    <= 0 means they touch or overlap.

    ``center_rel`` is ``c_B - c_A``; ``qs`` the shape matrices of the two (or more) domains.
    """
    c = v.point("center_rel", center_rel)

    def gap(theta: float) -> float:
        n = np.array([math.cos(theta), math.sin(theta)])
        return float(n @ c) - sum(math.sqrt(float(n @ q @ n)) for q in qs)

    grid = _NORMALS @ c - sum(np.sqrt(np.einsum("ij,jk,ik->i", _NORMALS, q, _NORMALS)) for q in qs)
    k = int(np.argmax(grid))
    step = _GRID[1] - _GRID[0]
    from scipy.optimize import minimize_scalar  # here: the daemon needs no scipy

    res = minimize_scalar(lambda t: -gap(t), bounds=(_GRID[k] - step, _GRID[k] + step),
                          method="bounded", options={"xatol": 1e-12})
    return max(float(grid[k]), -float(res.fun))


def circles_margin_m(distance_m: float, r_a_m: float, r_b_m: float) -> float:
    """The same quantity for two circles: ``d - (r_A + r_B)``."""
    return distance_m - r_a_m - r_b_m
