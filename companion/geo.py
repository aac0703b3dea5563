"""Geodetic <-> local tangent plane, and compass courses <-> paper headings.

Local plane: ENU about an :class:`Origin` (x east, y north, z up, metres), through pymap3d.
pymap3d takes heights as ellipsoidal; we pass AMSL heights for the origin and for every point
alike, so the geoid offset (nearly constant over a few km) cancels in the differences.

Angles: a *compass course* is degrees clockwise from true north (MAVLink ``hdg``, ADSB_VEHICLE
``heading``, VFR_HUD ``heading``, NED yaw). A *paper heading* is radians counter-clockwise from
east (``evo``'s frame). ``heading = pi/2 - course``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from companion.errors import ConfigError


@dataclass(frozen=True, slots=True)
class Origin:
    """Geodetic origin of the local plane (degrees, metres AMSL). Refuses non-finite or
    out-of-range values with :class:`ConfigError` naming the field."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        for name, lim in (("lat_deg", 90.0), ("lon_deg", 180.0), ("alt_m", math.inf)):
            x = getattr(self, name)
            if not isinstance(x, (int, float)) or not math.isfinite(x) or abs(x) > lim:
                raise ConfigError(f"origin.{name}", f"must be finite and within +-{lim}, got {x!r}")

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(east_m, north_m, up_m) of a geodetic point (alt AMSL, like the origin's)."""
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m,
                                       self.lat_deg, self.lon_deg, self.alt_m)
        return float(e), float(n), float(u)

    def to_geodetic(self, east_m: float, north_m: float, up_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of a local point."""
        lat, lon, alt = pymap3d.enu2geodetic(east_m, north_m, up_m,
                                             self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon), float(alt)


def wrap_pi(angle_rad: float) -> float:
    """``angle_rad`` wrapped into ``(-pi, pi]``."""
    a = math.remainder(angle_rad, math.tau)
    return math.pi if a == -math.pi else a


def course_deg_to_heading_rad(course_deg: float) -> float:
    """Compass course (deg clockwise from north) -> paper heading (rad CCW from east), in
    ``(-pi, pi]``. North 0 deg -> pi/2; east 90 deg -> 0; west 270 deg -> pi."""
    return wrap_pi(math.radians(90.0 - course_deg))


def heading_rad_to_course_deg(heading_rad: float) -> float:
    """Paper heading (rad CCW from east) -> compass course (deg clockwise from north) in
    ``[0, 360)``."""
    c = (90.0 - math.degrees(heading_rad)) % 360.0
    return 0.0 if c >= 360.0 else c


def ned_yaw_rad_to_heading_rad(yaw_rad: float) -> float:
    """MAVLink ATTITUDE yaw (rad, NED: clockwise from north) -> paper heading rad."""
    return wrap_pi(math.pi / 2.0 - yaw_rad)
