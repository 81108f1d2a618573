"""The bundled scenarios of the second round: fast-obstacle, start-inside, standoff.

Each loads, keeps reference.yaml's schema, does what its description says, and flies a
short in-process run."""

from __future__ import annotations

import math
from importlib import resources
from typing import Any

import numpy as np
import pytest
import yaml

from sim_autopilot.runs.inprocess import run_one
from sim_autopilot.world.scenario import bundled_scenarios, load_scenario
from sim_autopilot.world.world import World

NAMES = ["fast-obstacle", "start-inside", "standoff"]


def raw(name: str) -> dict[str, Any]:
    text = (resources.files("sim_autopilot") / "scenarios" / f"{name}.yaml").read_text()
    data = yaml.safe_load(text)
    assert isinstance(data, dict)
    return data


@pytest.mark.parametrize("name", NAMES)
def test_loads_with_a_description_randomization_and_the_reference_schema(name: str) -> None:
    assert name in bundled_scenarios()
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.description
    assert sc.randomize.uav_position_std_m > 0 and sc.randomize.obstacle_position_std_m > 0
    assert sc.obstacles
    # the same top-level keys as reference.yaml (whatever it carries, e.g. autopilot_params)
    assert set(raw(name)) == set(raw("reference"))
    assert raw(name)["uav"].keys() == raw("reference")["uav"].keys()
    assert raw(name)["target"].keys() == raw("reference")["target"].keys()
    params = raw(name).get("autopilot_params")
    if params is not None:  # the autopilot's envelope is the vehicle's
        limits = sc.uav.limits
        assert params.keys() == raw("reference")["autopilot_params"].keys()
        assert params.get("AIRSPEED_MIN", limits.speed_min) == limits.speed_min
        assert params.get("AIRSPEED_MAX", limits.speed_max) == limits.speed_max
        assert params.get("ROLL_LIMIT_DEG", limits.bank_max_deg) == limits.bank_max_deg


@pytest.mark.parametrize("name", NAMES)
def test_a_short_run_flies(name: str) -> None:
    sc = load_scenario(name).model_copy(update={"duration_s": 6.0})
    r = run_one(sc, "constrained", 0)
    assert len(r.waypoints) == 6 and len(r.banks) == 6
    assert math.isfinite(r.metrics["mean_distance_error_m"])
    assert math.isfinite(r.metrics["min_danger_clearance_m"])
    assert r.metrics["mode_switches"] >= 0 and r.metrics["bank_reversals"] >= 0


def test_fast_obstacle_closes_head_on_at_70_m_per_s() -> None:
    sc = load_scenario("fast-obstacle")
    (ob,) = sc.obstacles
    assert math.hypot(ob.vel_north, ob.vel_east) == pytest.approx(70.0)
    assert sc.uav.heading_deg == 90 and ob.vel_east < 0 and ob.east > sc.uav.east
    assert ob.north == sc.target.north  # on the target's road, which the UAV follows
    # the blind tracker, shadowing the target, is run over by it
    blind = run_one(sc.model_copy(update={"duration_s": 50.0}), "none", 0)
    assert blind.metrics["min_nofly_clearance_m"] < 0


def test_start_inside_starts_every_run_inside_danger_and_outside_nofly() -> None:
    sc = load_scenario("start-inside")
    for seed in range(50):
        w = World(sc, seed)
        (z,) = w.zones
        d = float(np.hypot(*(w.uav.position - z.centre_at(0.0))))
        assert z.r_nofly < d < z.r_danger, seed
        assert w.metrics.min_danger_clearance < 0 < w.metrics.min_nofly_clearance


def test_standoff_uav_cannot_fly_as_slowly_as_the_target_and_meets_the_zones() -> None:
    sc = load_scenario("standoff")
    target_speed = math.hypot(sc.target.vel_north, sc.target.vel_east)
    assert sc.uav.limits.speed_min > target_speed
    road = sc.target.north
    assert road is not None
    assert all(abs(ob.north - road) < ob.r_nofly for ob in sc.obstacles)  # astride the road
    blind = run_one(sc, "none", 0)
    assert blind.metrics["danger_waypoints"] > 0 and blind.metrics["nofly_waypoints"] > 0
