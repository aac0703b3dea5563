"""Section 5.4 orientation: the major axis across the relative velocity."""

import math

import numpy as np

from evo.orientation import conflict_axes, most_significant


def test_head_on_gives_the_swapped_axes():
    """Head-on, the relative velocity is along the track: the major axis is across it."""
    ang = conflict_axes(np.array([[40.0, 0.0]]), np.array([0.0]))[0]
    assert abs(math.cos(ang)) < 1e-12


def test_axis_is_perpendicular_to_any_relative_velocity_and_falls_back_when_still():
    """The axis is perpendicular to v_A - v_B; with no relative motion, the fallback is used."""
    rng = np.random.default_rng(0)
    w = rng.uniform(-30, 30, (50, 2))
    ang = conflict_axes(w, np.zeros(50))
    assert np.allclose(w[:, 0] * np.cos(ang) + w[:, 1] * np.sin(ang), 0.0, atol=1e-9)
    assert conflict_axes(np.zeros((1, 2)), np.array([0.7]))[0] == 0.7


def test_most_significant_is_the_nearest_closing_intruder():
    """Nearest among closing ones; nearest of all when none closes."""
    assert most_significant(np.array([50.0, 100.0, 20.0]), np.array([False, True, False])) == 1
    assert most_significant(np.array([50.0, 100.0, 20.0]), np.array([False, False, False])) == 2
