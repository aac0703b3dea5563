"""The truth a SITL test judges on: autopilot fixes and modes in a flat local frame (issue 11).

Times are simulator seconds; positions metres north/east of an :class:`Origin` (flat earth:
the flights are a few kilometres at most).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_R_M = 6378137.0


@dataclass(frozen=True)
class Origin:
    """Flat-earth frame: metres north/east of (lat_deg, lon_deg)."""

    lat_deg: float
    lon_deg: float

    def ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        north = math.radians(lat_deg - self.lat_deg) * EARTH_R_M
        cos_lat = math.cos(math.radians(self.lat_deg))
        east = math.radians(lon_deg - self.lon_deg) * EARTH_R_M * cos_lat
        return north, east

    def latlon(self, north_m: float, east_m: float) -> tuple[float, float]:
        lat = self.lat_deg + math.degrees(north_m / EARTH_R_M)
        cos_lat = math.cos(math.radians(self.lat_deg))
        lon = self.lon_deg + math.degrees(east_m / (EARTH_R_M * cos_lat))
        return lat, lon


def course_deg(vn_m_s: float, ve_m_s: float) -> float:
    """Course over ground, degrees clockwise from north in [0, 360)."""
    return math.degrees(math.atan2(ve_m_s, vn_m_s)) % 360.0


def wrap180(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0


@dataclass(frozen=True)
class Fix:
    """One GLOBAL_POSITION_INT of the autopilot, on the simulator's (monotonic) clock."""

    t_s: float
    north_m: float
    east_m: float
    alt_m: float  # AMSL
    rel_alt_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float

    @property
    def speed_m_s(self) -> float:
        return math.hypot(self.vn_m_s, self.ve_m_s)

    @property
    def course_deg(self) -> float:
        return course_deg(self.vn_m_s, self.ve_m_s)


@dataclass(frozen=True)
class ModeChange:
    t_s: float
    custom_mode: int
    armed: bool
