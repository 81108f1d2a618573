"""Fence polygons over the mission protocol: the sim's items (vertex runs, param1 = the
count) and the companion's reading of them back into zones, and bad runs refused."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.fence import (
    POLYGON_VERTEX_EXCLUSION,
    POLYGON_VERTEX_INCLUSION,
    boundary_summary,
    fence_zones,
)
from companion.stats import ServiceStats
from companion.types import Zone
from companion.zones import danger_shape, polygon_zone
from sim_autopilot.mavlink.mission import fence_items

FRAME = LocalFrame(47.397742, 8.545594, 488.0)
PENTAGON = [(-140.0, 1050.0), (90.0, 980.0), (160.0, 1240.0), (-20.0, 1380.0),
            (-170.0, 1230.0)]
FENCE = [(-420.0, -450.0), (420.0, -450.0), (440.0, 1200.0), (600.0, 2700.0),
         (-300.0, 2700.0), (-420.0, 1200.0)]


def served(zones: list[Zone]) -> list[dict[str, Any]]:
    return [{"seq": k, "mission_type": mc.MAV_MISSION_TYPE_FENCE, **item}
            for k, item in enumerate(fence_items(zones, FRAME))]


def absolute(z: Zone) -> np.ndarray:
    assert z.vertices is not None
    return np.asarray(z.vertices) + z.centre_at(z.time)


def test_polygons_round_trip_through_the_fence_items() -> None:
    zones = [Zone(1, 0.0, 300.0, 50.0, 90.0), polygon_zone(2, PENTAGON, 60.0),
             polygon_zone(3, FENCE, 50.0, inclusion=True)]
    items = served(zones)
    cmds = [it["command"] for it in items]
    assert cmds == [mc.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, *[POLYGON_VERTEX_EXCLUSION] * 5,
                    *[POLYGON_VERTEX_INCLUSION] * 6]
    assert [it["param1"] for it in items[1:]] == [5.0] * 5 + [6.0] * 6
    stats = ServiceStats()
    got = fence_zones(items, FRAME, 70.0, stats)
    assert not stats.rejected
    assert [z.vertices is None for z in got] == [True, False, False]
    assert [z.inclusion for z in got] == [False, False, True]
    assert np.allclose(absolute(got[1]), PENTAGON, atol=0.02)  # degE7 is ~1 cm
    assert np.allclose(absolute(got[2]), FENCE, atol=0.02)
    for z in got:
        assert z.r_danger - z.r_nofly == pytest.approx(70.0, abs=1e-6)  # the buffer setting
    # the danger zone is the polygon grown by the buffer: 70 m south of the south vertex
    south = np.array([-170.0 - 70.0 - 1.0, 1230.0])
    assert danger_shape(got[1]).signed_distance(south - got[1].centre_at(0.0)) > 0.0
    assert boundary_summary(got) == ("1 exclusion circle, 1 exclusion polygon, "
                                     "1 inclusion fence")


def test_an_inclusion_circle_becomes_a_fence() -> None:
    lat, lon, _ = FRAME.to_geodetic(100.0, 200.0)
    items = [{"seq": 0, "command": mc.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, "param1": 800.0,
              "x": round(lat * 1e7), "y": round(lon * 1e7)}]
    (z,) = fence_zones(items, FRAME, 40.0, ServiceStats())
    assert z.inclusion and z.vertices is not None
    shape = danger_shape(z)
    c = z.centre_at(0.0)
    assert shape.signed_distance(np.array([100.0, 200.0]) - c) == pytest.approx(
        800.0 * np.cos(np.pi / 48) - 40.0, abs=0.05)
    assert shape.signed_distance(np.array([100.0, 1100.0]) - c) < 0.0  # outside it


def _exclusion_run(vertices: Sequence[tuple[float, float]], count: float | None = None,
                   start: int = 0) -> list[dict[str, Any]]:
    out = []
    for k, (n, e) in enumerate(vertices):
        lat, lon, _ = FRAME.to_geodetic(n, e)
        out.append({"seq": start + k, "command": POLYGON_VERTEX_EXCLUSION,
                    "param1": float(len(vertices) if count is None else count),
                    "x": round(lat * 1e7), "y": round(lon * 1e7)})
    return out


@pytest.mark.parametrize("bad", [
    _exclusion_run(PENTAGON[:2]),  # fewer than 3 vertices
    _exclusion_run(PENTAGON, count=7),  # the run ends before its count
    _exclusion_run([(0, 0), (100, 100), (100, 0), (0, 100)]),  # self-intersecting
])
def test_a_bad_polygon_is_counted_and_skipped_and_the_rest_kept(
        bad: list[dict[str, Any]]) -> None:
    good = _exclusion_run(PENTAGON, start=len(bad))
    stats = ServiceStats()
    got = fence_zones([*bad, *good], FRAME, 70.0, stats)
    if len(bad) == 5 and bad[0]["param1"] == 7.0:
        # the count swallows the next run's first items: both are refused
        assert got == [] and stats.rejected["fence_bad_polygon"] >= 1
        return
    assert stats.rejected["fence_bad_polygon"] == 1
    assert len(got) == 1 and np.allclose(absolute(got[0]), PENTAGON, atol=0.02)


def test_a_run_mixing_counts_is_refused() -> None:
    run = _exclusion_run(PENTAGON)
    run[2]["param1"] = 4.0
    stats = ServiceStats()
    assert fence_zones(run, FRAME, 70.0, stats) == []
    assert stats.rejected["fence_bad_polygon"] == 1


def test_fence_radius_is_an_inclusion_fence_about_home() -> None:
    from companion.mavlink.fence import RADIUS_FENCE_ID, boundary_zones
    from companion.zones import nofly_shape

    frame = LocalFrame(47.0, 8.0, 400.0)
    home = (120.0, -80.0)
    zones = boundary_zones(None, frame, 30.0, ServiceStats(), 300.0, home)
    assert [z.zone_id for z in zones] == [RADIUS_FENCE_ID]
    fence = zones[0]
    assert fence.inclusion
    # Inside the circle about home is allowed; beyond FENCE_RADIUS is no-fly.
    shape, centre = nofly_shape(fence), fence.centre_at(0.0)
    assert shape.signed_distance(np.array(home) - centre) > 250.0
    assert shape.signed_distance(np.array([home[0] + 320.0, home[1]]) - centre) < 0.0
    assert boundary_zones(None, frame, 30.0, ServiceStats(), None, home) == []
    assert boundary_zones(None, frame, 30.0, ServiceStats(), 300.0, None) == []
