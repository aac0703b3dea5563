"""Headings outside the union of EAVOs: arcs on the speed circle, their union, the choice."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evo import choose
from evo.angles import wrap_pi
from evo.cones_batch import SCALAR_MAX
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


def test_scalar_and_numpy_arcs_agree():
    """The arc lists of the two paths are the same set."""
    rng = np.random.default_rng(11)
    n = SCALAR_MAX + 20
    apex, right, left, inside = _random_cones(rng, n)
    inside[3] = True
    big = sorted((round(s, 12), round(w, 12), j) for s, w, j in
                 choose._arcs_np(apex, right, left, inside, 18.0))
    small = sorted((round(s, 12), round(w, 12), j) for j in range(n) for s, w, _ in
                   choose._arcs_row(*apex[j], right[j], left[j], bool(inside[j]), 18.0, j))
    assert big == small


def test_margin_widens_every_arc_and_full_circle_is_reported():
    """A margin blocks headings just outside a cone; an 'inside' cone blocks everything."""
    arcs = [(0.5, 0.3, 0)]
    plain = choose.blocked_union(arcs, 0.0, 0.0)
    wide = choose.blocked_union(arcs, 0.0, 0.05)
    assert not plain.contains(0.48) and wide.contains(0.48)
    assert choose.blocked_union([(0.0, 2 * math.pi, 0)], 1.0, 0.0).full


def test_arcs_across_the_seam_merge():
    """Arcs either side of +-pi (offsets) become one interval; exits are its two ends."""
    b = choose.blocked_union([(math.pi - 0.2, 0.15, 0), (math.pi - 0.06, 0.3, 1)], 0.0, 0.0)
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
    b = choose.blocked_union(arcs, 0.0, 0.0)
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
    sym = choose.blocked_union([(-0.3, 0.6, 0)], 0.0, 0.0)
    assert choose.pick_side(sym, 0, 1.0, 0.0, 0.05) == -1
    assert choose.pick_side(sym, +1, 1.0, 0.0, 0.05) == +1
    lefty = choose.blocked_union([(-0.5, 0.6, 0)], 0.0, 0.0)  # exits at -0.5 and +0.1
    assert choose.pick_side(lefty, 0, 1.0, 0.0, 0.05) == +1
    near_tie = choose.blocked_union([(-0.32, 0.6, 0)], 0.0, 0.0)  # -0.32 vs +0.28
    assert choose.pick_side(near_tie, 0, 1.0, 0.0, 0.05) == -1
