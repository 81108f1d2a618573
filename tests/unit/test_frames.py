"""Geodetic <-> local NED (companion/frames.py): the scalar conversions are pymap3d's,
checked against pymap3d itself over a grid of origins and points (the campaign's
results must not move with the faster path)."""

from __future__ import annotations

import itertools
import pickle
from dataclasses import replace

import numpy as np
import pymap3d
import pytest

from companion.frames import WGS84_A, WGS84_B, LocalFrame, ecef_to_geodetic, geodetic_to_ecef

ORIGINS = [(47.397742, 8.545594, 488.0), (0.0, 0.0, 0.0), (-33.9, 151.2, 20.0),
           (60.1, -150.3, 1000.0), (89.9, 10.0, 0.0), (-89.99, -179.9, 50.0)]
#: 1e-9 deg is 0.1 mm: the degE7 wire step is 1e-7 deg. On the machine the results were
#: checked on the conversions agree with pymap3d to the last bit.
DEG_TOL = 1e-9
M_TOL = 1e-6


def _grid() -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(11)
    axes = [-50_000.0, -1_200.0, -0.5, 0.0, 3.0, 700.0, 40_000.0]
    pts = [(n, e, d) for n, e, d in itertools.product(axes, axes, (-3000.0, -120.0, 0.0, 80.0))]
    pts += [tuple(v) for v in rng.uniform([-1e5, -1e5, -5e3], [1e5, 1e5, 5e2], (300, 3))]
    return pts


def test_wgs84_axes_are_pymap3d_s() -> None:
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    assert (ell.semimajor_axis, ell.semiminor_axis) == (WGS84_A, WGS84_B)


@pytest.mark.parametrize("origin", ORIGINS)
def test_to_geodetic_matches_pymap3d(origin: tuple[float, float, float]) -> None:
    frame = LocalFrame(*origin)
    for n, e, d in _grid():
        got = frame.to_geodetic(n, e, d)
        ref = pymap3d.ned2geodetic(n, e, d, *origin)
        assert got[0] == pytest.approx(float(ref[0]), abs=DEG_TOL)
        assert got[1] == pytest.approx(float(ref[1]), abs=DEG_TOL)
        assert got[2] == pytest.approx(float(ref[2]), abs=M_TOL)
        assert all(type(v) is float for v in got)


@pytest.mark.parametrize("origin", ORIGINS)
def test_to_ned_matches_pymap3d_and_inverts_to_geodetic(
    origin: tuple[float, float, float],
) -> None:
    frame = LocalFrame(*origin)
    for n, e, d in _grid():
        lat, lon, alt = (float(v) for v in pymap3d.ned2geodetic(n, e, d, *origin))
        got = frame.to_ned(lat, lon, alt)
        ref = pymap3d.geodetic2ned(lat, lon, alt, *origin)
        np.testing.assert_allclose(got, [float(v) for v in ref], rtol=0, atol=M_TOL)
        np.testing.assert_allclose(frame.to_ned(*frame.to_geodetic(n, e, d)), (n, e, d),
                                   rtol=0, atol=1e-5)
        assert all(type(v) is float for v in got)


def test_default_altitude_is_the_origin_s() -> None:
    frame = LocalFrame(47.4, 8.5, 400.0)
    lat, lon, _ = frame.to_geodetic(250.0, -40.0)
    assert frame.to_ned(lat, lon) == pytest.approx(frame.to_ned(lat, lon, 400.0))
    ref = pymap3d.geodetic2ned(lat, lon, 400.0, 47.4, 8.5, 400.0)
    assert frame.to_ned(lat, lon)[2] == pytest.approx(float(ref[2]), abs=M_TOL)  # curvature


def test_ecef_round_trip_and_special_points_go_to_pymap3d() -> None:
    for lat, lon, alt in [(47.4, 8.5, 400.0), (-12.0, 170.0, -50.0), (0.0, -90.0, 1e4)]:
        x, y, z = geodetic_to_ecef(lat, lon, alt)
        ref = pymap3d.geodetic2ecef(lat, lon, alt)
        np.testing.assert_allclose((x, y, z), [float(v) for v in ref], rtol=0, atol=1e-6)
        np.testing.assert_allclose(ecef_to_geodetic(x, y, z), (lat, lon, alt), rtol=0,
                                   atol=1e-6)
    # The poles (and the centre) are pymap3d's own special cases.
    for point in [(0.0, 0.0, WGS84_B + 10.0), (0.0, 0.0, -WGS84_B), (0.0, 0.0, 0.0)]:
        ref = pymap3d.ecef2geodetic(*point)
        np.testing.assert_allclose(ecef_to_geodetic(*point), [float(v) for v in ref],
                                   rtol=0, atol=1e-9)


def test_frame_equality_copy_and_pickle_ignore_the_cache() -> None:
    frame = LocalFrame(47.4, 8.5, 400.0)
    assert frame == LocalFrame(47.4, 8.5, 400.0)
    assert hash(frame) == hash(LocalFrame(47.4, 8.5, 400.0))
    assert repr(frame) == "LocalFrame(lat_deg=47.4, lon_deg=8.5, alt_m=400.0)"
    moved = replace(frame, alt_m=0.0)
    assert moved.to_geodetic(0.0, 0.0)[2] == pytest.approx(0.0, abs=1e-6)
    back = pickle.loads(pickle.dumps(frame))
    assert back == frame and back.to_geodetic(10.0, 20.0) == frame.to_geodetic(10.0, 20.0)
