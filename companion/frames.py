"""Geodetic <-> local NED (design section 2), with pymap3d on the WGS-84 ellipsoid."""

from __future__ import annotations

from dataclasses import dataclass

import pymap3d


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """Local NED frame at a geodetic origin: x north, y east, z down (metres)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def to_ned(
        self, lat_deg: float, lon_deg: float, alt_m: float | None = None
    ) -> tuple[float, float, float]:
        """(north, east, down) of a geodetic point; ``alt_m`` None = the origin's altitude."""
        alt = self.alt_m if alt_m is None else alt_m
        n, e, d = pymap3d.geodetic2ned(
            lat_deg, lon_deg, alt, self.lat_deg, self.lon_deg, self.alt_m
        )
        return float(n), float(e), float(d)

    def to_geodetic(
        self, north: float, east: float, down: float = 0.0
    ) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m) of a local NED point."""
        lat, lon, alt = pymap3d.ned2geodetic(
            north, east, down, self.lat_deg, self.lon_deg, self.alt_m
        )
        return float(lat), float(lon), float(alt)
