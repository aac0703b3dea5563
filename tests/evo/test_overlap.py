"""Exact gap between two elliptic domains (the intrusion test)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evo.ellipse import boundary_points, shape_matrix
from evo.overlap import circles_margin_m, separation_margin_m


@pytest.mark.parametrize("d", [10.0, 29.0, 31.0, 500.0])
def test_circles(d):
    """Two circles: the margin is d - r1 - r2 (negative when they overlap)."""
    qs = [shape_matrix(10.0, 10.0), shape_matrix(20.0, 20.0)]
    assert separation_margin_m([0.0, d], qs) == pytest.approx(circles_margin_m(d, 10, 20), abs=1e-9)


def test_aligned_ellipses_along_the_major_axis():
    """Nose to tail along x: the gap is d - a1 - a2."""
    qs = [shape_matrix(39.2, 26.1), shape_matrix(39.2, 26.1, math.pi)]
    assert separation_margin_m([100.0, 0.0], qs) == pytest.approx(100 - 78.4, abs=1e-9)
    assert separation_margin_m([0.0, 100.0], qs) == pytest.approx(100 - 52.2, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(t1=st.floats(-3.1, 3.1), t2=st.floats(-3.1, 3.1), x=st.floats(-150, 150),
       y=st.floats(-150, 150))
def test_sign_matches_dense_polygons(t1, t2, x, y):
    """The margin is the distance between the two ellipses: compared with dense boundary
    points (which lie on the exact curves) it agrees to 1e-2 m when apart, and its sign says
    whether any point of one ellipse lies inside the other."""
    a1, b1, a2, b2 = 30.0, 12.0, 20.0, 15.0
    m = separation_margin_m([x, y], [shape_matrix(a1, b1, t1), shape_matrix(a2, b2, t2)])
    p = boundary_points(a1, b1, math.pi / 720, orientation_rad=t1)
    q = boundary_points(a2, b2, math.pi / 720, orientation_rad=t2, center=(x, y))
    if m > 0.5:
        dmin = np.min(np.hypot(*(p[:, None, :] - q[None, :, :]).transpose(2, 0, 1)))
        assert m == pytest.approx(dmin, abs=1e-2)
    elif m < -0.5:
        qi = np.linalg.inv(shape_matrix(a2, b2, t2))
        d = p - [x, y]
        assert (np.einsum("ij,jk,ik->i", d, qi, d) < 1).any() or \
            np.hypot(x, y) < min(b1, b2)  # one inside the other entirely
