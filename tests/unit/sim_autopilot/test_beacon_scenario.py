"""The sim's GPS beacon: scenario ``target.beacon`` validation, the beacon player
(sim_autopilot/beacon.py), its reports over the endpoint from the beacon's system id,
and the in-process vehicle port delivering them as fixes like the MAVLink port does."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.mavlink.beacon import beacon_report
from companion.mavlink.transports import VirtualBus
from companion.vehicle.fixes import PositionFix
from companion.vehicle.radar import RadarFix
from sim_autopilot.mavlink.endpoint import SimEndpoint
from sim_autopilot.runs.inprocess import SimVehicle
from sim_autopilot.world.airframe import mode_machine_for
from sim_autopilot.world.beacon import BeaconPlayer, target_settings
from sim_autopilot.world.scenario import load_scenario, parse_scenario
from sim_autopilot.world.world import World


def beacon_doc(**beacon: Any) -> dict[str, Any]:
    scn = load_scenario("beacon").model_dump()
    scn["target"]["beacon"] = {"sysid": 42, "rate_hz": 1.0, "std_m": 5.0, **beacon}
    return scn


def test_the_bundled_beacon_scenario() -> None:
    scn = load_scenario("beacon")
    b = scn.target.beacon
    assert b is not None and (b.sysid, b.rate_hz, b.std_m, b.radar) == (42, 1.0, 5.0, False)
    assert scn.autopilot_params is not None
    assert load_scenario("reference").target.beacon is None  # absent: no beacon
    settings = target_settings(b)
    assert (settings.source, settings.beacon_system_id, settings.beacon_std_m) == (
        "beacon", 42, 5.0)


@pytest.mark.parametrize(("beacon", "key"), [
    ({"sysid": 1}, "target.beacon.sysid"),  # the simulated vehicle's own id
    ({"sysid": 256}, "target.beacon.sysid"),
    ({"rate_hz": 0.0}, "target.beacon.rate_hz"),
    ({"std_m": 0.0}, "target.beacon.std_m"),
    ({"clock_offset_s": -1.0}, "target.beacon.clock_offset_s"),
    ({"colour": "red"}, "target.beacon.colour"),
])
def test_bad_beacons_name_their_key(beacon: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_scenario(beacon_doc(**beacon), "x.yaml")
    assert key in str(err.value)


def test_the_player_reports_at_its_rate_with_its_noise_and_clock() -> None:
    scn = parse_scenario(beacon_doc(rate_hz=2.0, clock_offset_s=100.0), "x.yaml")
    assert scn.target.beacon is not None
    world = World(scn, seed=3)
    player = BeaconPlayer(world, scn.target.beacon)
    frame = scn.origin.frame
    errors, stamps = [], []
    for _ in range(2000):
        fields = player.due()
        if fields is not None:
            stamp, n, e, _ = beacon_report("GLOBAL_POSITION_INT", fields, frame)
            stamps.append(stamp)
            errors.append(np.array([n, e]) - world.target.position)
        world.advance(0.1)
    assert len(stamps) == 400  # 200 s at 2 Hz
    assert stamps[0] == 100_000 and np.all(np.diff(stamps) == 500)
    err = np.array(errors)
    assert np.std(err, axis=0) == pytest.approx([5.0, 5.0], rel=0.1)
    assert np.abs(np.mean(err, axis=0)).max() < 0.6


def test_the_endpoint_sends_it_from_the_beacons_system_and_can_silence_the_radar() -> None:
    scn = load_scenario("beacon")
    world = World(scn, seed=1)
    bus = VirtualBus((1, 1), (255, 190))
    ep = SimEndpoint(bus.a, world, mode_machine_for(world, scn.uav.speed))
    ep.publish_radar(world.radar_measurement())  # radar: false
    ep.poll_streams()
    ep.poll_streams()  # not due again at the same instant
    sent = bus.b.take_pending()  # type: ignore[attr-defined]
    beacon = [m for m in sent if m.name == "GLOBAL_POSITION_INT" and m.src_system == 42]
    assert len(beacon) == 1 and beacon[0]["time_boot_ms"] == 3_600_250
    own = [m for m in sent if m.src_system == 1]
    assert own and not any(m.name == "RADAR_TARGET_MEASUREMENT" for m in sent)
    assert bus.a.system_id == 1  # the endpoint speaks as the autopilot again


def test_the_in_process_port_delivers_stamped_beacon_fixes() -> None:
    scn = parse_scenario(beacon_doc(radar=True), "x.yaml")
    world = World(scn, seed=2)
    vehicle = SimVehicle(world, mode_machine_for(world, scn.uav.speed))
    for k in range(3):
        vehicle.publish_radar(world.radar_measurement())
        vehicle.publish_position()
        fixes = vehicle.take_radar(k * 1_000_000)
        assert [type(f) for f in fixes] == [RadarFix, PositionFix]
        beacon = fixes[1]
        assert isinstance(beacon, PositionFix) and beacon.t_us == k * 1_000_000
        assert np.allclose(beacon.cov, np.eye(2) * 25.0)
        assert np.linalg.norm(beacon.position - world.target.position) < 25.0
        world.advance(1.0)


def test_the_in_process_radar_is_silent_in_a_beacon_only_scenario() -> None:
    scn = load_scenario("beacon")  # radar: false
    world = World(scn, seed=2)
    vehicle = SimVehicle(world, mode_machine_for(world, scn.uav.speed))
    vehicle.publish_radar(world.radar_measurement())
    vehicle.publish_position()
    assert [type(f) for f in vehicle.take_radar(0)] == [PositionFix]
