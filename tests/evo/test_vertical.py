"""The vertical gate and the vertical-rate escape."""

import math

import numpy as np
import pytest

from evo.vertical import vertical_escape, vertical_gate


def test_gate_closed_forms():
    """In band now; converging into it within the window; diverging; crossing through zero."""
    dz = np.array([10.0, 100.0, 100.0, -50.0, 100.0])
    dvz = np.array([0.0, -5.0, 5.0, 10.0, -1.0])
    got = vertical_gate(dz, dvz, 30.0, 20.0)
    assert got.tolist() == [True, True, False, True, False]


def test_gate_off_with_infinite_band():
    """band inf: every intruder passes (2-D)."""
    assert vertical_gate(np.array([1e5]), np.array([0.0]), math.inf, 10.0).all()


def test_escape_goes_away_from_the_intruder_and_reports_success():
    """Intruder slightly above: descend; the band opens by the entry time if the rate allows."""
    rate, ok = vertical_escape(np.array([5.0]), np.array([0.0]), np.array([10.0]), 3.0, 20.0)
    assert rate == -3.0 and ok
    rate, ok = vertical_escape(np.array([-5.0]), np.array([0.0]), np.array([1.0]), 3.0, 20.0)
    assert rate == 3.0 and not ok


def test_bad_band_raises():
    """A non-positive band is a caller bug."""
    with pytest.raises(ValueError, match="band_m"):
        vertical_gate(np.array([1.0]), np.array([0.0]), 0.0, 10.0)
