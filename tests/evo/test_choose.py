"""Headings outside the union of EAVOs: arcs on the speed circle, their union, the choice."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evo import choose
from evo.angles import wrap_pi
from evo.vo_cone import Cone

GRID = np.linspace(-math.pi, math.pi, 1441)[:-1]


def _random_cones(rng, n):
    apex = rng.uniform(-35, 35, (n, 2))
    right = rng.uniform(-math.pi, math.pi, n)
    left = right + rng.uniform(0.05, 2.5, n)
    return apex, right, left, np.zeros(n, bool)


def _brute_blocked(apex, right, left, speed, heading):
    """Blocked flags of GRID headings by direct cone membership (evo.vo_cone.Cone)."""
    cones = [Cone(float(a[0]), float(a[1]), float(r), float(lf)) for a, r, lf in
             zip(apex, right, left, strict=True)]
    pts = [speed * np.array([math.cos(heading + x), math.sin(heading + x)]) for x in GRID]
    return np.array([any(c.contains(p) for c in cones) for p in pts])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), speed=st.floats(5.0, 40.0), n=st.integers(1, 30))
def test_union_of_arcs_is_exactly_the_blocked_headings(seed, speed, n):
    """A heading is blocked by the union iff its velocity lies in some cone (grid check, both
    the pure-Python and the numpy arc paths)."""
    rng = np.random.default_rng(seed)
    apex, right, left, inside = _random_cones(rng, n)
    heading = float(rng.uniform(-math.pi, math.pi))
    blocked = choose.blocked_union(choose.speed_circle_arcs(apex, right, left, inside, speed),
                                   heading, 0.0)
    got = np.array([blocked.contains(x) for x in GRID])
    want = _brute_blocked(apex, right, left, speed, heading)
    # Grid points within 1e-6 rad of an edge may go either way.
    mismatch = np.flatnonzero(got != want)
    for k in mismatch:
        x = GRID[k]
        assert blocked.contains(x - 1e-6) != blocked.contains(x + 1e-6) or \
            _edge_near(apex, right, left, speed, heading + x)


def _edge_near(apex, right, left, speed, psi):
    v = speed * np.array([math.cos(psi), math.sin(psi)])
    for a, r, lf in zip(apex, right, left, strict=True):
        ang = math.atan2(v[1] - a[1], v[0] - a[0])
        if min(abs(wrap_pi(ang - r)), abs(wrap_pi(ang - lf))) < 1e-5:
            return True
    return False


def test_apex_at_the_origin_blocks_exactly_the_cone():
    """A cone whose apex is the origin (a still intruder) blocks headings (right, left) exactly."""
    st, w, rows = choose.speed_circle_arcs(np.zeros((1, 2)), np.array([0.3]), np.array([1.1]),
                                           np.array([False]), 12.0)
    assert len(st) == 1 and rows[0] == 0
    assert st[0] == pytest.approx(0.3) and w[0] == pytest.approx(0.8)


def test_fast_intruder_cone_can_cut_two_arcs_and_inside_blocks_all():
    """An apex outside the speed circle can cut it twice; an inside row blocks 2 pi."""
    st, w, _ = choose.speed_circle_arcs(np.array([[0.0, -30.0]]), np.array([math.pi / 2 - 0.1]),
                                        np.array([math.pi / 2 + 0.1]), np.array([False]), 10.0)
    assert len(st) == 2  # the cone crosses the circle at its near and far side
    st, w, _ = choose.speed_circle_arcs(np.zeros((1, 2)), np.array([np.nan]), np.array([np.nan]),
                                        np.array([True]), 10.0)
    assert list(w) == [2 * math.pi]


def _arcs(items):
    """(start, width, row) tuples as the arrays speed_circle_arcs returns."""
    return (np.array([x[0] for x in items]), np.array([x[1] for x in items]),
            np.array([x[2] for x in items]))


def test_margin_widens_every_arc_and_full_circle_is_reported():
    """A margin blocks headings just outside a cone; an 'inside' cone blocks everything."""
    arcs = [(0.5, 0.3, 0)]
    plain = choose.blocked_union(_arcs(arcs), 0.0, 0.0)
    wide = choose.blocked_union(_arcs(arcs), 0.0, 0.05)
    assert not plain.contains(0.48) and wide.contains(0.48)
    assert choose.blocked_union(_arcs([(0.0, 2 * math.pi, 0)]), 1.0, 0.0).full


def test_arcs_across_the_seam_merge():
    """Arcs either side of +-pi (offsets) become one interval; exits are its two ends."""
    b = choose.blocked_union(_arcs([(math.pi - 0.2, 0.15, 0), (math.pi - 0.06, 0.3, 1)]), 0.0,
                             0.0)
    assert len(b.intervals) == 1
    cw, ccw = b.exits(math.pi)
    assert cw == pytest.approx(math.pi - 0.2) and ccw == pytest.approx(math.pi + 0.24)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), target=st.floats(-3.0, 3.0), reach=st.floats(0.05, 1.0))
def test_nearest_free_is_free_within_reach_and_nearest(seed, target, reach):
    """The chosen offset is free, within [-reach, reach], and no free grid point is nearer."""
    rng = np.random.default_rng(seed)
    arcs = [(float(s), float(w), 0) for s, w in zip(rng.uniform(-3, 3, 4),
                                                    rng.uniform(0.01, 0.6, 4), strict=True)]
    b = choose.blocked_union(_arcs(arcs), 0.0, 0.0)
    x = choose.nearest_free(b, target, -reach, reach)
    grid = np.linspace(-reach, reach, 2001)
    free = [g for g in grid if not b.contains(g)]
    if x is None:
        assert not free
        return
    assert -reach - 1e-12 <= x <= reach + 1e-12
    assert not b.contains(x)
    assert all(abs(g - target) >= abs(x - target) - 1e-9 for g in free)


def test_pick_side_keeps_the_committed_side_and_prefers_clockwise_on_a_tie():
    """Committed sides stick; a symmetric blockage goes clockwise; a much better left wins."""
    sym = choose.blocked_union(_arcs([(-0.3, 0.6, 0)]), 0.0, 0.0)
    assert choose.pick_side(sym, 0, 1.0, 0.0, 0.05) == -1
    assert choose.pick_side(sym, +1, 1.0, 0.0, 0.05) == +1
    lefty = choose.blocked_union(_arcs([(-0.5, 0.6, 0)]), 0.0, 0.0)  # exits at -0.5 and +0.1
    assert choose.pick_side(lefty, 0, 1.0, 0.0, 0.05) == +1
    near_tie = choose.blocked_union(_arcs([(-0.32, 0.6, 0)]), 0.0, 0.0)  # -0.32 vs +0.28
    assert choose.pick_side(near_tie, 0, 1.0, 0.0, 0.05) == -1


def test_python_and_numpy_paths_agree():
    """Arcs and their union are the same whether computed in plain Python or with numpy."""
    rng = np.random.default_rng(11)
    n = choose.SMALL * 5
    apex, right, left, inside = _random_cones(rng, n)
    inside[3] = True
    right[3] = left[3] = np.nan
    big = choose.speed_circle_arcs(apex, right, left, inside, 18.0)
    owner = np.asarray(big[2])
    for j in range(n):
        ss, ws, _ = choose._arcs_py(apex[j:j + 1], right[j:j + 1], left[j:j + 1],
                                    inside[j:j + 1], 18.0)
        mine = owner == j
        u_py = choose._union_py(ss, ws, 0.0, 0.0)
        u_np = choose._union_py(np.asarray(big[0])[mine].tolist(),
                                np.asarray(big[1])[mine].tolist(), 0.0, 0.0)
        assert u_py.full == u_np.full
        np.testing.assert_allclose(np.array(u_py.intervals).reshape(-1, 2),
                                   np.array(u_np.intervals).reshape(-1, 2), atol=1e-9)
    rows = np.flatnonzero(~inside)
    arcs = choose.speed_circle_arcs(apex[rows], right[rows], left[rows], inside[rows], 18.0)
    u_np = choose.blocked_union(arcs, 0.4, 0.01)
    u_py = choose._union_py(arcs[0], arcs[1], 0.4, 0.01)
    assert u_np.full == u_py.full
    np.testing.assert_allclose(np.array(u_np.intervals), np.array(u_py.intervals), atol=1e-12)
