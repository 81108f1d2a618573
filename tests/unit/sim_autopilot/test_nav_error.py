"""The sim's slant-range radar and navigation error, and how both reach the companion:
the radar flags on the wire, the height a slant range is fused with, the position the
in-process vehicle reports, and the radar model a campaign run configures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.mavlink.messages import radar_from_fields, radar_target_measurement
from companion.stats import ServiceStats
from companion.types import RadarMeasurement, UAVState
from companion.vehicle import RadarQueue, StateHistory, StateSample
from companion.vehicle.radar import RadarFix
from sim_autopilot.runs.inprocess import SimVehicle, guidance_config_for
from sim_autopilot.world import noise
from sim_autopilot.world.airframe import mode_machine_for
from sim_autopilot.world.nav_error import NavigationError, navigation_rng, radar_model_for
from sim_autopilot.world.scenario import Navigation, Scenario, load_scenario
from sim_autopilot.world.world import World

NAV = Navigation(white_std_m=0.5, bias_std_m=1.5, bias_tau_s=30.0)


def _scenario(geometry: str = "planar", nav: Navigation | None = None) -> Scenario:
    s = load_scenario("reference")
    radar = s.radar.model_copy(update={"geometry": geometry})
    return s.model_copy(update={"radar": radar, "navigation": nav})


# -- the scenario keys ------------------------------------------------------------------


def test_reference_scenarios_keep_the_planar_radar_and_exact_navigation() -> None:
    for name in ("reference", "crossing", "corridor", "ellipse"):
        s = load_scenario(name)
        assert s.radar.geometry == "planar" and s.navigation is None
    world = World(load_scenario("reference"), seed=3)
    world.advance(2.0)
    assert world.reported_uav == world.uav
    assert not world.radar_measurement().slant


# -- the radar --------------------------------------------------------------------------


def test_slant_radar_measures_from_the_altitude_with_noise_proportional_to_it() -> None:
    scen = _scenario("slant")
    tgt = scen.target
    # the UAV starts over the target: the slant range is mostly height, not ground range
    scen = scen.model_copy(update={"uav": scen.uav.model_copy(
        update={"north": tgt.north, "east": tgt.east})})
    world = World(scen, seed=4)
    h = scen.uav.altitude_m
    errors = []
    for _ in range(400):
        world.advance(0.01)
        m = world.radar_measurement()
        rel = world.target.position - world.uav.position
        s = math.hypot(math.hypot(*rel), h)
        assert m.slant and m.range >= 0.0
        errors.append((m.range - s) / (scen.radar.sigma_r * s))
    # the normalised range errors: zero mean, unit std (proportional to the slant range)
    assert abs(np.mean(errors)) < 0.2
    assert np.std(errors) == pytest.approx(1.0, abs=0.12)


def test_the_planar_flag_is_set_on_the_wire_for_planar_ranges_only() -> None:
    planar = RadarMeasurement(1.0, 200.0, 0.3)
    slant = RadarMeasurement(1.0, 200.0, 0.3, slant=True)
    assert radar_target_measurement(planar)["flags"] == 1 | 2
    assert radar_target_measurement(slant)["flags"] == 1
    assert not radar_from_fields(radar_target_measurement(planar)).slant
    assert radar_from_fields(radar_target_measurement(slant)).slant
    # a radar sending only "valid" measures slant range, as real radars do
    assert radar_from_fields({**radar_target_measurement(planar), "flags": 1}).slant


def test_radar_queue_gives_a_slant_range_the_height_above_the_ground() -> None:
    history = StateHistory()
    history.add(StateSample(1000, UAVState(0.0, 0.0, 20.0, 0.0), 450.0))
    ground: list[float | None] = [330.0]
    queue = RadarQueue(history, ServiceStats(), lambda: ground[0])
    queue.add(1_000_000, RadarMeasurement(1.0, 200.0, 0.1, slant=True))
    queue.add(1_000_001, RadarMeasurement(1.0, 200.0, 0.1))
    slant, planar = queue.take(2_000_000)
    assert slant.measurement.height == pytest.approx(120.0)
    assert math.isnan(planar.measurement.height)  # a planar range needs none
    ground[0] = None  # the ground not known yet: no height, the tracker rejects it
    queue.add(1_000_002, RadarMeasurement(1.0, 200.0, 0.1, slant=True))
    (late,) = queue.take(2_000_000)
    assert math.isnan(late.measurement.height)
    # by default the ground is unknown: no height is guessed
    queue = RadarQueue(history, ServiceStats())
    queue.add(1_000_000, RadarMeasurement(1.0, 200.0, 0.1, slant=True))
    assert math.isnan(queue.take(2_000_000)[0].measurement.height)


def test_in_process_vehicle_fuses_slant_ranges_with_the_altitude() -> None:
    world = World(_scenario("slant"), seed=1)
    vehicle = SimVehicle(world, mode_machine_for(world, world.scenario.uav.speed))
    vehicle.publish_radar(world.radar_measurement())
    (fix,) = vehicle.take_radar(10**9)
    assert isinstance(fix, RadarFix) and fix.measurement.slant
    assert fix.measurement.height == world.scenario.uav.altitude_m


# -- navigation error -------------------------------------------------------------------


def test_reported_position_carries_the_navigation_error_and_the_radar_the_truth() -> None:
    world = World(_scenario("planar", NAV), seed=5)
    vehicle = SimVehicle(world, mode_machine_for(world, world.scenario.uav.speed))
    world.advance(3.0)
    off = world.navigation.offset
    assert np.hypot(*off) > 0.0
    np.testing.assert_allclose(world.reported_uav.position - world.uav.position, off)
    vehicle.publish_position()
    np.testing.assert_allclose(vehicle.sample.state.position, world.reported_uav.position,
                               atol=0.02)  # the degE7 rounding
    m = world.radar_measurement()  # from the true position
    rel = world.target.position - world.uav.position
    assert m.range == pytest.approx(math.hypot(*rel), rel=0.05)


def test_navigation_error_is_reproducible_per_seed_and_apart_from_the_others() -> None:
    def offsets(seed: int, nav: Navigation | None) -> tuple[np.ndarray, list[float]]:
        world = World(_scenario("planar", nav), seed)
        out, radar = [], []
        for _ in range(20):
            world.advance(0.5)
            out.append(world.navigation.offset.copy())
            radar.append(world.radar_measurement().range)
        return np.array(out), radar

    a, ra = offsets(7, NAV)
    b, rb = offsets(7, NAV)
    c, _ = offsets(8, NAV)
    _, r_exact = offsets(7, None)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.all(np.abs(np.diff(a, axis=0)) > 0.0)  # it moves as the world advances
    assert ra == rb == r_exact  # the radar's stream is untouched by the navigation error


def test_bias_is_a_stationary_gauss_markov_process_and_the_noise_white() -> None:
    """Over many independent chains: the bias keeps its std, is correlated
    exp(-lag / tau) over a lag, and the white part is uncorrelated step to step."""
    n, dt, steps = 3000, 0.1, 10
    tau, sb, sw = 0.5, 2.0, 0.4
    rng = np.random.default_rng(0)
    nav = Navigation(white_std_m=0.0, bias_std_m=sb, bias_tau_s=tau)
    chains = [NavigationError(nav, rng) for _ in range(n)]
    first = np.array([c.offset[0] for c in chains])
    for _ in range(steps):
        for c in chains:
            c.step(dt)
    last = np.array([c.offset[0] for c in chains])
    assert np.std(first) == pytest.approx(sb, rel=0.05)
    assert np.std(last) == pytest.approx(sb, rel=0.05)
    rho = float(np.corrcoef(first, last)[0, 1])
    assert rho == pytest.approx(math.exp(-steps * dt / tau), abs=0.05)  # e^-2 = 0.135
    white = NavigationError(Navigation(white_std_m=sw, bias_std_m=0.0), rng)
    seq = []
    for _ in range(4000):
        white.step(dt)
        seq.append(white.offset[1])
    assert np.std(seq) == pytest.approx(sw, rel=0.05)
    assert abs(np.corrcoef(seq[:-1], seq[1:])[0, 1]) < 0.05


def test_navigation_rng_is_its_own_stream() -> None:
    assert navigation_rng(3).random() == navigation_rng(3).random()
    assert navigation_rng(3).random() != navigation_rng(4).random()


# -- the companion's radar model for a sim run --------------------------------------------


def test_campaign_radar_model_takes_the_scenario_navigation_error() -> None:
    exact = radar_model_for(_scenario())
    assert exact.uav_position_std_m == 0.0 and exact.uav_position_bias_std_m == 0.0
    noisy = radar_model_for(_scenario("slant", NAV))
    assert noisy.uav_position_std_m == NAV.white_std_m
    assert noisy.uav_position_bias_std_m == NAV.bias_std_m
    assert noisy.sigma_r == load_scenario("reference").radar.sigma_r
    cfg = guidance_config_for(_scenario("slant", NAV), "constrained")
    assert cfg.radar == noisy


def test_block_drawn_noise_is_the_four_at_a_time_recursion_bit_for_bit() -> None:
    """The error keeps python floats and draws its noise in blocks: the same numbers as
    drawing four normals per step from the same stream."""
    nav = Navigation(white_std_m=0.7, bias_std_m=1.5, bias_tau_s=20.0)
    err = NavigationError(nav, navigation_rng(9))
    rng = navigation_rng(9)
    bias = rng.standard_normal(2) * nav.bias_std_m
    white = rng.standard_normal(2) * nav.white_std_m
    for k in range(3 * noise.BLOCK + 5):
        dt = 0.02 if k % 7 else 0.05
        err.step(dt)
        a = math.exp(-dt / nav.bias_tau_s)
        w = rng.standard_normal(4)
        bias = a * bias + math.sqrt(1.0 - a * a) * nav.bias_std_m * w[:2]
        white = nav.white_std_m * w[2:]
        assert np.array_equal(err.offset, bias + white)
    state = UAVState(10.0, -20.0, 18.0, 0.4)
    rep = err.reported(state)
    assert (rep.north, rep.east) == (10.0 + float((bias + white)[0]),
                                     -20.0 + float((bias + white)[1]))
