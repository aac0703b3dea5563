"""Local plane <-> WGS-84, through pymap3d (ENU about the scenario's origin)."""

from __future__ import annotations

from dataclasses import dataclass

import pymap3d


@dataclass(frozen=True, slots=True)
class Origin:
    """Geodetic origin of the local plane: x east, y north, z up (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def to_geodetic(self, east_m: float, north_m: float, up_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of a local point."""
        lat, lon, alt = pymap3d.enu2geodetic(east_m, north_m, up_m,
                                             self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon), float(alt)

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(east_m, north_m, up_m) of a geodetic point (alt_m AMSL)."""
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m,
                                       self.lat_deg, self.lon_deg, self.alt_m)
        return float(e), float(n), float(u)
