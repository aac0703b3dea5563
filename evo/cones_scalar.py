"""Pure-Python twins of :mod:`evo.cones_batch` for one row (few intruders: no numpy overhead).

Same frame, conventions and mathematics as :mod:`evo.cones_batch`; ``forms`` is a list of
``[qxx, qxy, qyy]`` quadratic forms whose ellipses are summed. Kept in step with the numpy
path by tests (tests/evo/test_cones_batch.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

_ITER = 50
_TOL = 1e-13
#: Newton steps below this end the iteration (the step taken is then accurate to ~1e-13 rad).
_STOP = 1e-7
_SCAN = [math.pi * k / 65.0 for k in range(1, 65)]

Forms = Sequence[Sequence[float]]


def _radii(forms: Forms) -> tuple[float, float]:
    r_min = r_max = 0.0
    for qxx, qxy, qyy in forms:
        mid, rad = 0.5 * (qxx + qyy), math.hypot(0.5 * (qxx - qyy), qxy)
        r_min += math.sqrt(max(mid - rad, 0.0))
        r_max += math.sqrt(mid + rad)
    return r_min, r_max


def _gap(forms: Forms, d: float, beta: float, sigma: float, alpha: float) -> tuple[float, float]:
    """``f(alpha) = d sin(alpha) - h(m(beta + sigma alpha))`` and its derivative."""
    psi = beta + sigma * alpha
    s, c = math.sin(psi), math.cos(psi)
    ss, cc, sc = s * s, c * c, s * c
    if len(forms) == 2:  # the common case (A + B), unrolled
        (a0, a1, a2), (b0, b1, b2) = forms
        ha = math.sqrt(a0 * ss - 2.0 * a1 * sc + a2 * cc)
        hb = math.sqrt(b0 * ss - 2.0 * b1 * sc + b2 * cc)
        dh = ((a0 - a2) * sc + a1 * (ss - cc)) / ha + ((b0 - b2) * sc + b1 * (ss - cc)) / hb
        return d * math.sin(alpha) - ha - hb, d * math.cos(alpha) - sigma * dh
    h = dh = 0.0
    for qxx, qxy, qyy in forms:
        hk = math.sqrt(qxx * s * s - 2.0 * qxy * s * c + qyy * c * c)
        h += hk
        dh += (qxx * s * c + qxy * (s * s - c * c) - qyy * c * s) / hk
    return d * math.sin(alpha) - h, d * math.cos(alpha) - sigma * dh


def _bracket(forms: Forms, d: float, beta: float, sigma: float, r_max: float) -> float | None:
    if d > r_max * (1.0 + 1e-9):
        return math.asin(r_max / d)
    if _gap(forms, d, beta, sigma, 0.5 * math.pi)[0] > 0.0:
        return 0.5 * math.pi
    for a in _SCAN:  # within the domains' reach: coarse scan for a positive gap
        if _gap(forms, d, beta, sigma, a)[0] > 0.0:
            return a
    return None


def _first_root(forms: Forms, d: float, beta: float, sigma: float, hi: float) -> float:
    """Safeguarded Newton for the first root of ``f`` in ``(0, hi]`` (``f(0) < 0 < f(hi)``)."""
    lo, x = 0.0, hi
    for _ in range(_ITER):
        fx, dfx = _gap(forms, d, beta, sigma, x)
        if fx > 0.0:
            hi = x
        else:
            lo = x
        step = fx / dfx if dfx != 0.0 else math.inf
        if abs(step) < _STOP:  # quadratic convergence: x - step is good to ~step^2
            return x - step
        x_new = x - step
        if not lo < x_new < hi:
            x_new = 0.5 * (lo + hi)  # Newton left the bracket: bisect
        if hi - lo < _TOL:
            return x_new
        x = x_new
    return x


def edges_scalar(cx: float, cy: float, forms: Forms) -> tuple[float | None, float | None]:
    """``(right, left)`` edge directions of the relative cone, or ``(None, None)`` if inside."""
    d = math.hypot(cx, cy)
    r_min, r_max = _radii(forms)
    if d <= r_min:
        return None, None
    beta = math.atan2(cy, cx)
    out = []
    for sigma in (-1.0, 1.0):
        hi = _bracket(forms, d, beta, sigma, r_max)
        if hi is None:
            return None, None
        out.append(beta + sigma * _first_root(forms, d, beta, sigma, hi))
    return out[0], out[1]


def _entry_derivs(cx, cy, ux, uy, px, py, s, forms: Forms) -> tuple[float, float]:
    mx, my = ux + s * px, uy + s * py
    g1 = cx * px + cy * py
    g2 = 0.0
    for qxx, qxy, qyy in forms:
        hk = math.sqrt(qxx * mx * mx + 2.0 * qxy * mx * my + qyy * my * my)
        qpm = qxx * px * mx + qxy * (px * my + py * mx) + qyy * py * my
        qpp = qxx * px * px + 2.0 * qxy * px * py + qyy * py * py
        g1 -= qpm / hk
        g2 -= (qpp - qpm * qpm / (hk * hk)) / hk
    return g1, g2


def entry_time_scalar(cx: float, cy: float, wx: float, wy: float, forms: Forms) -> float:
    """Entry time (s) of relative velocity ``w`` into ``c + S``; precondition: ``w`` hits it.

    ``t = max_s G(s) / |w|`` with ``G(s) = m.c - h(m)``, ``m = u + s u_perp`` (concave in s):
    Newton in ``s = tan(theta)``, safeguarded by bisection on theta in (-pi/2, pi/2).
    """
    speed = math.hypot(wx, wy)
    ux, uy = wx / speed, wy / speed
    px, py = -uy, ux
    d = math.hypot(cx, cy)
    th = math.atan2((cx * px + cy * py) / d, max((cx * ux + cy * uy) / d, 1e-3))
    lo, hi = -0.5 * math.pi, 0.5 * math.pi
    for _ in range(_ITER):
        s = math.tan(th)
        g1, g2 = _entry_derivs(cx, cy, ux, uy, px, py, s, forms)
        if g1 > 0.0:
            lo = th
        else:
            hi = th
        th_new = math.atan(s - g1 / min(g2, -1e-300))
        if abs(th_new - th) < 1e-12 or hi - lo < 1e-12:
            th = th_new
            break
        th = th_new if lo < th_new < hi else 0.5 * (lo + hi)  # left the bracket: bisect
    s = math.tan(th)
    mx, my = ux + s * px, uy + s * py
    g = cx * mx + cy * my
    for qxx, qxy, qyy in forms:
        g -= math.sqrt(qxx * mx * mx + 2.0 * qxy * mx * my + qyy * my * my)
    return max(g, 0.0) / speed
