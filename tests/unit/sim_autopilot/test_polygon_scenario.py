"""Polygon obstacles in scenarios, the world's metrics and the sim's fence: validation
errors naming the key, no-fly and fence waypoints counted through the zone shapes, and
AC_PolyFence_loader's breach rule."""

from __future__ import annotations

import copy
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from companion.errors import ConfigError
from sim_autopilot.autopilot.fence import ExclusionCircle, FencePolygon, SimFence
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.mavlink.mission import fence_shapes
from sim_autopilot.world.scenario import PolygonObstacle, load_scenario
from sim_autopilot.world.world import World


def polygon_dict() -> dict[str, Any]:
    res = resources.files("sim_autopilot") / "scenarios" / "polygon.yaml"
    data = yaml.safe_load(Path(str(res)).read_text())
    assert isinstance(data, dict)
    return data


def load_edited(tmp_path: Path, edit: Any) -> Any:
    data = copy.deepcopy(polygon_dict())
    edit(data)
    p = tmp_path / "poly.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_scenario(p)


def test_the_bundled_scenario_has_an_exclusion_polygon_and_a_fence() -> None:
    sc = load_scenario("polygon")
    kinds = [(type(o), getattr(o, "inclusion", None)) for o in sc.obstacles]
    assert kinds == [(PolygonObstacle, False), (PolygonObstacle, True)]
    road = np.asarray(sc.target.path, dtype=float)
    zone = sc.obstacles[0].to_zone(1)
    from companion.zones import nofly_shape
    shape = nofly_shape(zone)
    # astride the road: a road point inside the no-fly polygon
    pts = np.linspace(road[0], road[1], 200)
    assert any(shape.signed_distance(p - zone.centre_at(0.0)) < 0.0 for p in pts)


CASES = [
    ("two vertices", lambda d: d["obstacles"][0].update(polygon=[[0, 0], [10, 10]]),
     "obstacles.0.polygon", "at least 3"),
    ("self-intersecting",
     lambda d: d["obstacles"][0].update(polygon=[[0, 0], [100, 100], [100, 0], [0, 100]]),
     "obstacles.0.polygon", "self-intersecting"),
    ("negative margin", lambda d: d["obstacles"][0].update(danger_margin_m=-5),
     "obstacles.0.danger_margin_m", "greater than or equal to 0"),
    ("unknown key", lambda d: d["obstacles"][1].update(colour="red"), "obstacles.1.colour",
     "Extra inputs"),
]


@pytest.mark.parametrize(("label", "edit", "key", "text"), CASES, ids=[c[0] for c in CASES])
def test_a_bad_polygon_is_a_one_line_config_error_naming_the_key(
        tmp_path: Path, label: str, edit: Any, key: str, text: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_edited(tmp_path, edit)
    msg = str(info.value)
    assert "\n" not in msg and info.value.key == key and text in msg, msg


def _world_at(north: float, east: float) -> World:
    """The polygon scenario's world, unrandomised, with the UAV starting at (north, east)."""
    from sim_autopilot.world.scenario import Randomize

    sc = load_scenario("polygon")
    sc = sc.model_copy(update={"uav": sc.uav.model_copy(update={"north": north, "east": east}),
                               "randomize": Randomize()})
    return World(sc, seed=0)


def test_waypoints_inside_the_polygon_or_outside_the_fence_are_no_fly() -> None:
    cases = [((0.0, 1200.0), (1, 1, 0)),  # inside the exclusion polygon
             ((0.0, 0.0), (0, 0, 0)),  # clear of both
             ((-210.0, 1200.0), (1, 0, 0)),  # in the polygon's 60 m danger band
             ((-420.0, 0.0), (1, 1, 1)),  # south of the fence
             ((-370.0, 0.0), (1, 0, 0))]  # in the fence's 50 m band
    for (n, e), expected in cases:
        w = _world_at(n, e)
        w.record_waypoint()
        m = w.metrics
        assert (m.danger_waypoints, m.nofly_waypoints, m.fence_waypoints) == expected, (n, e)
    assert "fence_waypoints" in m.per_run()


def test_polygons_are_fence_knowledge_not_sensor_reports() -> None:
    w = _world_at(0.0, 1000.0)
    assert w.reported_zones() == []
    assert [z.zone_id for z in w.fence_polygons()] == [1, 2]
    moved = w.zone_now(w.zones[0])
    assert moved.vertices == w.zones[0].vertices


def test_the_fence_breaches_inside_an_exclusion_and_outside_an_inclusion() -> None:
    fence = SimFence(autopilot_params({"FENCE_ENABLE": 1, "FENCE_TYPE": 4}))
    zones = [o.to_zone(i + 1) for i, o in enumerate(load_scenario("polygon").obstacles)]
    shapes = fence_shapes(zones)
    assert [type(s) for s in shapes] == [FencePolygon, FencePolygon]
    fence.load(shapes)
    assert fence.present() == 4
    assert fence.check(0.0, 0.0, 100.0, 1.0) == 0
    assert fence.check(0.0, 1200.0, 100.0, 2.0) == 4  # in the no-fly polygon
    assert fence.check(0.0, 0.0, 100.0, 3.0) == 0 and fence.breaches == 0
    assert fence.check(-420.0, 0.0, 100.0, 4.0) == 4  # outside the flying area
    assert not fence.location_within(-420.0, 0.0, None)
    assert fence.location_within(0.0, 0.0, None)
    # the return point: the inclusion polygon's bounding-box centre
    n, e, _ = fence.return_point()
    assert (n, e) == pytest.approx((90.0, 1125.0))


def test_exclusion_circles_still_breach_alongside_polygons() -> None:
    fence = SimFence(autopilot_params({"FENCE_ENABLE": 1, "FENCE_TYPE": 4}))
    fence.load([ExclusionCircle(0.0, 0.0, 50.0),
                FencePolygon(((0.0, 0.0), (0.0, 100.0), (100.0, 0.0)), inclusion=False)])
    assert fence.check(-10.0, 0.0, 100.0, 1.0) == 4  # in the circle only
    assert fence.check(-60.0, 0.0, 100.0, 2.0) == 0
    assert fence.check(20.0, 60.0, 100.0, 3.0) == 4  # in the triangle only
