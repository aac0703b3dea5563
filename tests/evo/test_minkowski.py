"""Minkowski sums of convex polygons: the paper's Method 1 (hull) and Method 2 (edge merge)."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from evo.angles import rotation
from evo.ellipse import boundary_points
from evo.minkowski import (
    ellipse_sum_boundary,
    minkowski_hull,
    minkowski_merge,
    signed_area,
)

axes = st.floats(0.5, 50.0)
angles = st.floats(-math.pi, math.pi)
coords = st.floats(-500.0, 500.0)


def _support(poly, n_dirs=3600):
    t = np.linspace(0, 2 * np.pi, n_dirs, endpoint=False)
    n = np.column_stack((np.cos(t), np.sin(t)))
    return (poly @ n.T).max(axis=0)


def _ellipses(a1, b1, t1, a2, b2, t2, cx, cy, step=math.pi / 90):
    p = boundary_points(a1, b1, step, orientation_rad=t1)
    q = boundary_points(a2, b2, step, orientation_rad=t2, center=(cx, cy))
    return p, q


@settings(max_examples=60, deadline=None)
@given(a1=axes, b1=axes, t1=angles, a2=axes, b2=axes, t2=angles, cx=coords, cy=coords)
@example(a1=0.5, b1=0.5, t1=1.0, a2=0.5, b2=0.5, t2=0.0, cx=208.875, cy=441.4375)  # CI, 2026-12-13
def test_methods_agree(a1, b1, t1, a2, b2, t2, cx, cy):
    """Method 1 and Method 2 give the same polygon: support functions and area to 1e-9 rel."""
    p, q = _ellipses(a1, b1, t1, a2, b2, t2, cx, cy)
    h1, h2 = minkowski_hull(p, q), minkowski_merge(p, q)
    scale = max(a1, b1) + max(a2, b2) + math.hypot(cx, cy)
    assert np.abs(_support(h1) - _support(h2)).max() <= 1e-9 * scale
    # Areas about a common local origin: the shoelace sum at |c| ~ 500 m loses ~1e-9 of a
    # 3 m^2 area to cancellation (hypothesis found it), which is rounding, not disagreement.
    o = h1.mean(axis=0)
    assert signed_area(h1 - o) == pytest.approx(signed_area(h2 - o), rel=1e-9)


def test_methods_give_the_same_vertices_for_generic_orientation():
    """With no parallel edges the two vertex lists coincide one for one."""
    p, q = _ellipses(3.0, 1.0, 0.3, 2.0, 1.5, 1.1 + 1e-3, 5.0, 1.0, step=math.pi / 360)
    h1, h2 = minkowski_hull(p, q), minkowski_merge(p, q)
    assert h1.shape == h2.shape == (1440, 2)
    assert np.abs(h1 - h2).max() <= 1e-9 * 10


def test_parallel_edges_are_merged():
    """Two equally oriented polygons have pairwise parallel edges; the sum has m vertices,
    not m + n (collinear vertices are dropped by both methods)."""
    p, q = _ellipses(3.0, 1.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0)
    h1, h2 = minkowski_hull(p, q), minkowski_merge(p, q)
    assert len(h1) == len(h2) == 180
    assert np.allclose(h1, h2, atol=1e-9)


@pytest.mark.parametrize(("r1", "r2"), [(1.0, 1.0), (39.2, 39.2), (2.0, 7.5)])
def test_two_circles_sum_to_a_circle(r1, r2):
    """Appendix A.2: the sum of circles r1 and r2 is the circle r1 + r2 (vertices at radius
    r1 + r2 when the discretisations align)."""
    p = boundary_points(r1, r1, math.pi / 360)
    q = boundary_points(r2, r2, math.pi / 360, center=(10.0, -4.0))
    s = minkowski_merge(p, q)
    rad = np.hypot(s[:, 0] - 10.0, s[:, 1] + 4.0)
    assert np.allclose(rad, r1 + r2, rtol=1e-12)
    assert len(s) == 720


@settings(max_examples=30, deadline=None)
@given(a1=axes, b1=axes, t1=angles, a2=axes, b2=axes, t2=angles, cx=coords, cy=coords,
       rot=angles, dx=coords, dy=coords)
def test_rotation_and_translation_invariance(a1, b1, t1, a2, b2, t2, cx, cy, rot, dx, dy):
    """sum(R p + u, R q + w) = R sum(p, q) + u + w, compared by support functions."""
    p, q = _ellipses(a1, b1, t1, a2, b2, t2, cx, cy)
    r = rotation(rot)
    u, w = np.array([dx, dy]), np.array([dy, -dx])
    moved = minkowski_merge(p @ r.T + u, q @ r.T + w)
    expect = minkowski_merge(p, q) @ r.T + u + w
    scale = max(a1, b1) + max(a2, b2) + math.hypot(cx, cy) + 2 * math.hypot(dx, dy)
    assert np.abs(_support(moved) - _support(expect)).max() <= 1e-9 * scale


@settings(max_examples=30, deadline=None)
@given(a1=axes, b1=axes, t1=angles, a2=axes, b2=axes, t2=angles, cx=coords, cy=coords)
def test_commutative_and_support_additive(a1, b1, t1, a2, b2, t2, cx, cy):
    """p + q = q + p, and the sum's support function is the sum of the supports."""
    p, q = _ellipses(a1, b1, t1, a2, b2, t2, cx, cy)
    s = minkowski_merge(p, q)
    scale = max(a1, b1) + max(a2, b2) + math.hypot(cx, cy)
    assert np.abs(_support(s) - _support(minkowski_merge(q, p))).max() <= 1e-9 * scale
    assert np.abs(_support(s) - (_support(p) + _support(q))).max() <= 1e-9 * scale


def test_discretised_sum_converges_to_the_exact_one():
    """The polygon sum approaches the exact ellipse sum (support-function boundary) as
    theta_m -> 0: the area error shrinks roughly as theta_m^2."""
    from evo.ellipse import shape_matrix

    qs = [shape_matrix(39.2, 26.1, 0.0), shape_matrix(39.2, 26.1, 2.5)]
    exact = signed_area(ellipse_sum_boundary(qs, np.zeros(2), 20000))
    errs = []
    for n in (90, 360, 1440):
        step = 2 * math.pi / n
        p = boundary_points(39.2, 26.1, step)
        q = boundary_points(39.2, 26.1, step, orientation_rad=2.5)
        errs.append(abs(signed_area(minkowski_merge(p, q)) - exact) / exact)
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] / errs[2] > 8  # second order: x4 points, ~x16 smaller error
    assert errs[2] < 1e-4


def test_clockwise_input_is_accepted():
    """Either vertex order gives the same sum."""
    p, q = _ellipses(3.0, 1.0, 0.2, 1.0, 2.0, 0.9, 1.0, 1.0)
    assert np.allclose(minkowski_merge(p[::-1], q), minkowski_merge(p, q))


def test_bad_polygons_are_refused():
    """Too few vertices or non-finite coordinates raise ValueError naming the argument."""
    good = boundary_points(1.0, 1.0, math.pi / 8)
    with pytest.raises(ValueError, match="p"):
        minkowski_merge(np.zeros((2, 2)), good)
    bad = good.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="q"):
        minkowski_hull(good, bad)
