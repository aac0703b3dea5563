"""Cones as values: membership, shifting, apex angle, near-edge heading, occupied area."""

import math

import numpy as np
import pytest

from evo.ellipse import boundary_points
from evo.vo_cone import Cone, cone_from_directions, occupied_area_m2


def _head_on_cone(half=0.1):
    """Relative cone straight ahead (+x) with the given half-angle."""
    return cone_from_directions(np.zeros(2), -half, half)


def test_membership():
    """A velocity along the bearing is in; one outside the half-angle or backwards is not;
    the apex itself is not (zero relative velocity never closes)."""
    c = _head_on_cone(0.1)
    assert c.contains(np.array([10.0, 0.0]))
    assert c.contains(np.array([10.0, 0.9]))
    assert not c.contains(np.array([10.0, 1.1]))
    assert not c.contains(np.array([-10.0, 0.0]))
    assert not c.contains(np.zeros(2))


def test_cone_across_the_wrap():
    """A cone pointing west (edges at +-pi) still contains westward velocities."""
    c = cone_from_directions(np.zeros(2), math.pi - 0.2, -math.pi + 0.2)
    assert c.apex_angle_rad == pytest.approx(0.4)
    assert c.contains(np.array([-5.0, 0.0]))
    assert not c.contains(np.array([5.0, 0.0]))


def test_absolute_cone_is_the_relative_one_shifted_by_v_b():
    """v_A is in EAVO = EVO + v_B exactly when v_A - v_B is in EVO."""
    evo = _head_on_cone(0.15)
    v_b = np.array([-20.0, 0.0])
    eavo = evo.shifted(v_b)
    rng = np.random.default_rng(1)
    for v_a in rng.uniform(-30, 30, size=(200, 2)):
        assert eavo.contains(v_a) == evo.contains(v_a - v_b)
    assert eavo.apex_angle_rad == evo.apex_angle_rad


def test_exit_heading_head_on_equal_speeds():
    """Equal speeds, B head-on: the clockwise exit heading of EAVO is twice the relative cone's
    right edge angle (the speed circle passes through the apex v_B)."""
    half = 0.1054
    eavo = _head_on_cone(half).shifted(np.array([-20.0, 0.0]))
    h = eavo.exit_heading(20.0, 0.0)
    assert h == pytest.approx(-2 * half, abs=1e-9)
    assert not eavo.contains(20.0 * np.array([math.cos(h - 1e-6), math.sin(h - 1e-6)]))
    assert eavo.contains(20.0 * np.array([math.cos(h + 1e-6), math.sin(h + 1e-6)]))
    assert eavo.exit_heading(20.0, 0.0, clockwise=False) == pytest.approx(2 * half, abs=1e-9)


def test_exit_heading_none_when_the_whole_circle_is_blocked():
    """A slow own-ship behind a fast intruder's wide cone has no clockwise exit."""
    eavo = Cone.blocked_everywhere(np.zeros(2))
    assert eavo.exit_heading(5.0, 0.0) is None
    assert eavo.apex_angle_rad == pytest.approx(2 * math.pi)


def test_occupied_area_of_a_circle_obstacle():
    """Hull of apex and a disc of radius R at distance d: R*L + R^2 (pi + 2 alpha) / 2 with
    L = sqrt(d^2 - R^2) and alpha = asin(R / d)."""
    r, d = 78.4, 500.0
    disc = boundary_points(r, r, math.pi / 3600, center=(d, 0.0))
    alpha = math.asin(r / d)
    expect = r * math.sqrt(d * d - r * r) + 0.5 * r * r * (math.pi + 2 * alpha)
    assert occupied_area_m2(np.zeros(2), disc) == pytest.approx(expect, rel=1e-5)


def test_occupied_area_when_inside_is_the_obstacle_area():
    """An apex inside the obstacle adds nothing: the area is the obstacle's own."""
    disc = boundary_points(10.0, 10.0, math.pi / 3600)
    assert occupied_area_m2(np.array([1.0, 1.0]), disc) == pytest.approx(math.pi * 100, rel=1e-5)


def test_edge_crossings_validates_speed():
    """A non-positive speed is a caller bug."""
    with pytest.raises(ValueError, match="speed_m_s"):
        _head_on_cone().edge_crossings(0.0)
