"""Point-mass kinematics shared by the simulator and the mock."""

import math

import pytest

from evo.kinematics import Limits, State, step


def test_straight_line():
    """No turn, no acceleration: the vehicle moves speed * dt along its heading."""
    s = step(State(0.0, 0.0, math.pi / 2, 10.0), math.pi / 2, 10.0, Limits(1.0), 0.5)
    assert (s.x_m, s.y_m) == pytest.approx((0.0, 5.0))


def test_turn_rate_limit():
    """A commanded turn larger than turn_rate * dt is clipped, the short way round."""
    s = step(State(0.0, 0.0, 0.0, 10.0), 3.0, 10.0, Limits(0.5), 0.2)
    assert s.heading_rad == pytest.approx(0.1)
    # across the wrap: 3.1 -> -3.1 is 0.083 rad counter-clockwise, within 0.1 rad
    s = step(State(0.0, 0.0, 3.1, 10.0), -3.1, 10.0, Limits(0.5), 0.2)
    assert s.heading_rad == pytest.approx(-3.1, abs=1e-12)


def test_acceleration_and_climb_limits():
    """Speed moves toward its command at most accel*dt; climb is clipped to the climb limit."""
    lim = Limits(1.0, accel_m_s2=2.0, climb_rate_m_s=3.0)
    s = step(State(0.0, 0.0, 0.0, 10.0), 0.0, 20.0, lim, 1.0, climb_cmd_m_s=10.0)
    assert s.speed_m_s == pytest.approx(12.0)
    assert s.climb_m_s == pytest.approx(3.0) and s.z_m == pytest.approx(3.0)


def test_wind_drifts_the_track():
    """Wind adds to the ground velocity."""
    s = step(State(0.0, 0.0, 0.0, 10.0), 0.0, 10.0, Limits(1.0), 1.0, wind_y_m_s=2.0)
    assert (s.x_m, s.y_m) == pytest.approx((10.0, 2.0))


def test_bad_limits():
    """Non-positive limits are refused by name."""
    with pytest.raises(ValueError, match="turn_rate_rad_s"):
        Limits(0.0)
    with pytest.raises(ValueError, match="accel_m_s2"):
        Limits(1.0, accel_m_s2=-1.0)
    with pytest.raises(ValueError, match="dt_s"):
        step(State(0, 0, 0, 1), 0, 1, Limits(1.0), 0.0)
