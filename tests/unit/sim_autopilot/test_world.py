"""The simulated world: seeded streams, target truth, radar, obstacle sensor, metrics."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest

from companion.maths.angles import wrap_pi
from companion.zones import danger_shape, nofly_shape
from sim_autopilot.world.scenario import Scenario, load_scenario, parse_scenario
from sim_autopilot.world.world import World

BASE: dict[str, Any] = {
    "name": "unit",
    "duration_s": 60,
    "origin": {"lat_deg": 47.4, "lon_deg": 8.5, "alt_m": 400.0},
    "uav": {"north": 0, "east": 0, "speed": 20, "heading_deg": 90,
            "limits": {"speed_min": 12, "speed_max": 30, "accel_max": 3, "bank_max_deg": 35}},
    "target": {"north": 1000, "east": 0, "vel_north": 0, "vel_east": 0},
    "radar": {"sigma_r": 0.01, "sigma_phi": 0.0001, "period_s": 1.0},
    "obstacle_detection_range_m": 500,
    "obstacles": [],
}


def scenario(**changes: Any) -> Scenario:
    """BASE with top-level keys replaced (nested dicts merged one level deep)."""
    data = copy.deepcopy(BASE)
    for k, v in changes.items():
        if isinstance(v, dict) and isinstance(data.get(k), dict):
            data[k] = {**data[k], **v}
        else:
            data[k] = v
    return parse_scenario(data, "test")


def fly(world: World, steps: int, bank: float = 0.0, speed: float | None = None) -> list[Any]:
    """Advance ``steps`` seconds under a constant command, one radar measurement each."""
    out = []
    world.vehicle.command_bank(bank)
    if speed is not None:
        world.vehicle.command_speed(speed, 2.0)
    for _ in range(steps):
        world.advance(1.0)
        true_rel = world.target.position - world.uav.position
        out.append((world.radar_measurement(), true_rel, world.target.position))
    return out


def normalised_noise(samples: list[Any], sc: Scenario) -> np.ndarray:
    rows = []
    for meas, rel, _ in samples:
        r = math.hypot(rel[0], rel[1])
        b = math.atan2(rel[1], rel[0])
        rows.append(((meas.range - r) / (sc.radar.sigma_r * r),
                     wrap_pi(meas.bearing - b) / (sc.radar.sigma_phi * r)))
    return np.asarray(rows)


# -- seeded streams ---------------------------------------------------------------

def test_same_seed_same_truth_and_different_seed_differs() -> None:
    sc = load_scenario("reference")  # randomized starts, target acceleration noise

    def trace(seed: int) -> tuple[Any, ...]:
        w = World(sc, seed)
        start = (w.uav.north, w.uav.east, w.uav.course)
        zones = [(z.north, z.east) for z in w.zones]
        samples = fly(w, 15)
        meas = [(m.range, m.bearing, m.time) for m, _, _ in samples]
        targets = [tuple(tp) for _, _, tp in samples]
        return start, zones, meas, targets

    a, b, c = trace(5), trace(5), trace(6)
    assert a == b
    for part_a, part_c in zip(a, c, strict=True):
        assert part_a != part_c


def test_initial_perturbations_have_the_scenario_spread() -> None:
    sc = load_scenario("reference")
    starts = np.array([World(sc, s).uav.position for s in range(60)])
    spread = starts - [sc.uav.north, sc.uav.east]
    std = sc.randomize.uav_position_std_m
    assert 0.6 * std < float(np.std(spread)) < 1.4 * std
    unperturbed = sc.model_copy(update={"randomize": sc.randomize.model_copy(
        update={"uav_position_std_m": 0.0, "obstacle_position_std_m": 0.0})})
    w = World(unperturbed, 3)
    assert (w.uav.north, w.uav.east) == (sc.uav.north, sc.uav.east)
    assert (w.zones[0].north, w.zones[0].east) == (sc.obstacles[0].north, sc.obstacles[0].east)
    assert w.uav.course == pytest.approx(math.radians(sc.uav.heading_deg))


def test_common_random_numbers_across_different_commands() -> None:
    """Two policies with the same seed meet the same radar noise draws and target path."""
    sc = load_scenario("reference")
    wa, wb = World(sc, 11), World(sc, 11)
    sa = fly(wa, 20, bank=0.0)
    sb = fly(wb, 20, bank=math.radians(25), speed=28.0)
    # the two vehicles really went different ways (so geometry and range differ) ...
    assert math.dist(wa.uav.position, wb.uav.position) > 200.0
    assert abs(sa[-1][0].range - sb[-1][0].range) > 50.0
    # ... yet the target truth and the normalised noise draws are identical
    for (_, _, ta), (_, _, tb) in zip(sa, sb, strict=True):
        assert np.array_equal(ta, tb)
    na, nb = normalised_noise(sa, sc), normalised_noise(sb, sc)
    np.testing.assert_allclose(na, nb, rtol=0, atol=1e-6)
    assert np.std(na) > 0.3  # real noise, not zeros
    nc = normalised_noise(fly(World(sc, 12), 20), sc)
    assert not np.allclose(na, nc)


def test_target_stream_does_not_depend_on_how_often_the_radar_is_read() -> None:
    sc = load_scenario("reference")
    wa, wb = World(sc, 2), World(sc, 2)
    for _ in range(10):
        wa.advance(1.0)
        wb.advance(1.0)
        for _ in range(3):
            wb.radar_measurement()
    assert np.array_equal(wa.target.state, wb.target.state)


def test_radar_measurement_is_range_and_bearing_clockwise_from_north() -> None:
    sc = scenario(target={"north": 0, "east": 0, "vel_north": 0, "vel_east": 0},
                  uav={"north": -300, "east": -400},
                  radar={"sigma_r": 1e-9, "sigma_phi": 1e-12})
    m = World(sc, 0).radar_measurement()
    assert m.range == pytest.approx(500.0, abs=1e-3)
    assert m.bearing == pytest.approx(math.atan2(400, 300), abs=1e-6)  # north-east
    assert m.time == 0.0


# -- target truth -----------------------------------------------------------------

def test_constant_velocity_target_without_noise_moves_exactly() -> None:
    sc = scenario(target={"north": 10, "east": -20, "vel_north": 3, "vel_east": 4,
                          "accel_noise_std": 0.0})
    w = World(sc, 0)
    w.advance(25.0)
    np.testing.assert_allclose(w.target.state, [10 + 75, -20 + 100, 3, 4], atol=1e-6)


def test_road_path_target_follows_the_polyline_at_its_speed() -> None:
    sc = load_scenario("corridor")  # path (0,0) -> (0,900) -> (600,1500) -> (600,2400), 15 m/s
    assert sc.target.path == [(0, 0), (0, 900), (600, 1500), (600, 2400)]
    w = World(sc, 0)
    np.testing.assert_allclose(w.target.position, [0, 0], atol=1e-9)
    w.advance(30.0)  # 450 m along the first leg
    np.testing.assert_allclose(w.target.state, [0, 450, 0, 15], atol=1e-6)
    w.advance(40.0)  # 1050 m: 150 m along the diagonal leg
    d = 150 / math.sqrt(2)
    v = 15 / math.sqrt(2)
    np.testing.assert_allclose(w.target.state, [d, 900 + d, v, v], atol=1e-6)
    # at s = 900 + 600*sqrt(2) + 300: 300 m along the last leg (heading east)
    t_total = (900 + 600 * math.sqrt(2) + 300) / 15
    w.advance(t_total - 70.0)
    np.testing.assert_allclose(w.target.state, [600, 1800, 0, 15], atol=1e-5)
    w.advance(100.0)  # past the end: it stops at the last point
    np.testing.assert_allclose(w.target.state, [600, 2400, 0, 0], atol=1e-9)


# -- obstacles and the obstacle sensor --------------------------------------------

def test_obstacle_detection_latches_at_the_sensor_range() -> None:
    sc = scenario(obstacles=[{"north": 0, "east": 600, "r_nofly": 50, "r_danger": 100},
                             {"north": 5000, "east": 5000, "r_nofly": 50, "r_danger": 100}])
    w = World(sc, 0)  # UAV at the origin flying east at 20 m/s, sensor range 500 m
    assert w.reported_zones() == []
    w.advance(4.9)  # 502 m from the first zone
    assert w.reported_zones() == []
    w.advance(0.2)  # 498 m
    zones = w.reported_zones()
    assert [z.zone_id for z in zones] == [1]
    assert (zones[0].north, zones[0].east) == (0.0, 600.0)
    assert zones[0].r_nofly == 50 and zones[0].r_danger == 100
    # flown far away: the zone stays reported (latched), the far one never appears
    w.vehicle.east = -4000.0
    w.advance(1.0)
    assert [z.zone_id for z in w.reported_zones()] == [1]


def test_zone_within_range_at_start_is_reported_immediately() -> None:
    sc = scenario(obstacles=[{"north": 0, "east": 400, "r_nofly": 50, "r_danger": 100}])
    assert [z.zone_id for z in World(sc, 0).reported_zones()] == [1]


def test_moving_obstacle_centre_moves_at_its_velocity() -> None:
    sc = scenario(obstacles=[{"north": 300, "east": 100, "r_nofly": 40, "r_danger": 80,
                              "vel_north": -6, "vel_east": 2.5}])
    w = World(sc, 0)
    w.advance(10.0)
    z = w.zone_now(w.zones[0])
    assert (z.north, z.east) == pytest.approx((300 - 60, 100 + 25), abs=1e-9)
    assert z.time == pytest.approx(10.0)
    (rep,) = w.reported_zones()
    assert (rep.north, rep.east) == pytest.approx((240, 125), abs=1e-9)
    assert (rep.vel_north, rep.vel_east) == (-6, 2.5)
    np.testing.assert_allclose(rep.centre_at(20.0), [180, 150], atol=1e-9)


def test_moving_obstacle_is_detected_when_it_comes_into_range() -> None:
    # UAV flies north at 12 m/s; the zone starts 800 m behind it and moves north at 32 m/s
    sc = scenario(uav={"heading_deg": 0, "speed": 12},
                  obstacles=[{"north": -800, "east": 0, "r_nofly": 30, "r_danger": 60,
                              "vel_north": 32}])
    w = World(sc, 0)
    w.advance(14.8)  # gap 800 - 20 * 14.8 = 504 m
    assert w.reported_zones() == []
    w.advance(0.4)  # 496 m
    assert len(w.reported_zones()) == 1


# -- waypoint counting and clearance ----------------------------------------------

ZONE = {"north": 0, "east": 0, "r_nofly": 50, "r_danger": 100}


def _placed(north: float, east: float, zones: list[dict[str, Any]] | None = None) -> World:
    w = World(scenario(obstacles=zones or [ZONE], uav={"north": north, "east": east}), 0)
    return w


@pytest.mark.parametrize(
    ("pos", "danger", "nofly"),
    [((0, 75), 1, 0), ((-60, 60), 1, 0), ((0, 30), 1, 1), ((0, 0), 1, 1), ((0, 150), 0, 0),
     ((0, 100), 1, 0), ((50, 0), 1, 1), ((0, 100.01), 0, 0)],
    ids=["danger-only", "danger-diag", "nofly", "centre", "outside", "on-danger-boundary",
         "on-nofly-boundary", "just-outside"],
)
def test_waypoint_counting(pos: tuple[float, float], danger: int, nofly: int) -> None:
    w = _placed(*pos)
    w.record_waypoint()
    assert (w.metrics.danger_waypoints, w.metrics.nofly_waypoints) == (danger, nofly)
    assert w.metrics.waypoints == [(0.0, float(pos[0]), float(pos[1]))]
    assert len(w.metrics.targets) == 1


def test_waypoint_in_two_overlapping_zones_counts_once() -> None:
    w = _placed(0, 0, [ZONE, {**ZONE, "east": 20}])
    w.record_waypoint()
    assert (w.metrics.danger_waypoints, w.metrics.nofly_waypoints) == (1, 1)


def test_waypoints_accumulate_as_the_uav_moves() -> None:
    w = _placed(0, 75)
    w.record_waypoint()  # danger only
    w.vehicle.east = 10.0
    w.record_waypoint()  # no-fly
    w.vehicle.east = 400.0
    w.record_waypoint()  # clear
    assert (w.metrics.danger_waypoints, w.metrics.nofly_waypoints) == (2, 1)


def test_waypoint_counts_a_moving_zone_where_it_is_now() -> None:
    w = World(scenario(uav={"north": 0, "east": 0, "heading_deg": 0, "speed": 12},
                       obstacles=[{**ZONE, "north": -200, "vel_north": 32}]), 0)
    w.record_waypoint()  # zone centre 200 m behind: clear
    assert w.metrics.danger_waypoints == 0
    w.advance(10.0)  # UAV at 120 m north, zone centre at 120 m north
    w.record_waypoint()
    assert (w.metrics.danger_waypoints, w.metrics.nofly_waypoints) == (1, 1)


def test_min_nofly_clearance_goes_negative_on_incursion_sampled_at_physics_rate() -> None:
    # flying east at 20 m/s straight through a zone centred 210.3 m ahead: a
    # once-per-second sample would see at best 9.7 m off the centre (-40.3 m)
    w = World(scenario(obstacles=[{"north": 0, "east": 210.3, "r_nofly": 50, "r_danger": 80}]),
              0)
    assert w.metrics.min_nofly_clearance == pytest.approx(210.3 - 50)
    w.advance(20.0)
    assert w.metrics.min_nofly_clearance < -49.5
    assert w.metrics.min_nofly_clearance >= -50.0 - 1e-9


def test_min_nofly_clearance_positive_when_the_zone_is_missed() -> None:
    w = World(scenario(obstacles=[{"north": 120, "east": 200, "r_nofly": 50, "r_danger": 80}]), 0)
    w.advance(20.0)
    assert w.metrics.min_nofly_clearance == pytest.approx(70.0, abs=0.5)


def test_min_nofly_clearance_tracks_a_moving_zone() -> None:
    # the zone overtakes the UAV head-on from behind: it passes straight through
    w = World(scenario(uav={"heading_deg": 0, "speed": 12},
                       obstacles=[{"north": -300, "east": 0, "r_nofly": 40, "r_danger": 60,
                                   "vel_north": 30}]), 0)
    w.advance(30.0)
    assert -40.0 - 1e-9 <= w.metrics.min_nofly_clearance < -39.5


def test_no_obstacles_means_infinite_clearance_and_no_zone_reports() -> None:
    w = World(scenario(), 0)
    w.advance(5.0)
    w.record_waypoint()
    assert w.metrics.min_nofly_clearance == math.inf
    assert w.reported_zones() == []
    assert w.metrics.danger_waypoints == 0


def test_record_estimate_measures_distance_to_truth_now() -> None:
    w = World(scenario(target={"north": 1000, "east": 0, "vel_north": 0, "vel_east": 5}), 0)
    w.advance(2.0)
    w.record_estimate(w.time, 1003.0, 14.0)  # truth (1000, 10)
    assert w.metrics.distance_errors == [pytest.approx(5.0)]
    assert w.metrics.mean_distance_error == pytest.approx(5.0)
    assert w.metrics.per_run()["mean_distance_error_m"] == pytest.approx(5.0)


def test_time_advances_and_the_run_finishes() -> None:
    w = World(scenario(duration_s=3), 0)
    assert not w.finished
    for _ in range(3):
        w.advance(1.0)
    assert w.time == 3.0 and w.finished


def _step_by_step_target(state: np.ndarray, q: float, dt: float, draws: np.ndarray) -> None:
    """The target's constant-velocity step as written per step with numpy (the reference
    the batched :meth:`TargetTruth.advance` must reproduce to the last bit)."""
    for w in draws.reshape(-1, 4):
        c11, c12, c22 = q * q * dt**3 / 3.0, q * q * dt**2 / 2.0, q * q * dt
        l11 = math.sqrt(c11)
        l21 = c12 / l11
        l22 = math.sqrt(max(c22 - l21 * l21, 0.0))
        state[:2] += state[2:] * dt + np.array([l11 * w[0], l11 * w[1]])
        state[2:] += np.array([l21 * w[0] + l22 * w[2], l21 * w[1] + l22 * w[3]])


@pytest.mark.parametrize("q", [0.05, 2.0])
def test_target_advance_in_batches_is_the_per_step_integration_bit_for_bit(q: float) -> None:
    w = World(scenario(target={"north": 100, "east": -50, "vel_north": 3, "vel_east": 15,
                               "accel_noise_std": q}), 5)
    ref_rng = copy.deepcopy(w.target._rng)  # the target's own stream, from its start
    ref = w.target.state
    sizes = [1, 3, 7, 8, 50, 5, 600, 2, 49, 1]  # loops, arrays, across noise blocks
    for k, dt in zip(sizes, [0.02, 0.02, 0.1, 0.02, 0.02, 1 / 30, 0.02, 0.05, 0.02, 0.02],
                     strict=True):
        w.target.advance(dt, k)
        _step_by_step_target(ref, q, dt, ref_rng.standard_normal(4 * k))
        assert np.array_equal(w.target.state, ref)
    w.target.step(0.02)
    _step_by_step_target(ref, q, 0.02, ref_rng.standard_normal(4))
    assert np.array_equal(w.target.state, ref)


def test_clearance_sampling_equals_the_plain_signed_distances() -> None:
    """The per-step sampler's shortcuts (scalar circles, one field for a polygon's two
    boundaries, ellipses skipped where their bound rules out a new minimum) give the
    minima of the zones' own ``signed_distance`` over every physics step."""
    obstacles = [
        {"north": -132, "east": 150, "r_nofly": 30, "r_danger": 60, "vel_east": -1},
        {"north": -280, "east": 0, "r_nofly": 60, "r_danger": 90, "minor_ratio": 0.4,
         "orientation_deg": 30, "vel_north": 0.5},
        {"polygon": [[-100, -150], [-180, -120], [-150, -200]], "danger_margin_m": 40},
        {"polygon": [[-2000, -2000], [-2000, 3000], [2000, 3000], [2000, -2000]],
         "inclusion": True, "danger_margin_m": 100},
    ]
    w = World(scenario(obstacles=obstacles, randomize={"uav_position_std_m": 0,
                                                       "obstacle_position_std_m": 0}), 3)
    w.vehicle.command_bank(0.3)
    shapes = [(z, nofly_shape(z), danger_shape(z)) for z in w.zones]
    n_min = d_min = math.inf
    for _ in range(60 * 50):
        w.advance(0.02)
        p = np.array([w.vehicle.north, w.vehicle.east])
        for z, nofly, danger in shapes:
            rel = p - z.centre_at(w.time)
            n_min = min(n_min, nofly.signed_distance(rel))
            d_min = min(d_min, danger.signed_distance(rel))
    assert w.metrics.min_nofly_clearance == n_min
    assert w.metrics.min_danger_clearance == d_min
    assert d_min < 0.0  # the turn flies through the danger zones
