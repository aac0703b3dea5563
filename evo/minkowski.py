"""Minkowski sum of two convex polygons, by both of the paper's methods (Appendix A.1).

Polygons are (n, 2) vertex arrays. Results are convex polygons, counter-clockwise, starting at
the lowest vertex (least y, then least x), with collinear vertices removed, so both methods
return the same vertex list for the same input.
"""

from __future__ import annotations

import numpy as np

from evo import _validate as v

#: Relative tolerance for calling three vertices collinear (cross product vs edge lengths).
COLLINEAR_RTOL = 1e-9  # sin of the angle between edges; a 1e6-gon turns 6e-6 per vertex


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area: positive for counter-clockwise vertex order."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _start_at_lowest(poly: np.ndarray) -> np.ndarray:
    """Rotate the vertex list to start at the lowest vertex (least y, then least x)."""
    k = int(np.lexsort((poly[:, 0], poly[:, 1]))[0])
    return np.roll(poly, -k, axis=0)


def normalise(poly: np.ndarray, name: str = "polygon") -> np.ndarray:
    """Counter-clockwise, starting at the lowest vertex, collinear vertices removed."""
    p = v.polygon(name, poly)
    if signed_area(p) < 0.0:
        p = p[::-1]
    return _start_at_lowest(drop_collinear(p))


def drop_collinear(poly: np.ndarray) -> np.ndarray:
    """Remove vertices whose two edges are parallel (within ``COLLINEAR_RTOL``)."""
    e_in = poly - np.roll(poly, 1, axis=0)
    e_out = np.roll(poly, -1, axis=0) - poly
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    scale = np.linalg.norm(e_in, axis=1) * np.linalg.norm(e_out, axis=1)
    keep = np.abs(cross) > COLLINEAR_RTOL * scale
    return poly[keep]


def minkowski_hull(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Method 1: convex hull of all ``m*n`` pairwise vertex sums (scipy's Qhull).

    O(mn log mn) time and O(mn) memory: 720 x 720 points at the paper's theta_m.
    """
    p = v.polygon("p", p)
    q = v.polygon("q", q)
    sums = (p[:, None, :] + q[None, :, :]).reshape(-1, 2)
    from scipy.spatial import ConvexHull  # here, not at import: the daemon needs no scipy

    hull = ConvexHull(sums)
    # For 2-D input Qhull lists the hull vertices counter-clockwise.
    return normalise(sums[hull.vertices], "hull")


def minkowski_merge(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Method 2: merge the ``m + n`` edge vectors sorted by polar angle; O(m + n).

    Both inputs must be convex. Starting from the sum of the two lowest vertices, the edges of
    both polygons, each already in increasing polar angle, are merged into one sequence (a
    stable sort of two sorted runs, which is linear) and accumulated.
    """
    p = normalise(p, "p")
    q = normalise(q, "q")
    edges = np.vstack((np.roll(p, -1, axis=0) - p, np.roll(q, -1, axis=0) - q))
    angle = np.mod(np.arctan2(edges[:, 1], edges[:, 0]), 2.0 * np.pi)
    order = np.argsort(angle, kind="stable")
    start = p[0] + q[0]
    verts = start + np.vstack((np.zeros((1, 2)), np.cumsum(edges[order][:-1], axis=0)))
    return _start_at_lowest(drop_collinear(verts))


def ellipse_sum_boundary(qs: list[np.ndarray], center: np.ndarray, n_points: int = 720) -> np.ndarray:
    """Exact boundary points of ``center + (E_1 + ... + E_k)`` for centred ellipses ``E_j``.

    The boundary point with outward normal ``n`` is the gradient of the support function,
    ``sum_j Q_j n / sqrt(n^T Q_j n)``; sampling ``n_points`` normals evenly gives a polygon
    inscribed in the exact sum (used for drawing and for areas, never for decisions).
    """
    t = np.arange(n_points) * (2.0 * np.pi / n_points)
    n = np.column_stack((np.cos(t), np.sin(t)))
    pts = np.zeros_like(n)
    for q in qs:
        qn = n @ q.T
        pts += qn / np.sqrt(np.einsum("ij,ij->i", n, qn))[:, None]
    return pts + np.asarray(center, dtype=float)
