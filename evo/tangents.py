"""Tangent directions from a point to a convex obstacle: the paper's and the exact ones.

Frame: the paper frame (CCW angles from +x, radians). "Right" is the clockwise edge of the cone
seen from the apex, "left" the counter-clockwise one. Every function returns edge *directions*
(angles of the tangent rays from the apex); the cone between them, going counter-clockwise from
right to left, is the set of directions whose ray meets the obstacle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evo import _validate as v

#: The paper's slope-agreement threshold (its ``eps_agree``), as a fraction. The paper gives no
#: value. At theta_m = pi/360, 2 % already leaves candidates on both sides in every decision of
#: paper-s1 and paper-s2; 5 % adds margin. The flights are the same from 0.5 % to 10 %
#: (docs/paper-reproduction.md).
EPS_AGREE_DEFAULT = 0.05


@dataclass(frozen=True, slots=True)
class PolygonTangents:
    """Two tangent vertices of a polygon seen from an apex, and how they were found."""

    right_point: np.ndarray
    left_point: np.ndarray
    right_rad: float
    left_rad: float
    #: True when no vertex met ``eps_agree`` on a side and the best-agreeing vertex was used.
    fallback: bool


def _bearing_frame(poly: np.ndarray, apex: np.ndarray) -> tuple[np.ndarray, float]:
    """Vertices relative to the apex, rotated so the polygon's centroid lies on +x."""
    rel = poly - apex
    centroid = rel.mean(axis=0)
    beta = math.atan2(centroid[1], centroid[0])
    c, s = math.cos(-beta), math.sin(-beta)
    rot = rel @ np.array([[c, -s], [s, c]]).T
    return rot, beta


