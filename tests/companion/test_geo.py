"""Geodesy and angle conventions: ENU local plane, compass course <-> paper heading."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.errors import ConfigError
from companion.geo import (
    Origin,
    course_deg_to_heading_rad,
    heading_rad_to_course_deg,
    ned_yaw_rad_to_heading_rad,
    wrap_pi,
)

HOME = Origin(47.397742, 8.545594, 488.0)


@pytest.mark.parametrize("course_deg, heading_rad", [(0, math.pi / 2), (90, 0.0),
                                                     (180, -math.pi / 2), (270, math.pi),
                                                     (45, math.pi / 4), (360, math.pi / 2)])
def test_course_to_heading_known_values(course_deg: float, heading_rad: float) -> None:
    """North is +pi/2, east 0, south -pi/2, west pi (paper frame: CCW from east)."""
    assert course_deg_to_heading_rad(course_deg) == pytest.approx(heading_rad)


@pytest.mark.parametrize("heading_rad, course_deg", [(0.0, 90.0), (math.pi / 2, 0.0),
                                                     (math.pi, 270.0), (-math.pi / 2, 180.0),
                                                     (2 * math.pi, 90.0)])
def test_heading_to_course_known_values(heading_rad: float, course_deg: float) -> None:
    """Back to compass degrees in [0, 360)."""
    assert heading_rad_to_course_deg(heading_rad) == pytest.approx(course_deg)


@given(st.floats(-720, 720, allow_nan=False))
def test_course_heading_round_trip(course_deg: float) -> None:
    """course -> heading -> course returns the course modulo 360, inside [0, 360), and the
    heading is inside (-pi, pi]."""
    h = course_deg_to_heading_rad(course_deg)
    assert -math.pi < h <= math.pi
    back = heading_rad_to_course_deg(h)
    assert 0.0 <= back < 360.0
    diff = (back - course_deg) % 360.0
    assert min(diff, 360.0 - diff) == pytest.approx(0.0, abs=1e-9)


def test_ned_yaw_is_a_compass_angle_in_radians() -> None:
    """ATTITUDE yaw 0 (north) is paper +pi/2; yaw +pi/2 (east) is paper 0."""
    assert ned_yaw_rad_to_heading_rad(0.0) == pytest.approx(math.pi / 2)
    assert ned_yaw_rad_to_heading_rad(math.pi / 2) == pytest.approx(0.0)


def test_wrap_pi_range() -> None:
    """wrap_pi maps -pi to pi and keeps everything in (-pi, pi]."""
    assert wrap_pi(-math.pi) == math.pi and wrap_pi(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_pi(-0.5) == -0.5


def test_origin_is_local_zero_and_axes_are_east_north_up() -> None:
    """The origin maps to (0, 0, 0); a point slightly north has +y, east +x, higher +z."""
    assert HOME.to_local(HOME.lat_deg, HOME.lon_deg, HOME.alt_m) == pytest.approx((0, 0, 0),
                                                                                  abs=1e-6)
    e, n, u = HOME.to_local(HOME.lat_deg + 0.001, HOME.lon_deg, HOME.alt_m)
    assert n == pytest.approx(111.2, abs=0.5) and abs(e) < 1e-6 and abs(u) < 0.01
    e, n, u = HOME.to_local(HOME.lat_deg, HOME.lon_deg + 0.001, HOME.alt_m + 10)
    assert e == pytest.approx(111.32 * math.cos(math.radians(HOME.lat_deg)), rel=0.01)
    assert u == pytest.approx(10.0, abs=0.01)


@given(st.floats(-20e3, 20e3), st.floats(-20e3, 20e3), st.floats(-500, 3000))
def test_local_geodetic_round_trip(e: float, n: float, u: float) -> None:
    """to_geodetic then to_local returns the point to well under a millimetre over 20 km."""
    back = HOME.to_local(*HOME.to_geodetic(e, n, u))
    assert back == pytest.approx((e, n, u), abs=1e-3)


@pytest.mark.parametrize("lat, lon, alt, key", [(91.0, 0.0, 0.0, "origin.lat_deg"),
                                                (0.0, -181.0, 0.0, "origin.lon_deg"),
                                                (math.nan, 0.0, 0.0, "origin.lat_deg"),
                                                (0.0, 0.0, math.inf, "origin.alt_m")])
def test_origin_refuses_impossible_values(lat: float, lon: float, alt: float, key: str) -> None:
    """An origin out of range or not finite is a ConfigError naming the field."""
    with pytest.raises(ConfigError) as err:
        Origin(lat, lon, alt)
    assert err.value.key == key
