"""Exact velocity-obstacle cones for many intruders at once (support functions, no polygons).

Frame: the paper frame (x east-like, y north-like, angles CCW from +x, radians, metres, m/s).

Each intruder j gives an obstacle ``B_hat_j = c_j + S_j`` in relative position space, where
``c_j = p_Bj - p_A`` and ``S_j`` is a Minkowski sum of K centred ellipses (A's domain, B_j's
domain, and optionally a disc that inflates for track uncertainty). An ellipse with shape matrix
``Q`` is stored as its quadratic form ``(qxx, qxy, qyy)``; a disc of radius r is ``(r^2, 0, r^2)``.
The support function of the sum is ``h_j(n) = sum_k sqrt(n^T Q_jk n)``, so everything here is
closed-form support-function algebra plus a few safeguarded Newton steps per row.

For few intruders a pure-Python path is faster than numpy's per-call overhead; both paths give
the same numbers (tests check it). ``SCALAR_MAX`` is the cross-over.

Conventions (as :mod:`evo.vo_cone`): ``right`` is the clockwise edge direction of the relative
cone seen from its apex, ``left`` the counter-clockwise one, ``left - right`` in (0, pi).
"""

from __future__ import annotations

import math

import numpy as np

from evo.cones_scalar import edges_scalar, entry_time_scalar

#: Up to this many rows the pure-Python loops are used (numpy's ~3 us per call dominates below).
SCALAR_MAX = 12
_ITER = 50
_TOL = 1e-13
#: Newton steps below this end the edge iteration (the step taken is accurate to ~1e-13 rad).
_STOP = 1e-7
#: r^2 of the disc standing in for "no inflation" in a row whose neighbours are inflated
#: (a zero form would divide 0 by 0 in the derivatives); 1 micrometre changes nothing.
TINY_DISC = 1e-12


def ellipse_form(a_m: float, b_m: float, orientation_rad: float) -> tuple[float, float, float]:
    """Quadratic form ``(qxx, qxy, qyy)`` of an ellipse: semi-axis ``a_m`` at ``orientation_rad``."""
    c, s = math.cos(orientation_rad), math.sin(orientation_rad)
    a2, b2 = a_m * a_m, b_m * b_m
    return (a2 * c * c + b2 * s * s, (a2 - b2) * c * s, a2 * s * s + b2 * c * c)


def ellipse_forms(a_m: np.ndarray, b_m: np.ndarray, orientation_rad: np.ndarray) -> np.ndarray:
    """Vectorised :func:`ellipse_form`: an (N, 3) array."""
    c, s = np.cos(orientation_rad), np.sin(orientation_rad)
    a2, b2 = np.asarray(a_m, float) ** 2, np.asarray(b_m, float) ** 2
    return np.stack((a2 * c * c + b2 * s * s, (a2 - b2) * c * s, a2 * s * s + b2 * c * c), -1)


def sum_forms(own: tuple[float, float, float], intruders: np.ndarray,
              inflation_m: np.ndarray | None = None) -> np.ndarray:
    """(N, K, 3) forms of ``E_A (+) E_Bj (+) disc(r_j)``; K = 2 without inflation, else 3."""
    intr = np.asarray(intruders, float).reshape(-1, 3)
    parts = [np.broadcast_to(np.asarray(own, float), intr.shape), intr]
    if inflation_m is not None:
        r2 = np.maximum(np.asarray(inflation_m, float) ** 2, TINY_DISC)
        parts.append(np.stack((r2, np.zeros_like(r2), r2), -1))
    return np.stack(parts, axis=1)