def polygon_tangents_paper(
    hull: np.ndarray, apex: np.ndarray, eps_agree: float = EPS_AGREE_DEFAULT
) -> PolygonTangents | None:
    """The paper's Section 4.2 steps 2-3: tangent points by slope agreement.

    At each hull vertex the boundary slope is estimated from its two neighbours,
    ``k_i = (y_{i+1} - y_{i-1}) / (x_{i+1} - x_{i-1})``, and compared with the slope of the
    line from the apex, ``k'_i = y_i / x_i``; among vertices with ``|k_i - k'_i| / |k_i| <
    eps_agree`` the ones with the largest and smallest ``atan k'_i`` are the tangent points.

    The slopes are taken in a frame rotated so that the obstacle lies along +x from the apex
    (the paper's frame is the own-ship heading, which is the same thing head-on); this keeps
    ``atan`` away from +-pi/2 for any bearing. If no vertex on a side meets ``eps_agree``, the
    best-agreeing vertex on that side is used and ``fallback`` is set. Returns None when the
    apex is inside the polygon.
    """
    poly = v.polygon("hull", hull)
    apex = v.point("apex", apex)
    eps = v.positive("eps_agree", eps_agree)
    if polygon_contains(poly, apex):
        return None
    rel, beta = _bearing_frame(poly, apex)
    prev, nxt = np.roll(rel, 1, axis=0), np.roll(rel, -1, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = (nxt[:, 1] - prev[:, 1]) / (nxt[:, 0] - prev[:, 0])
        k_line = rel[:, 1] / rel[:, 0]
        err = np.abs(k - k_line) / np.abs(k)
    err = np.where(np.isfinite(err), err, np.inf)
    # atan k' as the paper writes it; atan2 equals it for x > 0 and stays right behind the apex.
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    li, left_fb = _pick(ang, err, ang > 0.0, eps, largest=True)
    ri, right_fb = _pick(ang, err, ang < 0.0, eps, largest=False)
    fallback = left_fb or right_fb
    return PolygonTangents(
        right_point=poly[ri].copy(),
        left_point=poly[li].copy(),
        right_rad=beta + float(ang[ri]),
        left_rad=beta + float(ang[li]),
        fallback=fallback,
    )


def _pick(
    ang: np.ndarray, err: np.ndarray, side: np.ndarray, eps: float, *, largest: bool
) -> tuple[int, bool]:
    """Index of the extreme-angle vertex among those on ``side`` that agree within ``eps``."""
    idx = np.flatnonzero(side & (err < eps))
    fallback = idx.size == 0
    if fallback:  # nothing agrees closely enough: take the best-agreeing vertex of this side
        side_idx = np.flatnonzero(side)
        idx = side_idx[[int(np.argmin(err[side_idx]))]]
    pick = np.argmax(ang[idx]) if largest else np.argmin(ang[idx])
    return int(idx[pick]), fallback


def polygon_tangents_extreme(hull: np.ndarray, apex: np.ndarray) -> PolygonTangents | None:
    """Exact tangents of a polygon: the vertices of extreme bearing seen from the apex.

    This is what the slope-agreement method approximates; it needs no threshold. Returns None
    when the apex is inside the polygon.
    """
    poly = v.polygon("hull", hull)
    apex = v.point("apex", apex)
    if polygon_contains(poly, apex):
        return None
    rel, beta = _bearing_frame(poly, apex)
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    li, ri = int(np.argmax(ang)), int(np.argmin(ang))
    return PolygonTangents(
        right_point=poly[ri].copy(),
        left_point=poly[li].copy(),
        right_rad=beta + float(ang[ri]),
        left_rad=beta + float(ang[li]),
        fallback=False,
    )


def polygon_contains(poly: np.ndarray, pt: np.ndarray) -> bool:
    """True if ``pt`` lies in the closed convex polygon (either vertex order)."""
    e = np.roll(poly, -1, axis=0) - poly
    r = pt - poly
    cross = e[:, 0] * r[:, 1] - e[:, 1] * r[:, 0]
    scale = 1e-12 * float(np.abs(poly).max() + np.abs(pt).max() + 1.0) ** 2
    return bool(np.all(cross >= -scale) or np.all(cross <= scale))


# --- exact tangents to a sum of ellipses (support functions, no polygon) --------------------

QuadForm = tuple[float, float, float]  # (qxx, qxy, qyy) of a shape matrix Q


def quad_forms(qs: Sequence[np.ndarray]) -> list[QuadForm]:
    """The (qxx, qxy, qyy) entries of each 2x2 shape matrix, as plain floats."""
    return [(float(q[0, 0]), float(q[0, 1]), float(q[1, 1])) for q in qs]


def _max_radius(forms: Sequence[QuadForm]) -> float:
    """Radius of a circle that contains the sum: the sum of the major semi-axes."""
    r = 0.0
    for qxx, qxy, qyy in forms:
        r += math.sqrt(0.5 * (qxx + qyy) + math.hypot(0.5 * (qxx - qyy), qxy))
    return r


def _min_radius(forms: Sequence[QuadForm]) -> float:
    """Radius of a circle contained in the sum: the sum of the minor semi-axes."""
    r = 0.0
    for qxx, qxy, qyy in forms:
        r += math.sqrt(max(0.0, 0.5 * (qxx + qyy) - math.hypot(0.5 * (qxx - qyy), qxy)))
    return r


def _edge_gap(forms: Sequence[QuadForm], d: float, beta: float, alpha: float, sign: float):
    """``f(alpha) = d sin(alpha) - h(m(beta + sign*alpha))`` and its derivative in alpha.

    ``m(psi) = (sin psi, -cos psi)`` is the normal of a ray at direction ``psi``; ``f > 0`` means
    the ray at ``beta + sign*alpha`` misses the obstacle, so the tangent is the first root.
    """
    psi = beta + sign * alpha
    s, c = math.sin(psi), math.cos(psi)
    mx, my, ux, uy = s, -c, c, s
    h = 0.0
    dh = 0.0
    for qxx, qxy, qyy in forms:
        hk = math.sqrt(qxx * mx * mx + 2.0 * qxy * mx * my + qyy * my * my)
        h += hk
        dh += (qxx * mx * ux + qxy * (mx * uy + my * ux) + qyy * my * uy) / hk
    return d * math.sin(alpha) - h, d * math.cos(alpha) - sign * dh


def _first_root(forms: Sequence[QuadForm], d: float, beta: float, sign: float, hi: float | None):
    """Smallest alpha in (0, pi) with f(alpha) = 0 (safeguarded Newton), or None if f <= 0."""
    if hi is None:
        grid = np.linspace(0.0, math.pi, 721)[1:-1]
        vals = [_edge_gap(forms, d, beta, float(a), sign)[0] for a in grid]
        pos = [i for i, fv in enumerate(vals) if fv > 0.0]
        if not pos:
            return None
        hi = float(grid[pos[0]])
        lo = float(grid[pos[0] - 1]) if pos[0] > 0 else 0.0
    else:
        lo = 0.0
    x = hi
    for _ in range(60):
        fx, dfx = _edge_gap(forms, d, beta, x, sign)
        if fx > 0.0:
            hi = x
        else:
            lo = x
        step = fx / dfx if dfx != 0.0 else 0.0
        x_new = x - step
        if not lo < x_new < hi:
            x_new = 0.5 * (lo + hi)  # Newton left the bracket: bisect instead
        if abs(x_new - x) < 1e-14 or hi - lo < 1e-14:
            return x_new
        x = x_new
    return x


def exact_tangent_angles(
    center_rel: Sequence[float] | np.ndarray, qs: Sequence[np.ndarray]
) -> tuple[float, float] | None:
    """Exact tangent directions from the origin to ``center_rel + (E_1 + ... + E_k)``.

    ``qs`` are the shape matrices of centred ellipses ``E_j`` (see :func:`evo.ellipse.shape_matrix`);
    their Minkowski sum has support function ``sum_j sqrt(n^T Q_j n)``, so a tangent ray at
    direction ``psi`` is a root of ``|c| sin(alpha) = h(m(psi))`` with ``alpha`` its angle from the
    bearing to the centre. Returns ``(right_rad, left_rad)``, or None if the origin is inside.
    """
    c = v.point("center_rel", center_rel)
    return exact_tangent_angles_forms(float(c[0]), float(c[1]), quad_forms(qs))


def exact_tangent_angles_forms(
    cx: float, cy: float, forms: Sequence[QuadForm]
) -> tuple[float, float] | None:
    """:func:`exact_tangent_angles` on plain floats: centre ``(cx, cy)`` and ``(qxx, qxy, qyy)``
    forms (see :func:`evo.ellipse.quad_form`). The caller guarantees finite inputs."""
    d = math.hypot(cx, cy)
    if d <= _min_radius(forms):
        return None
    beta = math.atan2(cy, cx)
    r_max = _max_radius(forms)
    # Outside the circumscribed circle the circle's own tangent brackets the root from above.
    hi = math.asin(r_max / d) if d > r_max * (1.0 + 1e-9) else None
    alpha_r = _first_root(forms, d, beta, -1.0, hi)
    alpha_l = _first_root(forms, d, beta, +1.0, hi)
    if alpha_r is None or alpha_l is None:
        return None
    return beta - alpha_r, beta + alpha_l
