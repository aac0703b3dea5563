"""Ellipse discretisation (Section 4.1), shape matrices and support functions."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from evo.ellipse import boundary_points, contains, shape_matrix, support

axes = st.floats(0.1, 100.0)
angles = st.floats(-math.pi, math.pi)


def test_point_count_and_ccw_order():
    """theta_m = pi/360 gives 720 points, counter-clockwise, the last one at angle 2 pi."""
    pts = boundary_points(2.0, 1.0, math.pi / 360)
    assert pts.shape == (720, 2)
    assert np.allclose(pts[-1], [2.0, 0.0])
    x, y = pts[:, 0], pts[:, 1]
    assert 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) > 0


@given(a=axes, b=axes, theta=angles, cx=st.floats(-1e3, 1e3), cy=st.floats(-1e3, 1e3))
def test_points_lie_on_the_rotated_ellipse(a, b, theta, cx, cy):
    """Every point satisfies (x-c)^T Q^-1 (x-c) = 1 for Q of the same a, b and orientation."""
    pts = boundary_points(a, b, math.pi / 36, orientation_rad=theta, center=(cx, cy))
    q = shape_matrix(a, b, theta)
    d = pts - [cx, cy]
    val = np.einsum("ij,jk,ik->i", d, np.linalg.inv(q), d)
    assert np.allclose(val, 1.0, atol=1e-6)


@given(a=axes, b=axes, theta=angles, phi=angles)
def test_support_function_matches_the_points(a, b, theta, phi):
    """sqrt(n^T Q n) is the max of n.x over the ellipse (dense sampling approaches it)."""
    pts = boundary_points(a, b, math.pi / 1800, orientation_rad=theta)
    n = np.array([math.cos(phi), math.sin(phi)])
    h = float(support(shape_matrix(a, b, theta), n))
    assert (pts @ n).max() <= h + 1e-9
    assert (pts @ n).max() >= h * math.cos(math.pi / 1800) - 1e-9


def test_circle_support_is_radius():
    """A circle's support function is its radius in every direction."""
    n = np.column_stack((np.cos(np.linspace(0, 6, 50)), np.sin(np.linspace(0, 6, 50))))
    assert np.allclose(support(shape_matrix(3.0, 3.0, 0.7), n), 3.0)


def test_contains():
    """Centre and boundary are in the closed ellipse; a point beyond the tip is not."""
    q = shape_matrix(2.0, 1.0, math.pi / 2)  # major axis along y
    assert contains(q, np.zeros(2), np.array([[0.0, 0.0], [0.0, 2.0], [1.0, 0.0]])).all()
    assert not contains(q, np.zeros(2), np.array([2.0, 0.0]))


@pytest.mark.parametrize(
    ("theta_m", "match"),
    [(0.0, "theta_m_rad"), (-0.1, "theta_m_rad"), (0.7, "whole number"), (math.pi, "boundary"),
     (math.nan, "theta_m_rad")],
)
def test_theta_m_must_divide_a_turn(theta_m, match):
    """theta_m must be > 0, divide 2 pi into a whole number of steps, and give >= 8 points."""
    with pytest.raises(ValueError, match=match):
        boundary_points(1.0, 1.0, theta_m)


def test_bad_axes_and_center():
    """Non-positive axes or a non-2-vector centre are refused by name."""
    with pytest.raises(ValueError, match="a_m"):
        boundary_points(0.0, 1.0, math.pi / 8)
    with pytest.raises(ValueError, match="center"):
        boundary_points(1.0, 1.0, math.pi / 8, center=(1.0, 2.0, 3.0))