def radii(forms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(inscribed, circumscribed) radii of each sum: sums of minor and of major semi-axes."""
    qxx, qxy, qyy = forms[..., 0], forms[..., 1], forms[..., 2]
    mid, rad = 0.5 * (qxx + qyy), np.hypot(0.5 * (qxx - qyy), qxy)
    return (np.sqrt(np.maximum(mid - rad, 0.0)).sum(-1), np.sqrt(mid + rad).sum(-1))


def support(forms: np.ndarray, mx: np.ndarray, my: np.ndarray) -> np.ndarray:
    """``h(m) = sum_k sqrt(m^T Q_k m)`` per row, for (unnormalised) directions ``(mx, my)``."""
    q = forms
    return np.sqrt(q[..., 0] * (mx * mx)[:, None] + 2.0 * q[..., 1] * (mx * my)[:, None]
                   + q[..., 2] * (my * my)[:, None]).sum(-1)


def exact_cones(center_rel: np.ndarray, forms: np.ndarray):
    """Edges of every relative cone ``EVO_j`` (apex at the origin): ``(right, left, inside)``.

    ``center_rel`` (N, 2) is ``p_Bj - p_A`` (m); ``forms`` (N, K, 3). ``inside[j]`` is True when
    the origin lies in (or, for a cone wider than ``pi - pi/64``, practically on) ``B_hat_j``:
    the domains already touch, the cone is every direction, and ``right``/``left`` are NaN.
    A tangent ray at ``psi = beta +- alpha`` solves ``d sin(alpha) = h(m(psi))`` with
    ``m(psi) = (sin psi, -cos psi)``; the first root in (0, pi) is the edge.
    """
    c = np.asarray(center_rel, float).reshape(-1, 2)
    if c.shape[0] <= SCALAR_MAX:
        rows = [edges_scalar(float(x), float(y), f.tolist()) for (x, y), f in zip(c, forms,
                                                                                strict=True)]
        out = np.array([(r, lf) if r is not None else (math.nan, math.nan) for r, lf in rows],
                       dtype=float).reshape(-1, 2)
        return out[:, 0], out[:, 1], np.isnan(out[:, 0])
    return _exact_cones_np(c, forms)


def _columns(forms: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The forms as K triples of contiguous 1-D arrays (cheaper than broadcasting (N, K))."""
    return [(np.ascontiguousarray(forms[:, k, 0]), np.ascontiguousarray(forms[:, k, 1]),
             np.ascontiguousarray(forms[:, k, 2])) for k in range(forms.shape[1])]


def _gap_np(cols, d, beta, sigma, alpha):
    """``f(alpha) = d sin(alpha) - h(m(beta + sigma alpha))`` and ``f'`` per row."""
    psi = beta + sigma * alpha
    s, c = np.sin(psi), np.cos(psi)
    ss, cc, sc = s * s, c * c, s * c
    h = dh = 0.0
    for qxx, qxy, qyy in cols:
        hk = np.sqrt(qxx * ss - 2.0 * qxy * sc + qyy * cc)
        h = h + hk
        dh = dh + (qxx * sc + qxy * (ss - cc) - qyy * sc) / hk
    return d * np.sin(alpha) - h, d * np.cos(alpha) - sigma * dh


def _brackets_np(forms, d, beta, sigma, r_max):
    """Upper brackets ``hi`` with ``f(hi) > 0`` (NaN: none found, the origin is inside)."""
    hi = np.full(d.shape, np.nan)
    far = d > r_max * (1.0 + 1e-9)
    hi[far] = np.arcsin(r_max[far] / d[far])  # the circumscribed circle's tangent
    rest = ~far
    if rest.any():
        f_half, _ = _gap_np(_columns(forms[rest]), d[rest], beta[rest], sigma[rest],
                            np.full(int(rest.sum()), 0.5 * math.pi))
        hi[np.flatnonzero(rest)[f_half > 0.0]] = 0.5 * math.pi
    scan = np.flatnonzero(np.isnan(hi) & rest)
    if scan.size:  # within the domains' reach: scan (0, pi) coarsely for a positive gap
        grid = np.linspace(0.0, math.pi, 66)[1:-1]
        for idx in scan:
            f, _ = _gap_np(_columns(np.repeat(forms[idx:idx + 1], grid.size, 0)),
                           np.full(grid.size, d[idx]),
                           np.full(grid.size, beta[idx]), np.full(grid.size, sigma[idx]), grid)
            pos = np.flatnonzero(f > 0.0)
            if pos.size:
                hi[idx] = grid[pos[0]]
    return hi


def _exact_cones_np(c: np.ndarray, forms: np.ndarray):
    n = c.shape[0]
    d0 = np.hypot(c[:, 0], c[:, 1])
    r_min, r_max = radii(forms)
    beta0 = np.arctan2(c[:, 1], c[:, 0])
    d, beta = np.concatenate((d0, d0)), np.concatenate((beta0, beta0))
    sigma = np.concatenate((-np.ones(n), np.ones(n)))
    f2 = np.concatenate((forms, forms))
    rmx = np.concatenate((r_max, r_max))
    hi = np.where(np.concatenate((d0 <= r_min, d0 <= r_min)), np.nan,
                  _brackets_np(f2, d, beta, sigma, rmx))
    ok = ~np.isnan(hi)
    alpha = _newton_np(_columns(f2[ok]), d[ok], beta[ok], sigma[ok], hi[ok])
    full = np.full(2 * n, np.nan)
    full[ok] = alpha
    inside = np.isnan(full[:n]) | np.isnan(full[n:])
    right = np.where(inside, np.nan, beta0 - full[:n])
    left = np.where(inside, np.nan, beta0 + full[n:])
    return right, left, inside


def _newton_np(cols, d, beta, sigma, hi):
    """Safeguarded Newton for the first root of ``f`` in ``(0, hi]``, all rows at once.

    Starts from ``asin(h(m(beta)) / d)``, the root if the support were constant (close for far
    intruders), kept inside the bracket."""
    lo = np.zeros_like(hi)
    s, c = np.sin(beta), np.cos(beta)
    h0 = 0.0
    for qxx, qxy, qyy in cols:
        h0 = h0 + np.sqrt(qxx * s * s - 2.0 * qxy * s * c + qyy * c * c)
    x = np.minimum(np.arcsin(np.minimum(h0 / d, 1.0)), hi)
    for _ in range(_ITER):
        fx, dfx = _gap_np(cols, d, beta, sigma, x)
        pos = fx > 0.0
        hi = np.where(pos, x, hi)
        lo = np.where(pos, lo, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = fx / dfx
        small = np.abs(step) < _STOP  # quadratic convergence: x - step is good to ~step^2
        x_new = x - step
        bad = ~small & ~((x_new > lo) & (x_new < hi))  # Newton left the bracket: bisect
        x = np.where(bad, 0.5 * (lo + hi), x_new)
        if np.all(small | (hi - lo < _TOL)):
            break
    return x


def entry_times(center_rel: np.ndarray, forms: np.ndarray, rel_vel: np.ndarray,
                right: np.ndarray, left: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Time (s) until the domains first touch if the relative velocity stays ``rel_vel``.

    ``rel_vel`` (N, 2) is ``v_A - v_B``; ``right``/``left``/``inside`` are the cones from
    :func:`exact_cones` for the same rows. 0 where already inside, ``inf`` where the relative
    velocity is outside its cone (or zero). Exact: ``t = max_n (n.c - h(n)) / (n.w)`` over
    normals with ``n.w > 0``, a concave maximisation in one variable (Newton on ``n = u + s u_perp``).
    """
    c = np.asarray(center_rel, float).reshape(-1, 2)
    w = np.asarray(rel_vel, float).reshape(-1, 2)
    hit = in_cones(w, right, left, inside) & ~inside
    out = np.where(inside, 0.0, np.inf)
    idx = np.flatnonzero(hit)
    if idx.size == 0:
        return out
    if idx.size <= SCALAR_MAX:
        for j in idx:
            out[j] = entry_time_scalar(float(c[j, 0]), float(c[j, 1]), float(w[j, 0]),
                                       float(w[j, 1]), forms[j].tolist())
        return out
    out[idx] = _entry_np(c[idx], forms[idx], w[idx])
    return out


def _entry_derivs(c, cols, ux, uy, px, py, s):
    """``G'(s)`` and ``G''(s)`` of ``G(s) = m.c - h(m)``, ``m = u + s u_perp`` (G concave)."""
    mx, my = ux + s * px, uy + s * py
    g1 = c[:, 0] * px + c[:, 1] * py
    g2 = 0.0
    for qxx, qxy, qyy in cols:
        hk = np.sqrt(qxx * mx * mx + 2.0 * qxy * mx * my + qyy * my * my)
        qpm = qxx * px * mx + qxy * (px * my + py * mx) + qyy * py * my
        qpp = qxx * px * px + 2.0 * qxy * px * py + qyy * py * py
        g1 = g1 - qpm / hk
        g2 = g2 - (qpp - qpm * qpm / (hk * hk)) / hk
    return g1, g2


def _entry_np(c, forms, w):
    """Maximise the concave ``G(s)`` by Newton in ``s = tan(theta)``, safeguarded by bisection
    on ``theta`` in (-pi/2, pi/2), where ``G'`` changes sign exactly once."""
    speed = np.hypot(w[:, 0], w[:, 1])
    ux, uy = w[:, 0] / speed, w[:, 1] / speed
    px, py = -uy, ux
    d = np.hypot(c[:, 0], c[:, 1])
    cu = (c[:, 0] * ux + c[:, 1] * uy) / d
    cp = (c[:, 0] * px + c[:, 1] * py) / d
    th = np.arctan2(cp, np.maximum(cu, 1e-3))  # start: the normal along the centre direction
    lo, hi = np.full(th.shape, -0.5 * math.pi), np.full(th.shape, 0.5 * math.pi)
    cols = _columns(forms)
    for _ in range(_ITER):
        s = np.tan(th)
        g1, g2 = _entry_derivs(c, cols, ux, uy, px, py, s)
        lo = np.where(g1 > 0.0, th, lo)
        hi = np.where(g1 > 0.0, hi, th)
        th_new = np.arctan(s - g1 / np.minimum(g2, -1e-300))
        small = np.abs(th_new - th) < 1e-12
        bad = ~small & ~((th_new > lo) & (th_new < hi))  # Newton left the bracket: bisect
        th = np.where(bad, 0.5 * (lo + hi), th_new)
        if np.all(small | (hi - lo < 1e-12)):
            break
    s = np.tan(th)
    mx, my = ux + s * px, uy + s * py
    g = c[:, 0] * mx + c[:, 1] * my - support(forms, mx, my)
    return np.maximum(g, 0.0) / speed


def in_cones(points: np.ndarray, right: np.ndarray, left: np.ndarray,
             inside: np.ndarray) -> np.ndarray:
    """True where ``points[j]`` (relative to each cone's apex) lies strictly inside cone j."""
    p = np.asarray(points, float).reshape(-1, 2)
    psi = np.arctan2(p[:, 1], p[:, 0])
    with np.errstate(invalid="ignore"):
        off = np.mod(psi - right, 2.0 * math.pi)
        width = left - right
        res = (off > 0.0) & (off < width)
    nonzero = (p[:, 0] != 0.0) | (p[:, 1] != 0.0)
    return np.where(inside, nonzero, res & nonzero)


def truncated_contains(center_rel, forms, rel_vel, horizon_s: float) -> np.ndarray:
    """Membership in the truncated cones ``EVO_j^T``: the domains touch within ``horizon_s``.

    The truncated cone is ``{w : exists t in [0, T], t w in B_hat_j}``; a velocity is in it iff
    it is in the unbounded cone and its exact entry time is at most ``T``.
    """
    right, left, inside = exact_cones(center_rel, forms)
    t = entry_times(center_rel, forms, rel_vel, right, left, inside)
    return np.isfinite(t) & (t <= horizon_s)


def domain_gaps(center_rel: np.ndarray, forms: np.ndarray, n_grid: int = 128) -> np.ndarray:
    """Gap (m) between the two domains of each row: ``max_n (n.c - h(n))`` over unit normals.

    Positive: the distance between them; <= 0: they touch or overlap. A grid of ``n_grid``
    normals, then Newton steps on the normal angle (the function is smooth); rows outside the
    circumscribed circle by more than 1 m skip nothing but converge in one step.
    """
    c = np.asarray(center_rel, float).reshape(-1, 2)
    if c.shape[0] == 0:
        return np.zeros(0)
    th = np.linspace(0.0, 2.0 * math.pi, n_grid, endpoint=False)
    nx, ny = np.cos(th), np.sin(th)
    q = forms[:, None, :, :]
    hk = np.sqrt(q[..., 0] * (nx * nx)[None, :, None] + 2.0 * q[..., 1] * (nx * ny)[None, :, None]
                 + q[..., 2] * (ny * ny)[None, :, None]).sum(-1)
    g = c[:, 0:1] * nx[None, :] + c[:, 1:2] * ny[None, :] - hk
    theta = th[np.argmax(g, axis=1)]
    cols = _columns(forms)
    for _ in range(6):  # Newton on g'(theta) = 0, g(theta) = n.c - h(n(theta))
        g0, g1, g2 = _margin_derivs(c, cols, theta)
        theta = theta - np.clip(g1 / np.minimum(g2, -1e-12), -0.05, 0.05)
    return np.maximum(_margin_derivs(c, cols, theta)[0], g.max(axis=1))


def _margin_derivs(c, cols, theta):
    """``g``, ``g'``, ``g''`` of ``g(theta) = n.c - h(n)``, ``n = (cos theta, sin theta)``."""
    co, s = np.cos(theta), np.sin(theta)
    g0 = c[:, 0] * co + c[:, 1] * s
    g1 = -c[:, 0] * s + c[:, 1] * co
    g2 = -g0.copy()
    for qxx, qxy, qyy in cols:
        hh = qxx * co * co + 2.0 * qxy * co * s + qyy * s * s          # n^T Q n
        dh = 2.0 * ((qyy - qxx) * co * s + qxy * (co * co - s * s))    # d/dtheta
        ddh = 2.0 * ((qyy - qxx) * (co * co - s * s) - 4.0 * qxy * co * s)
        r = np.sqrt(hh)
        g0 = g0 - r
        g1 = g1 - dh / (2.0 * r)
        g2 = g2 - (ddh / (2.0 * r) - dh * dh / (4.0 * r ** 3))
    return g0, g1, g2
