"""Exact batched cones: closed forms, agreement with the scalar exact method, invariants."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evo import cones_batch as cb
from evo.ellipse import shape_matrix
from evo.overlap import separation_margin_m
from evo.tangents import exact_tangent_angles

axis = st.floats(1.0, 40.0)
angle = st.floats(-math.pi, math.pi)


def _forms(n, rng):
    own = cb.ellipse_form(30.0, 15.0, 0.4)
    intr = cb.ellipse_forms(rng.uniform(3, 40, n), rng.uniform(3, 40, n), rng.uniform(-3, 3, n))
    return cb.sum_forms(own, intr)


def _q(f):
    return np.array([[f[0], f[1]], [f[1], f[2]]])


@pytest.mark.parametrize("n", [1, 40])
def test_two_circles_give_the_closed_form_half_angle(n):
    """Circles r1, r2 at distance d: the cone is the bearing +- asin((r1 + r2) / d) (both paths)."""
    rng = np.random.default_rng(0)
    d = rng.uniform(60, 500, n)
    beta = rng.uniform(-math.pi, math.pi, n)
    c = np.column_stack((d * np.cos(beta), d * np.sin(beta)))
    r1, r2 = 12.0, rng.uniform(5, 30, n)
    forms = cb.sum_forms((r1 * r1, 0.0, r1 * r1), np.column_stack((r2 * r2, 0 * r2, r2 * r2)))
    right, left, inside = cb.exact_cones(c, forms)
    half = np.arcsin((r1 + r2) / d)
    assert not inside.any()
    np.testing.assert_allclose(np.remainder(beta - half - right + 1, 2 * math.pi) - 1, 0,
                               atol=1e-10)
    np.testing.assert_allclose(left - right, 2 * half, atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(a1=axis, b1=axis, t1=angle, a2=axis, b2=axis, t2=angle, d=st.floats(5, 600),
       beta=angle)
def test_batched_edges_equal_the_scalar_exact_method(a1, b1, t1, a2, b2, t2, d, beta):
    """Every row of the numpy path equals evo.tangents.exact_tangent_angles (1e-9 rad)."""
    c = np.array([d * math.cos(beta), d * math.sin(beta)])
    forms = cb.sum_forms(cb.ellipse_form(a1, b1, t1), np.array([cb.ellipse_form(a2, b2, t2)]))
    rows = np.repeat(c[None], cb.SCALAR_MAX + 1, 0)
    right, left, inside = cb.exact_cones(rows, np.repeat(forms, cb.SCALAR_MAX + 1, 0))
    ref = exact_tangent_angles(c, [shape_matrix(a1, b1, t1), shape_matrix(a2, b2, t2)])
    if ref is None:
        assert inside.all()
        return
    if inside[0]:  # the coarse near scan may call a cone wider than pi - pi/65 "inside"
        assert ref[1] - ref[0] > math.pi - math.pi / 65 - 1e-6
        return
    assert abs(math.remainder(right[0] - ref[0], 2 * math.pi)) < 1e-9
    assert abs(math.remainder(left[0] - ref[1], 2 * math.pi)) < 1e-9


def test_scalar_and_numpy_paths_agree():
    """The pure-Python rows and the numpy rows give the same edges and inside flags."""
    rng = np.random.default_rng(5)
    c = rng.uniform(-300, 300, (60, 2))
    forms = _forms(60, rng)
    r_np, l_np, i_np = cb._exact_cones_np(c, forms)
    for j in range(60):
        r_s, l_s, i_s = cb.exact_cones(c[j:j + 1], forms[j:j + 1])
        assert bool(i_s[0]) == bool(i_np[j])
        if not i_np[j]:
            assert abs(r_s[0] - r_np[j]) < 1e-12 and abs(l_s[0] - l_np[j]) < 1e-12


@settings(max_examples=40, deadline=None)
@given(phi=angle, seed=st.integers(0, 1000))
def test_rotating_the_scene_rotates_the_cones(phi, seed):
    """Rotating centres and every ellipse by phi rotates both edges by phi."""
    rng = np.random.default_rng(seed)
    n = 20
    c = rng.uniform(-400, 400, (n, 2))
    a, b, t = rng.uniform(3, 30, n), rng.uniform(3, 30, n), rng.uniform(-3, 3, n)
    f1 = cb.sum_forms(cb.ellipse_form(25, 12, 0.2), cb.ellipse_forms(a, b, t))
    f2 = cb.sum_forms(cb.ellipse_form(25, 12, 0.2 + phi), cb.ellipse_forms(a, b, t + phi))
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    r1, l1, i1 = cb.exact_cones(c, f1)
    r2, l2, i2 = cb.exact_cones(c @ rot.T, f2)
    assert (i1 == i2).all()
    ok = ~i1
    np.testing.assert_allclose(np.remainder(r2[ok] - r1[ok] - phi + 1, 2 * math.pi) - 1, 0,
                               atol=1e-9)
    np.testing.assert_allclose((l2 - r2)[ok], (l1 - r1)[ok], atol=1e-9)


def test_origin_inside_the_sum_is_inside():
    """A centre closer than the sum of minor semi-axes, or coincident, is 'inside'."""
    forms = cb.sum_forms(cb.ellipse_form(20, 10, 0), np.array([cb.ellipse_form(20, 10, 1.0)]))
    for c in ([0.0, 0.0], [5.0, 3.0], [19.0, 0.0]):
        _, _, inside = cb.exact_cones(np.array([c]), forms)
        assert inside[0]


def test_entry_time_of_circles_matches_the_quadratic():
    """Circles: the entry time solves |c - t w| = r1 + r2 (smaller root)."""
    rng = np.random.default_rng(2)
    n = 30
    c = np.column_stack((rng.uniform(100, 400, n), rng.uniform(-30, 30, n)))
    w = np.column_stack((rng.uniform(10, 40, n), rng.uniform(-2, 2, n)))
    r = 25.0
    forms = cb.sum_forms((100.0, 0.0, 100.0), np.tile([225.0, 0.0, 225.0], (n, 1)))
    right, left, inside = cb.exact_cones(c, forms)
    for rows in (slice(0, 3), slice(0, n)):  # scalar path, numpy path
        t = cb.entry_times(c[rows], forms[rows], w[rows], right[rows], left[rows], inside[rows])
        cw, ww, cc = (c[rows] * w[rows]).sum(1), (w[rows] ** 2).sum(1), (c[rows] ** 2).sum(1)
        disc = cw * cw - ww * (cc - r * r)
        hit = disc > 0
        expect = np.where(hit, (cw - np.sqrt(np.maximum(disc, 0))) / ww, np.inf)
        np.testing.assert_allclose(t[hit], expect[hit], rtol=1e-9)
        assert np.isinf(t[~hit]).all()


def test_entry_time_is_when_the_ellipses_first_touch():
    """Ellipses: the domains touch at t_in (gap 0) and are apart just before it, for every row
    that hits (numpy path), and the pure-Python path gives the same times."""
    from evo.cones_scalar import entry_time_scalar

    rng = np.random.default_rng(7)
    n = 300
    c = rng.uniform(-400, 400, (n, 2))
    forms = _forms(n, rng)
    w = c / np.linalg.norm(c, axis=1)[:, None] * 20 + rng.uniform(-15, 15, (n, 2))
    right, left, inside = cb.exact_cones(c, forms)
    t = cb.entry_times(c, forms, w, right, left, inside)
    hits = np.flatnonzero(np.isfinite(t) & (t > 0.0))
    assert hits.size > 50
    for j in hits:
        qs = [_q(f) for f in forms[j]]
        assert abs(separation_margin_m(c[j] - t[j] * w[j], qs)) < 1e-6
        assert separation_margin_m(c[j] - 0.99 * t[j] * w[j], qs) > 0
        scalar = entry_time_scalar(*c[j], *w[j], forms[j].tolist())
        assert scalar == pytest.approx(t[j], rel=1e-9, abs=1e-9)


def test_truncated_cone_depends_on_the_horizon():
    """A velocity in the cone is in the truncated cone iff its entry time is within T."""
    c = np.array([[300.0, 0.0]])
    forms = cb.sum_forms(cb.ellipse_form(20, 10, 0), np.array([cb.ellipse_form(20, 10, 0)]))
    w = np.array([[20.0, 0.0]])  # enters when the centres are 40 m apart: t = 13 s
    assert cb.truncated_contains(c, forms, w, 14.0)[0]
    assert not cb.truncated_contains(c, forms, w, 12.0)[0]
    assert not cb.truncated_contains(c, forms, np.array([[0.0, 20.0]]), 1e9)[0]


def test_domain_gaps_match_the_exact_margin():
    """Batched gaps equal evo.overlap.separation_margin_m (and d - r1 - r2 for circles)."""
    rng = np.random.default_rng(3)
    c = rng.uniform(-90, 90, (40, 2))
    forms = _forms(40, rng)
    g = cb.domain_gaps(c, forms)
    ref = [separation_margin_m(c[j], [_q(f) for f in forms[j]]) for j in range(40)]
    np.testing.assert_allclose(g, ref, atol=1e-9)
    circ = cb.sum_forms((25.0, 0.0, 25.0), np.array([[100.0, 0.0, 100.0]]))
    assert cb.domain_gaps(np.array([[40.0, 30.0]]), circ)[0] == pytest.approx(50 - 15, abs=1e-9)


def test_inflation_disc_grows_the_cone():
    """Adding an uncertainty disc never narrows a cone and equals a bigger circle for circles."""
    c = np.array([[200.0, 40.0]])
    base = cb.sum_forms((100.0, 0.0, 100.0), np.array([[100.0, 0.0, 100.0]]))
    infl = cb.sum_forms((100.0, 0.0, 100.0), np.array([[100.0, 0.0, 100.0]]), np.array([5.0]))
    big = cb.sum_forms((100.0, 0.0, 100.0), np.array([[225.0, 0.0, 225.0]]))
    r0, l0, _ = cb.exact_cones(c, base)
    r1, l1, _ = cb.exact_cones(c, infl)
    r2, l2, _ = cb.exact_cones(c, big)
    assert l1[0] - r1[0] > l0[0] - r0[0]
    assert r1[0] == pytest.approx(r2[0], abs=1e-12) and l1[0] == pytest.approx(l2[0], abs=1e-12)
