"""Ellipses as point sets: boundary discretisation, shape matrices, support functions.

All in the paper frame (x east-like, y north-like, angles CCW from +x, radians, metres).
An ellipse with semi-axes (a, b) rotated by ``theta`` is ``{x : x^T Q^-1 x <= 1}`` with
``Q = R(theta) diag(a^2, b^2) R(theta)^T``; its support function is ``h(n) = sqrt(n^T Q n)``.
"""

from __future__ import annotations

import math

import numpy as np

from evo import _validate as v
from evo.angles import rotation


def boundary_points(
    a_m: float,
    b_m: float,
    theta_m_rad: float,
    *,
    orientation_rad: float = 0.0,
    center: tuple[float, float] | np.ndarray = (0.0, 0.0),
) -> np.ndarray:
    """The paper's discretised ellipse boundary (Section 4.1), counter-clockwise.

    Points ``(a cos(i theta_m), b sin(i theta_m))`` for ``i = 1 .. 2 pi / theta_m``, rotated
    counter-clockwise by ``orientation_rad`` (the major axis direction) and translated to
    ``center``. Returns an array of shape (2 pi / theta_m, 2). ``theta_m_rad`` must divide a full
    turn into a whole number of steps (at least 8).
    """
    a = v.positive("a_m", a_m)
    b = v.positive("b_m", b_m)
    n = v.angular_step("theta_m_rad", theta_m_rad)
    ang = v.finite("orientation_rad", orientation_rad)
    c = v.point("center", center)
    t = np.arange(1, n + 1) * (2.0 * math.pi / n)
    pts = np.column_stack((a * np.cos(t), b * np.sin(t)))
    return pts @ rotation(ang).T + c


def shape_matrix(a_m: float, b_m: float, orientation_rad: float = 0.0) -> np.ndarray:
    """``Q = R diag(a^2, b^2) R^T``: the ellipse is ``x^T Q^-1 x <= 1``; ``h(n) = sqrt(n^T Q n)``."""
    a = v.positive("a_m", a_m)
    b = v.positive("b_m", b_m)
    r = rotation(v.finite("orientation_rad", orientation_rad))
    return r @ np.diag([a * a, b * b]) @ r.T


def quad_form(a_m: float, b_m: float, orientation_rad: float = 0.0) -> tuple[float, float, float]:
    """The entries ``(qxx, qxy, qyy)`` of :func:`shape_matrix`, as floats (no numpy: hot path)."""
    c, s = math.cos(orientation_rad), math.sin(orientation_rad)
    a2, b2 = a_m * a_m, b_m * b_m
    return a2 * c * c + b2 * s * s, (a2 - b2) * c * s, a2 * s * s + b2 * c * c


def support(q: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Support function ``sqrt(n^T Q n)`` for each row of ``normals`` (shape (k, 2) or (2,))."""
    n = np.asarray(normals, dtype=float)
    return np.sqrt(np.einsum("...i,ij,...j->...", n, q, n))


def contains(q: np.ndarray, center: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """True where a point lies in the closed ellipse ``(x - c)^T Q^-1 (x - c) <= 1``."""
    d = np.asarray(pts, dtype=float) - np.asarray(center, dtype=float)
    qi = np.linalg.inv(q)
    return np.einsum("...i,ij,...j->...", d, qi, d) <= 1.0 + 1e-12
