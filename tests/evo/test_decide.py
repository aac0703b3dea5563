"""The pair decision (what the simulator and the daemon call): cones, rules, memory."""

import math

import numpy as np
import pytest

from evo.decide import (
    PairConfig,
    PairMemory,
    PairSnapshot,
    Phase,
    Vehicle,
    decide_pair,
    relative_cone,
)
from evo.domain import Ellipse, size_head_on
from evo.rules import Rule

PHI = math.pi / 3
DOM = size_head_on(500.0, 20.0, 0.2, PHI)


def _snap(ax=0.0, ay=0.0, ah=0.0, bx=500.0, by=0.0, bh=math.pi, dom=DOM, speed=20.0):
    return PairSnapshot(Vehicle(ax, ay, ah, speed, dom), Vehicle(bx, by, bh, 20.0, dom), 500, 0)


@pytest.mark.parametrize("method", ["exact", "paper", "polygon"])
def test_head_on_start_turns_clockwise_within_the_limit(method):
    """Scenario 1 at t=0: A's velocity is in EAVO; A turns right by at most phi*tau, and the
    near-edge heading is twice the relative cone's right edge (equal speeds)."""
    cfg = PairConfig(turn_rate_rad_s=PHI, cone=method)
    dec = decide_pair(_snap(), PairMemory(), cfg)
    assert dec.in_conflict and dec.closing
    assert -cfg.max_turn_rad - 1e-12 <= dec.heading_rad < 0.0
    assert dec.edge_heading_rad == pytest.approx(2 * dec.relative_cone.right_rad, abs=1e-9)
    assert dec.phase is Phase.AVOIDING and dec.memory.avoided


def test_cone_methods_agree_at_pi_over_360():
    """Exact, paper and polygon-extreme cones agree to 1e-4 rad at theta_m = pi/360."""
    snap = _snap(ax=50.0, ay=-10.0, ah=-0.25, bx=420.0, by=5.0)
    cones = [relative_cone(snap, PairConfig(turn_rate_rad_s=PHI, cone=m))[0]
             for m in ("exact", "paper", "polygon")]
    for c in cones[1:]:
        assert c.right_rad == pytest.approx(cones[0].right_rad, abs=1e-4)
        assert c.left_rad == pytest.approx(cones[0].left_rad, abs=1e-4)


def test_minkowski_methods_give_the_same_decision():
    """Method 1 (hull) and Method 2 (merge) lead to the same cone and heading."""
    snap = _snap(ah=-0.1, by=20.0)
    d1 = decide_pair(snap, PairMemory(), PairConfig(turn_rate_rad_s=PHI, cone="paper",
                                                    minkowski="hull"))
    d2 = decide_pair(snap, PairMemory(), PairConfig(turn_rate_rad_s=PHI, cone="paper",
                                                    minkowski="merge"))
    assert d1.relative_cone.right_rad == pytest.approx(d2.relative_cone.right_rad, abs=1e-12)
    assert d1.heading_rad == pytest.approx(d2.heading_rad, abs=1e-12)


def test_circle_domains_use_the_closed_form():
    """Circles of radius a: half-angle asin(2a/d) whatever the cone method."""
    circ = Ellipse.circle(DOM.a_m)
    cone, _, _ = relative_cone(_snap(dom=circ), PairConfig(turn_rate_rad_s=PHI, cone="paper"))
    assert cone.apex_angle_rad == pytest.approx(2 * math.asin(2 * DOM.a_m / 500.0), abs=1e-12)


def test_ellipse_cone_is_narrower_than_the_circle_cone():
    """Head-on, the elliptic domain's cone is narrower than the circle-of-radius-a cone."""
    cfg = PairConfig(turn_rate_rad_s=PHI)
    e = relative_cone(_snap(), cfg)[0].apex_angle_rad
    c = relative_cone(_snap(dom=Ellipse.circle(DOM.a_m)), cfg)[0].apex_angle_rad
    assert e < c


def test_clear_when_the_miss_distance_is_large():
    """An intruder passing 300 m to the side is not a conflict: keep the heading."""
    dec = decide_pair(_snap(by=300.0), PairMemory(), PairConfig(turn_rate_rad_s=PHI))
    assert not dec.in_conflict
    assert dec.rule is Rule.CLEAR and dec.heading_rad == 0.0


def test_hold_then_reback():
    """After an avoidance: hold the heading while closing, turn toward the goal once separating
    (Solution 2), never before."""
    cfg = PairConfig(turn_rate_rad_s=PHI)
    mem = PairMemory(avoided=True, phase=Phase.AVOIDING)
    closing = decide_pair(_snap(ah=-0.3, ay=-20.0, bx=300.0), mem, cfg)
    assert closing.rule is Rule.HOLD_CLOSING and closing.heading_rad == -0.3
    passed = decide_pair(_snap(ax=260.0, ay=-70.0, ah=-0.3, bx=240.0), mem, cfg)
    assert passed.rule is Rule.REBACK and not passed.closing
    goal = math.atan2(70.0, 240.0)
    assert passed.heading_rad == pytest.approx(min(goal, -0.3 + cfg.max_turn_rad))


def test_overlapping_domains_are_blocked_everywhere():
    """Already inside B_hat: every direction is blocked, A turns at the limit."""
    dec = decide_pair(_snap(bx=40.0), PairMemory(), PairConfig(turn_rate_rad_s=PHI))
    assert dec.relative_cone.inside and dec.in_conflict
    assert dec.rule is Rule.MAX_TURN


def test_decision_is_pure():
    """The same snapshot and memory give the same decision, and inputs are not modified."""
    cfg = PairConfig(turn_rate_rad_s=PHI, cone="paper")
    snap, mem = _snap(), PairMemory()
    d1, d2 = decide_pair(snap, mem, cfg), decide_pair(snap, mem, cfg)
    assert d1.heading_rad == d2.heading_rad and d1.rule is d2.rule
    assert np.array_equal(d1.obstacle, d2.obstacle)
    assert mem == PairMemory()


@pytest.mark.parametrize(
    ("build", "name"),
    [
        (lambda: Vehicle(math.nan, 0, 0, 20, DOM), "x_m"),
        (lambda: Vehicle(0, 0, math.inf, 20, DOM), "heading_rad"),
        (lambda: Vehicle(0, 0, 0, -1, DOM), "speed_m_s"),
        (lambda: PairConfig(turn_rate_rad_s=0.0), "turn_rate_rad_s"),
        (lambda: PairConfig(turn_rate_rad_s=1.0, tau_s=-0.2), "tau_s"),
        (lambda: PairConfig(turn_rate_rad_s=1.0, theta_m_rad=0.7), "theta_m_rad"),
        (lambda: PairConfig(turn_rate_rad_s=1.0, cone="magic"), "magic"),
    ],
)
def test_bad_input_raises_naming_the_argument(build, name):
    """Caller bugs raise ValueError naming the argument."""
    with pytest.raises(ValueError, match=name):
        build()
