"""Wind in the simulated world: the drift of the ground track, the gust process, and what
the autopilot reports and steers by (WIND, airspeed, MIN_GROUNDSPEED, the heading)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.mavlink import constants as mc
from companion.mavlink.messages import wind_vector as decode_wind
from companion.testing.site import PAPER_LIMITS as LIMITS
from companion.types import UAVState
from sim_autopilot.autopilot.commands import HEADING_TYPE_COURSE_OVER_GROUND, HEADING_TYPE_HEADING
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.autopilot.navigation import NavState
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.mavlink import autopilot_reports as report
from sim_autopilot.runs.inprocess import SimVehicle
from sim_autopilot.vehicle.kinematic import KinematicDynamics
from sim_autopilot.world import noise
from sim_autopilot.world.airframe import GuidedAirframe, mode_machine_for, nav_state
from sim_autopilot.world.scenario import Scenario, Wind, load_scenario, parse_scenario
from sim_autopilot.world.wind import WindField, dryden_scale_length, wind_rng, wind_vector
from sim_autopilot.world.world import World


def with_wind(name: str = "reference", **wind: Any) -> Scenario:
    s = load_scenario(name)
    return s.model_copy(update={"wind": Wind(**wind) if wind else None})


def fly(v: KinematicDynamics, seconds: float, dt: float = 0.02) -> None:
    for k in range(round(seconds / dt)):
        v.command_bank(math.radians(20.0 if k * dt < 5.0 else -10.0))
        v.step(dt)


def test_ground_track_is_air_track_plus_wind_times_t() -> None:
    calm = KinematicDynamics(UAVState(0.0, 0.0, 20.0, 0.3), LIMITS)
    windy = KinematicDynamics(UAVState(0.0, 0.0, 20.0, 0.3), LIMITS)
    windy.set_wind(3.0, -4.0)
    for v in (calm, windy):
        v.command_speed(24.0, 1.0)
    fly(calm, 12.0)
    fly(windy, 12.0)
    assert windy.north - calm.north == pytest.approx(3.0 * 12.0, abs=1e-9)
    assert windy.east - calm.east == pytest.approx(-4.0 * 12.0, abs=1e-9)
    assert (windy.airspeed, windy.heading) == pytest.approx((calm.airspeed, calm.heading))
    # the state is the ground track: ground velocity = air velocity + wind
    gn = windy.airspeed * math.cos(windy.heading) + 3.0
    ge = windy.airspeed * math.sin(windy.heading) - 4.0
    assert windy.state.speed == pytest.approx(math.hypot(gn, ge))
    assert windy.state.course == pytest.approx(math.atan2(ge, gn))


def test_calm_state_is_the_air_state() -> None:
    v = KinematicDynamics(UAVState(0.0, 0.0, 20.0, 0.3), LIMITS)
    fly(v, 3.0)
    assert (v.speed, v.course) == (v.airspeed, v.heading)


def test_wind_vector_blows_away_from_where_it_comes_from() -> None:
    wn, we = wind_vector(Wind(speed_mps=5.0, from_deg=270.0))  # from the west
    assert (wn, we) == pytest.approx((0.0, 5.0), abs=1e-12)


def test_world_drifts_with_the_scenario_wind() -> None:
    seconds = 10.0
    calm, windy = World(with_wind(), 4), World(with_wind(speed_mps=5.0, from_deg=180.0), 4)
    assert (windy.vehicle.north, windy.vehicle.east) == (calm.vehicle.north, calm.vehicle.east)
    calm.advance(seconds)
    windy.advance(seconds)
    assert windy.vehicle.north - calm.vehicle.north == pytest.approx(5.0 * seconds, abs=1e-6)
    assert windy.vehicle.east == pytest.approx(calm.vehicle.east, abs=1e-6)
    # the target is a ground vehicle and the zones are fixed to the ground
    assert np.array_equal(windy.target.position, calm.target.position)
    assert [windy.zone_now(z).north for z in windy.zones] == [
        calm.zone_now(z).north for z in calm.zones]


def test_gust_is_gauss_markov_with_the_dryden_time() -> None:
    field = WindField(Wind(speed_mps=5.0, from_deg=0.0, gust_std_mps=1.5), wind_rng(7),
                      altitude_m=120.0, airspeed=20.0)
    assert field.tau == pytest.approx(dryden_scale_length(120.0) / 20.0)
    assert dryden_scale_length(120.0) == pytest.approx(
        394.0 / (0.177 + 0.000823 * 394.0) ** 1.2 * 0.3048, rel=1e-3)
    dt = 0.5
    samples = []
    for _ in range(40_000):
        field.step(dt)
        samples.append(field.velocity)
    g = np.asarray(samples) - np.asarray(field.mean)
    assert np.mean(g, axis=0) == pytest.approx([0.0, 0.0], abs=0.1)
    assert np.std(g, axis=0) == pytest.approx([1.5, 1.5], rel=0.05)
    lag1 = np.corrcoef(g[:-1, 0], g[1:, 0])[0, 1]
    assert lag1 == pytest.approx(math.exp(-dt / field.tau), abs=0.02)


def test_gust_stream_is_seeded_and_leaves_the_others_alone() -> None:
    a = World(with_wind(speed_mps=5.0, gust_std_mps=1.0), 11)
    b = World(with_wind(speed_mps=5.0, gust_std_mps=1.0), 11)
    a.advance(3.0)
    b.advance(3.0)
    assert a.wind.velocity == b.wind.velocity and a.wind.velocity != (
        World(with_wind(speed_mps=5.0, gust_std_mps=1.0), 12).wind.velocity)
    calm = World(with_wind(), 11)
    assert calm.radar_measurement() == World(with_wind(speed_mps=5.0,
                                                       gust_std_mps=1.0), 11).radar_measurement()


def test_reports_carry_the_wind_and_the_airspeed() -> None:
    world = World(with_wind(speed_mps=6.0, from_deg=30.0), 2)
    world.advance(2.0)
    wn, we, wd = report.world_wind(world)
    assert (wn, we, wd) == pytest.approx((*wind_vector(Wind(speed_mps=6.0, from_deg=30.0)), 0.0))
    fields = report.wind_fields(world)
    assert fields["direction"] == pytest.approx(30.0, abs=1e-4)
    assert fields["speed"] == pytest.approx(6.0, abs=1e-5)
    v = world.vehicle
    assert report.airspeed(world) == pytest.approx(v.airspeed, abs=1e-9)
    assert abs(world.uav.speed - v.airspeed) > 1.0  # VFR_HUD groundspeed differs
    nav = nav_state(world)
    assert (nav.speed, nav.course) == (world.uav.speed, world.uav.course)
    assert (nav.airspeed, nav.heading) == (v.airspeed, v.heading)
    # the in-process companion hears the WIND message
    modes = mode_machine_for(world, 20.0)
    assert SimVehicle(world, modes)._wind() == pytest.approx(decode_wind(30.0, 6.0), abs=1e-5)
    assert SimVehicle(World(with_wind(), 2), modes)._wind() == (0.0, 0.0)


def test_airspeed_demand_is_an_airspeed_in_wind() -> None:
    world = World(with_wind(speed_mps=8.0, from_deg=90.0), 1)  # across the start heading
    modes = mode_machine_for(world, 20.0)
    airframe = GuidedAirframe(world, modes)
    modes.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, [0.0, 16.0, 0.0], 0.0)
    airframe.advance_to(5.0)
    assert world.vehicle.airspeed == pytest.approx(16.0)
    assert world.uav.speed != pytest.approx(16.0, abs=0.5)


# -- ArduPlane's own use of the wind ------------------------------------------------------

PAPER = {"AIRSPEED_MIN": 12, "AIRSPEED_MAX": 30, "AIRSPEED_CRUISE": 20, "ROLL_LIMIT_DEG": 35,
         "STALL_PREVENTION": 0}


def headwind_state(ground: float, air: float = 20.0) -> NavState:
    return NavState(0.0, 0.0, 0.0, ground, 120.0, airspeed=air, heading=0.0)


def test_min_groundspeed_raises_the_airspeed_by_the_undershoot() -> None:
    m = GuidedModeMachine(autopilot_params({**PAPER, "MIN_GROUNDSPEED": 18}))
    # 20 m/s airspeed into a 6 m/s headwind: 14 m/s over the ground, 4 short
    assert m.update(0.0, headwind_state(14.0)).airspeed == 24.0
    # a 0.8 m/s smaller undershoot keeps the offset (hysteresis below 1.2 m/s) ...
    assert m.update(0.1, headwind_state(14.8)).airspeed == 24.0
    # ... a larger fall takes it
    assert m.update(0.2, headwind_state(16.6)).airspeed == 21.0
    # the last metre per second stays too (a fall of 1 < 1.2) ...
    assert m.update(0.3, headwind_state(26.0)).airspeed == 21.0
    # ... and a tail wind from the start raises nothing
    fresh = GuidedModeMachine(autopilot_params({**PAPER, "MIN_GROUNDSPEED": 18}))
    assert fresh.update(0.0, headwind_state(26.0)).airspeed == 20.0


def test_min_groundspeed_uses_the_forward_ground_speed() -> None:
    m = GuidedModeMachine(autopilot_params({**PAPER, "MIN_GROUNDSPEED": 18}))
    # heading north, drifting east: ground speed 20 but only 14 of it forward
    crab = NavState(0.0, 0.0, math.acos(14.0 / 20.0), 20.0, 120.0, airspeed=20.0, heading=0.0)
    assert m.update(0.0, crab).airspeed == 24.0


@pytest.mark.parametrize(("kind", "expected_sign"), [
    (HEADING_TYPE_HEADING, 1.0), (HEADING_TYPE_COURSE_OVER_GROUND, -1.0)])
def test_guided_heading_type_picks_yaw_or_course(kind: int, expected_sign: float) -> None:
    m = GuidedModeMachine(autopilot_params(PAPER))
    m.update(0.0, headwind_state(20.0))
    assert m.command(43002, [float(kind), 10.0, 5.0], 0.0) == mc.MAV_RESULT_ACCEPTED
    # yaw 0, course 20 deg (a crab): target 10 deg is right of the yaw, left of the course
    s = NavState(0.0, 0.0, math.radians(20.0), 20.0, 120.0, airspeed=20.0, heading=0.0)
    bank = m.heading_bank(s)
    assert bank is not None and math.copysign(1.0, bank) == expected_sign


# -- scenario keys ----------------------------------------------------------------------

def test_wind_and_dynamics_keys() -> None:
    base = load_scenario("reference").model_dump()
    assert load_scenario("reference").wind is None
    assert load_scenario("reference").uav.response == "ideal"
    with pytest.raises(ConfigError, match=r"uav.*no JSBSim aircraft named 'Nope'"):
        parse_scenario({**base, "uav": {**base["uav"], "dynamics": "jsbsim",
                                         "airframe": "Nope"}}, "t.yaml")
    with pytest.raises(ConfigError, match=r"uav\.response"):
        parse_scenario({**base, "uav": {**base["uav"], "response": "magic"}}, "t.yaml")
    with pytest.raises(ConfigError, match=r"wind\.speed_mps"):
        parse_scenario({**base, "wind": {"speed_mps": -1}}, "t.yaml")
    ok = parse_scenario({**base, "wind": {"speed_mps": 4, "from_deg": 90}}, "t.yaml")
    assert ok.wind == Wind(speed_mps=4.0, from_deg=90.0, gust_std_mps=0.0)


def test_physical_scenario() -> None:
    s = load_scenario("physical")
    assert (s.uav.dynamics, s.uav.response, s.uav.altitude_m) == ("kinematic", "arduplane", 120)
    assert s.wind is not None and s.wind.speed_mps == 5.0
    assert s.target.speed is not None and s.uav.limits.speed_min > s.target.speed
    p = s.autopilot_overrides()
    lim = s.uav.limits
    assert (p["AIRSPEED_MIN"], p["AIRSPEED_MAX"], p["ROLL_LIMIT_DEG"]) == (
        lim.speed_min, lim.speed_max, lim.bank_max_deg)


def test_gust_block_draws_are_the_two_at_a_time_recursion_bit_for_bit() -> None:
    field = WindField(Wind(speed_mps=5.0, from_deg=30.0, gust_std_mps=1.2), wind_rng(4),
                      altitude_m=120.0, airspeed=20.0)
    rng = wind_rng(4)
    gust = rng.standard_normal(2) * 1.2
    assert np.array_equal(field.gust, gust)
    for k in range(3 * noise.BLOCK + 3):
        dt = 0.02 if k % 5 else 0.1
        field.step(dt)
        a = math.exp(-dt / field.tau)
        gust = a * gust + 1.2 * math.sqrt(1.0 - a * a) * rng.standard_normal(2)
        assert field.velocity == (field.mean[0] + float(gust[0]), field.mean[1] + float(gust[1]))
