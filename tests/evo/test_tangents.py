"""Tangent directions: the paper's slope agreement, polygon extremes, and the exact method."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from evo.ellipse import boundary_points, shape_matrix
from evo.minkowski import minkowski_merge
from evo.tangents import (
    exact_tangent_angles,
    polygon_tangents_extreme,
    polygon_tangents_paper,
)


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


@settings(max_examples=100, deadline=None)
@given(r1=st.floats(0.5, 50), r2=st.floats(0.5, 50), d=st.floats(1.0, 5000),
       beta=st.floats(-math.pi, math.pi))
def test_exact_matches_asin_for_circles(r1, r2, d, beta):
    """Two circles: the exact tangents are bearing -+ asin((r1 + r2) / d)."""
    assume(d > (r1 + r2) * 1.001)
    c = d * np.array([math.cos(beta), math.sin(beta)])
    qs = [shape_matrix(r1, r1), shape_matrix(r2, r2)]
    right, left = exact_tangent_angles(c, qs)
    half = math.asin((r1 + r2) / d)
    assert _wrap(right - (beta - half)) == pytest.approx(0.0, abs=1e-9)
    assert _wrap(left - (beta + half)) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("method", [polygon_tangents_paper, polygon_tangents_extreme])
def test_polygon_methods_match_asin_for_circles(method):
    """Discretised circles at pi/360: both polygon methods are within 1e-4 rad of asin(R/d)."""
    r, d = 39.2, 500.0
    p = boundary_points(r, r, math.pi / 360)
    q = boundary_points(r, r, math.pi / 360, center=(d, 0.0))
    t = method(minkowski_merge(p, q), np.zeros(2))
    half = math.asin(2 * r / d)
    assert t.right_rad == pytest.approx(-half, abs=1e-4)
    assert t.left_rad == pytest.approx(half, abs=1e-4)
    assert not t.fallback


def _ellipse_case(theta_m, d=500.0, hb=2.8):
    p = boundary_points(39.2, 26.13, theta_m, orientation_rad=-0.3)
    q = boundary_points(39.2, 26.13, theta_m, orientation_rad=hb, center=(d, 40.0))
    return minkowski_merge(p, q)


def test_discretised_cone_converges_to_exact():
    """Ellipses: the polygon cone approaches the exact cone as theta_m -> 0; at the paper's
    pi/360 the polygon-extreme error is below 1e-5 rad and the slope-agreement one below 1e-4."""
    qs = [shape_matrix(39.2, 26.13, -0.3), shape_matrix(39.2, 26.13, 2.8)]
    right, left = exact_tangent_angles(np.array([500.0, 40.0]), qs)
    errs = []
    for n in (36, 90, 360, 720, 2880):
        hull = _ellipse_case(2 * math.pi / n)
        t = polygon_tangents_extreme(hull, np.zeros(2))
        errs.append(max(abs(t.right_rad - right), abs(t.left_rad - left)))
    assert all(e1 > e2 for e1, e2 in zip(errs, errs[1:], strict=False))
    assert errs[3] < 1e-5  # pi/360
    paper = polygon_tangents_paper(_ellipse_case(math.pi / 360), np.zeros(2))
    assert max(abs(paper.right_rad - right), abs(paper.left_rad - left)) < 1e-4
    # the polygon is inscribed in the exact sum, so its cone can only be narrower
    assert t.right_rad >= right - 1e-12 and t.left_rad <= left + 1e-12


@settings(max_examples=60, deadline=None)
@given(a1=st.floats(1, 50), b1=st.floats(1, 50), t1=st.floats(-3.1, 3.1),
       a2=st.floats(1, 50), b2=st.floats(1, 50), t2=st.floats(-3.1, 3.1),
       d=st.floats(5, 3000), beta=st.floats(-3.1, 3.1))
def test_exact_tangents_are_tangent(a1, b1, t1, a2, b2, t2, d, beta):
    """At each exact edge the support line through the apex touches the sum: the ray just
    inside the edge meets the obstacle, the ray just outside misses it."""
    assume(d > (max(a1, b1) + max(a2, b2)) * 1.01)
    c = d * np.array([math.cos(beta), math.sin(beta)])
    qs = [shape_matrix(a1, b1, t1), shape_matrix(a2, b2, t2)]
    right, left = exact_tangent_angles(c, qs)

    def gap(psi):  # >0: the line at psi misses the obstacle on that side
        m = np.array([math.sin(psi), -math.cos(psi)])
        return abs(m @ c) - sum(math.sqrt(m @ q @ m) for q in qs)

    eps = 1e-6
    assert gap(right) == pytest.approx(0.0, abs=1e-7 * d)
    assert gap(left) == pytest.approx(0.0, abs=1e-7 * d)
    assert gap(right - eps) > 0 > gap(right + eps)
    assert gap(left + eps) > 0 > gap(left - eps)


@settings(max_examples=40, deadline=None)
@given(rot=st.floats(-3.1, 3.1), dx=st.floats(-1e3, 1e3), dy=st.floats(-1e3, 1e3))
def test_exact_cone_rotates_with_the_scene(rot, dx, dy):
    """Rotating the scene by rot rotates both edges by rot; translating the pair changes nothing
    (the cone depends on c_B - c_A only); swapping A and B gives the opposite cone."""
    c = np.array([400.0, 50.0])
    base = exact_tangent_angles(c, [shape_matrix(30, 10, 0.2), shape_matrix(20, 15, 1.0)])
    cr = np.array([[math.cos(rot), -math.sin(rot)], [math.sin(rot), math.cos(rot)]]) @ c
    turned = exact_tangent_angles(cr, [shape_matrix(30, 10, 0.2 + rot),
                                       shape_matrix(20, 15, 1.0 + rot)])
    for e0, e1 in zip(base, turned, strict=True):
        assert _wrap(e1 - e0 - rot) == pytest.approx(0.0, abs=1e-9)
    swapped = exact_tangent_angles(-c, [shape_matrix(20, 15, 1.0), shape_matrix(30, 10, 0.2)])
    assert _wrap(swapped[0] - base[0] - math.pi) == pytest.approx(0.0, abs=1e-9)
    assert _wrap(swapped[1] - base[1] - math.pi) == pytest.approx(0.0, abs=1e-9)


def test_near_field_uses_the_grid_and_finds_wide_cones():
    """Close to a long obstacle (inside its circumscribed circle) the cone is still exact, and
    an edge can lie more than pi/2 from the bearing to the centre."""
    qs = [shape_matrix(100.0, 1.0, math.pi / 2), shape_matrix(1.0, 1.0)]  # a wall along y
    c = np.array([5.0, 60.0])  # the wall spans x 3..7, y -41..161: the apex faces it 3 m away
    right, left = exact_tangent_angles(c, qs)
    beta = math.atan2(c[1], c[0])
    assert beta - right > math.pi / 2
    step = math.pi / 3600
    dense = minkowski_merge(boundary_points(100.0, 1.0, step, orientation_rad=math.pi / 2),
                            boundary_points(1.0, 1.0, step, center=c))
    ref = polygon_tangents_extreme(dense, np.zeros(2))
    assert right == pytest.approx(ref.right_rad, abs=1e-5)
    assert left == pytest.approx(ref.left_rad, abs=1e-5)


def test_inside_gives_none():
    """An apex inside the obstacle has no tangent: every method returns None."""
    qs = [shape_matrix(39.2, 26.1), shape_matrix(39.2, 26.1)]
    assert exact_tangent_angles(np.array([50.0, 0.0]), qs) is None
    hull = minkowski_merge(boundary_points(39.2, 26.1, math.pi / 90),
                           boundary_points(39.2, 26.1, math.pi / 90, center=(50.0, 0.0)))
    assert polygon_tangents_paper(hull, np.zeros(2)) is None
    assert polygon_tangents_extreme(hull, np.zeros(2)) is None


def test_paper_method_falls_back_when_nothing_agrees():
    """With an eps_agree too small for the discretisation no vertex qualifies; the best-agreeing
    vertex is used and the fallback is reported."""
    hull = _ellipse_case(math.pi / 18)
    t = polygon_tangents_paper(hull, np.zeros(2), eps_agree=1e-9)
    assert t.fallback
    assert t.left_rad > t.right_rad


def test_bad_arguments():
    """A non-2-vector apex or a non-positive eps_agree is refused by name."""
    hull = _ellipse_case(math.pi / 18)
    with pytest.raises(ValueError, match="apex"):
        polygon_tangents_paper(hull, np.zeros(3))
    with pytest.raises(ValueError, match="eps_agree"):
        polygon_tangents_paper(hull, np.zeros(2), eps_agree=0.0)
    with pytest.raises(ValueError, match="center_rel"):
        exact_tangent_angles([math.nan, 1.0], [shape_matrix(1, 1)])
