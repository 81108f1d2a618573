"""Geodetic <-> local NED (docs/conventions.md, Frames and units), on the WGS-84 ellipsoid.

The conversions are pymap3d's (``geodetic2ned``, ``ned2geodetic``: the ECEF route, with
You's (2000) non-iterative ECEF -> geodetic inverse) written out for one point in
scalar arithmetic, with the origin's ECEF position and trigonometry cached on the
frame. Every operation is the one pymap3d performs, in its order, with numpy's ufuncs
for the transcendental functions (as pymap3d calls them), so the result is pymap3d's
to the last bit, at a few microseconds instead of a hundred: the in-process
campaign converts every reported position. Points pymap3d treats as special (the
poles, the Earth's centre) go to pymap3d itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d

#: WGS-84 semi-axes (m), as ``pymap3d.Ellipsoid.from_name("wgs84")`` has them.
WGS84_A = 6378137.0
WGS84_B = 6356752.31424518

# pymap3d raises these with Python's ``**`` (libm pow, not always equal to x * x).
_A2 = WGS84_A**2
_B2 = WGS84_B**2
_BA2 = (WGS84_B / WGS84_A) ** 2
_E = math.sqrt(_A2 - _B2)  # linear eccentricity
_E2 = _E**2
_2E = 2 * _E
_AB = WGS84_A / WGS84_B
#: pymap3d's ``isclose(., 0)`` (absolute tolerance 1e-8 m) and its pole patch.
_TINY = 1e-8
_NEAR_POLE = math.pi / 2 - float(np.finfo(np.float64).eps)

_sin = np.sin
_cos = np.cos
_tan = np.tan
_atan = np.arctan
_atan2 = np.arctan2
_hypot = np.hypot


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """ECEF (x, y, z) m of a geodetic point: pymap3d's ``geodetic2ecef`` for one point."""
    lat = math.radians(lat_deg)
    lon = math.radians(lon_deg)
    cl = float(_cos(lat))
    sl = float(_sin(lat))
    n = _A2 / float(_hypot(WGS84_A * cl, WGS84_B * sl))  # prime-vertical radius
    nh = n + alt_m
    return (nh * cl * float(_cos(lon)), nh * cl * float(_sin(lon)), (n * _BA2 + alt_m) * sl)


def ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m) of an ECEF point: pymap3d's ``ecef2geodetic`` (You 2000,
    eqns. 4, 7, 13) for one point; the poles and the centre through pymap3d."""
    r2 = x * x + y * y + z * z  # pymap3d squares its arrays: x * x
    r = math.sqrt(r2)
    rr = r**2 - _E2  # ... but r, a numpy scalar, with pow
    u = math.sqrt(0.5 * rr + 0.5 * float(_hypot(rr, _2E * z)))
    hxy = float(_hypot(x, y))
    if not (abs(u) > _TINY and abs(hxy) > _TINY):
        return _pymap3d_geodetic(x, y, z)
    hue = float(_hypot(u, _E))
    beta = float(_atan(hue / u * z / hxy))
    beta += ((WGS84_B * u - WGS84_A * hue + _E2) * float(_sin(beta))) / (
        WGS84_A * hue * 1 / float(_cos(beta)) - _E2 * float(_cos(beta)))
    if abs(beta) >= _NEAR_POLE:
        return _pymap3d_geodetic(x, y, z)
    lat = float(_atan(_AB * float(_tan(beta))))
    lon = float(_atan2(y, x))
    alt = float(_hypot(z - WGS84_B * float(_sin(beta)), hxy - WGS84_A * float(_cos(beta))))
    if x * x / _A2 + y * y / _A2 + z * z / _B2 < 1:
        alt = -alt  # inside the ellipsoid
    return math.degrees(lat), math.degrees(lon), alt


def _pymap3d_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    lat, lon, alt = pymap3d.ecef2geodetic(x, y, z)
    return float(lat), float(lon), float(alt)


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """Local NED frame at a geodetic origin: x north, y east, z down (metres)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    # The origin's ECEF position and sin/cos of its latitude and longitude (derived).
    _ecef0: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _trig0: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat0 = math.radians(self.lat_deg)
        lon0 = math.radians(self.lon_deg)
        object.__setattr__(self, "_ecef0",
                           geodetic_to_ecef(self.lat_deg, self.lon_deg, self.alt_m))
        object.__setattr__(self, "_trig0", (float(_sin(lat0)), float(_cos(lat0)),
                                            float(_sin(lon0)), float(_cos(lon0))))

    def to_ned(
        self, lat_deg: float, lon_deg: float, alt_m: float | None = None
    ) -> tuple[float, float, float]:
        """(north, east, down) of a geodetic point; ``alt_m`` None = the origin's altitude."""
        alt = self.alt_m if alt_m is None else alt_m
        x1, y1, z1 = geodetic_to_ecef(lat_deg, lon_deg, alt)
        x0, y0, z0 = self._ecef0
        u, v, w = x1 - x0, y1 - y0, z1 - z0
        slat, clat, slon, clon = self._trig0
        t = clon * u + slon * v  # pymap3d uvw2enu
        east = -slon * u + clon * v
        up = clat * t + slat * w
        north = -slat * t + clat * w
        return north, east, -up

    def to_geodetic(
        self, north: float, east: float, down: float = 0.0
    ) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m) of a local NED point."""
        slat, clat, slon, clon = self._trig0
        up = -down
        t = clat * up - slat * north  # pymap3d enu2uvw
        w = slat * up + clat * north
        u = clon * t - slon * east
        v = slon * t + clon * east
        x0, y0, z0 = self._ecef0
        return ecef_to_geodetic(x0 + u, y0 + v, z0 + w)
