"""The sim autopilot's MAVLink endpoint and runner over an in-process VirtualBus."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from companion.mavlink import constants as mc
from companion.mavlink.message import Message
from companion.mavlink.messages import attitude_target_fields, uav_state_from_global_position
from companion.mavlink.transports import Link, VirtualBus
from sim_autopilot.runs.runner import RunOptions, SimRunner
from sim_autopilot.testing.sim_rig import GCS, SimRig
from sim_autopilot.world.airframe import nav_state
from sim_autopilot.world.scenario import Scenario, load_scenario

SYS = 1


@pytest.fixture
def scenario() -> Scenario:
    return load_scenario("reference")




def command(rig: SimRig, cmd: int, *params: float, target: tuple[int, int] = (SYS, 1)) -> None:
    rig.command(cmd, *params, target=target)


def names(msgs: list[Message]) -> list[str]:
    return [m.name for m in msgs]


def test_heartbeat_says_fixed_wing_ardupilot_guided_armed(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    rig.ep.send_heartbeat()
    (hb,) = rig.drain()
    assert hb["type"] == mc.MAV_TYPE_FIXED_WING
    assert hb["autopilot"] == mc.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb["custom_mode"] == mc.PLANE_MODE_GUIDED
    assert hb["base_mode"] & mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb["base_mode"] & mc.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.src_system == SYS and hb.src_component == 1


def test_default_streams_and_position_near_start(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    msgs = rig.run_streams(2.0)
    counts = {n: names(msgs).count(n) for n in set(names(msgs))}
    assert counts["GLOBAL_POSITION_INT"] == 8 and counts["ATTITUDE"] == 8
    assert counts["VFR_HUD"] == 8 and counts["SYS_STATUS"] == 2 and counts["GPS_RAW_INT"] == 2
    gpi = next(m for m in msgs if m.name == "GLOBAL_POSITION_INT")
    _, state, alt = uav_state_from_global_position(gpi.fields, scenario.origin.frame)
    assert math.hypot(state.north - scenario.uav.north, state.east - scenario.uav.east) < 300
    assert alt == pytest.approx(scenario.origin.alt_m + scenario.uav.altitude_m, abs=0.01)


def test_set_message_interval_changes_and_stops_streams(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_GLOBAL_POSITION_INT, 100_000)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_ATTITUDE, -1)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000)
    acks = [m for m in rig.drain() if m.name == "COMMAND_ACK"]
    assert [a["result"] for a in acks] == [mc.MAV_RESULT_ACCEPTED, mc.MAV_RESULT_ACCEPTED,
                                          mc.MAV_RESULT_FAILED]
    assert all(a["command"] == mc.MAV_CMD_SET_MESSAGE_INTERVAL for a in acks)
    assert acks[0]["target_system"] == GCS[0] and acks[0]["target_component"] == GCS[1]
    msgs = names(rig.run_streams(1.0))
    assert msgs.count("GLOBAL_POSITION_INT") == 10 and "ATTITUDE" not in msgs
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_ATTITUDE, 0)  # back to default
    rig.drain()
    assert names(rig.run_streams(1.0)).count("ATTITUDE") == 4


def test_request_data_stream(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    rig.tell("REQUEST_DATA_STREAM", target_system=SYS, target_component=1,
             req_stream_id=mc.MAV_DATA_STREAM_POSITION, req_message_rate=2, start_stop=1)
    rig.tell("REQUEST_DATA_STREAM", target_system=SYS, target_component=1,
             req_stream_id=mc.MAV_DATA_STREAM_EXTRA1, req_message_rate=0, start_stop=0)
    assert rig.drain() == []  # a message, not a command: no ACK
    msgs = names(rig.run_streams(2.0))
    assert msgs.count("GLOBAL_POSITION_INT") == 4 and "ATTITUDE" not in msgs


def test_every_command_acked_and_foreign_ones_ignored(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    command(rig, 31337)
    (ack,) = rig.drain()
    assert ack["command"] == 31337 and ack["result"] == mc.MAV_RESULT_UNSUPPORTED
    command(rig, 31337, target=(SYS + 1, 1))
    command(rig, 31337, target=(SYS, 77))
    assert rig.drain() == []


def test_autopilot_version_and_home_on_request(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    command(rig, mc.MAV_CMD_REQUEST_MESSAGE, mc.MSG_ID_AUTOPILOT_VERSION)
    command(rig, mc.MAV_CMD_REQUEST_MESSAGE, mc.MSG_ID_HOME_POSITION)
    command(rig, mc.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    command(rig, mc.MAV_CMD_GET_HOME_POSITION)
    msgs = rig.drain()
    assert names(msgs) == ["COMMAND_ACK", "AUTOPILOT_VERSION", "COMMAND_ACK", "HOME_POSITION",
                           "COMMAND_ACK", "AUTOPILOT_VERSION", "COMMAND_ACK", "HOME_POSITION"]
    assert all(m["result"] == mc.MAV_RESULT_ACCEPTED for m in msgs if m.name == "COMMAND_ACK")
    version = msgs[1]
    assert version["capabilities"] & mc.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version["capabilities"] & mc.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    home = msgs[3]
    assert home["latitude"] == round(scenario.origin.lat_deg * 1e7)


def test_mode_change_by_command_and_set_mode(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    command(rig, mc.MAV_CMD_DO_SET_MODE, 0, mc.PLANE_MODE_LOITER)  # no custom-mode flag
    (ack,) = rig.drain()
    assert ack["result"] == mc.MAV_RESULT_DENIED and rig.modes.mode == mc.PLANE_MODE_GUIDED
    command(rig, mc.MAV_CMD_DO_SET_MODE, mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            mc.PLANE_MODE_LOITER)
    rig.ep.send_heartbeat()
    ack, hb = rig.drain()
    assert ack["result"] == mc.MAV_RESULT_ACCEPTED and hb["custom_mode"] == mc.PLANE_MODE_LOITER
    rig.tell("SET_MODE", target_system=SYS, base_mode=1, custom_mode=mc.PLANE_MODE_GUIDED)
    (ack,) = rig.drain()
    assert ack["command"] == mc.MSG_ID_SET_MODE and ack["result"] == mc.MAV_RESULT_ACCEPTED
    assert rig.modes.mode == mc.PLANE_MODE_GUIDED


def test_guided_change_speed_via_command_int(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    base = {"target_system": SYS, "target_component": 1, "frame": 0, "command":
            mc.MAV_CMD_GUIDED_CHANGE_SPEED, "current": 0, "autocontinue": 0,
            "param4": 0.0, "x": 0, "y": 0, "z": 0.0}
    rig.tell("COMMAND_INT", **base, param1=0.0, param2=25.0, param3=2.0)
    rig.tell("COMMAND_INT", **base, param1=1.0, param2=25.0, param3=2.0)
    ok, denied = rig.drain()
    assert ok["result"] == mc.MAV_RESULT_ACCEPTED and denied["result"] == mc.MAV_RESULT_DENIED
    assert rig.modes.update(0.0, nav_state(rig.world)).airspeed == 25.0


def test_attitude_target_only_for_us(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    fields = {**attitude_target_fields(0.3, 0), "target_system": SYS, "target_component": 1}
    rig.tell("SET_ATTITUDE_TARGET", **{**fields, "target_system": 42})
    assert not rig.modes.forced_roll_active  # still ArduPlane's own navigation
    assert rig.modes.update(0.0, nav_state(rig.world)).loitering
    rig.tell("SET_ATTITUDE_TARGET", **fields)
    assert rig.modes.update(0.0, nav_state(rig.world)).bank == pytest.approx(0.3, abs=1e-6)
    assert rig.drain() == []  # no ACK for a setpoint message


def test_parameter_protocol(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    rig.tell("PARAM_REQUEST_LIST", target_system=SYS, target_component=1)
    params = rig.drain()
    table = {p["param_id"]: p["param_value"] for p in params}
    assert {"ROLL_LIMIT_DEG", "AIRSPEED_MIN", "AIRSPEED_MAX", "AIRSPEED_CRUISE",
            "WP_LOITER_RAD"} <= set(table)
    assert table["ROLL_LIMIT_DEG"] == pytest.approx(35.0)
    assert table["AIRSPEED_MIN"] == 12 and table["AIRSPEED_MAX"] == 30
    assert [p["param_index"] for p in params] == list(range(len(params)))
    assert all(p["param_count"] == len(params) for p in params)

    rig.tell("PARAM_REQUEST_READ", target_system=SYS, target_component=1,
             param_id="AIRSPEED_MAX", param_index=-1)
    rig.tell("PARAM_REQUEST_READ", target_system=SYS, target_component=1,
             param_id="", param_index=0)
    by_name, by_index = rig.drain()
    assert by_name["param_id"] == "AIRSPEED_MAX" and by_index["param_index"] == 0

    rig.tell("PARAM_SET", target_system=SYS, target_component=1, param_id="ROLL_LIMIT_DEG",
             param_value=20.0, param_type=mc.MAV_PARAM_TYPE_REAL32)
    (echo,) = rig.drain()
    assert echo["param_id"] == "ROLL_LIMIT_DEG" and echo["param_value"] == 20.0
    assert rig.modes.limits.roll_limit == pytest.approx(math.radians(20))
    rig.tell("PARAM_SET", target_system=SYS, target_component=1, param_id="NO_SUCH_PARAM",
             param_value=1.0, param_type=mc.MAV_PARAM_TYPE_REAL32)
    assert rig.drain() == []


def test_fence_download_and_empty_mission(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    fence = {"target_system": SYS, "target_component": 1,
             "mission_type": mc.MAV_MISSION_TYPE_FENCE}
    rig.tell("MISSION_REQUEST_LIST", **fence)
    (count,) = rig.drain()
    assert count["count"] == 1 and count["mission_type"] == mc.MAV_MISSION_TYPE_FENCE
    rig.tell("MISSION_REQUEST_INT", **fence, seq=0)
    (item,) = rig.drain()
    assert item.name == "MISSION_ITEM_INT"
    assert item["command"] == mc.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
    assert item["param1"] == pytest.approx(80.0) and item["seq"] == 0
    zone = rig.world.zones[0]
    lat, lon, _ = scenario.origin.frame.to_geodetic(zone.north, zone.east)
    assert item["x"] == round(lat * 1e7) and item["y"] == round(lon * 1e7)
    rig.tell("MISSION_REQUEST_INT", **fence, seq=1)
    (nack,) = rig.drain()
    assert nack.name == "MISSION_ACK" and nack["type"] == mc.MAV_MISSION_INVALID_SEQUENCE
    rig.tell("MISSION_ACK", **fence, type=0)
    rig.tell("MISSION_REQUEST_LIST", target_system=SYS, target_component=1,
             mission_type=mc.MAV_MISSION_TYPE_MISSION)
    (count,) = rig.drain()
    assert count["count"] == 0


def test_moving_obstacles_are_not_fence_items(scenario: Scenario) -> None:
    data = scenario.model_dump()
    data["obstacles"].append({"north": 500, "east": 0, "r_nofly": 50, "r_danger": 90,
                              "vel_north": 1.0})
    rig = SimRig(Scenario.model_validate(data))
    assert len(rig.ep.fence_items()) == 1


def test_radar_and_sensor_are_separate_components(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    rig.ep.publish_radar(rig.world.radar_measurement())
    rig.ep.publish_zones(rig.world.zones)
    radar, zone = rig.drain()
    assert (radar.name, radar.src_system, radar.src_component) == (
        "RADAR_TARGET_MEASUREMENT", SYS, mc.RADAR_COMPONENT_ID)
    assert (zone.name, zone.src_system, zone.src_component) == (
        "NO_FLY_ZONE", SYS, mc.OBSTACLE_SENSOR_COMPONENT_ID)
    assert rig.sim.component_id == 1  # send_as restored the identity


# ---------------------------------------------------------------- the runner -------


class FakeCompanion:
    """Answers each GLOBAL_POSITION_INT with a stamped decision, like the companion."""

    def __init__(self, link: Link, bank: float = 0.2, skip: frozenset[int] = frozenset()) -> None:
        self.link = link
        self.bank = bank
        self.skip = skip  # time_boot_ms values to leave unanswered
        self.positions = 0
        self.frame = load_scenario("reference").origin.frame

    async def run(self) -> None:
        self.link.send("HEARTBEAT", type=mc.MAV_TYPE_ONBOARD_CONTROLLER,
                       autopilot=mc.MAV_AUTOPILOT_INVALID, base_mode=0, custom_mode=0,
                       system_status=mc.MAV_STATE_ACTIVE, mavlink_version=3)
        self.link.send("STATUSTEXT", severity=mc.MAV_SEVERITY_INFO, text="policy=fake")
        while True:
            msg = await self.link.recv()
            if msg.name != "GLOBAL_POSITION_INT":
                continue
            self.positions += 1
            ms = int(msg["time_boot_ms"])
            if ms in self.skip:
                continue
            self.link.send("NAMED_VALUE_FLOAT", time_boot_ms=ms, name="dec_time", value=0.01)
            self.link.send("FOLLOW_TARGET", timestamp=ms, est_capabilities=3,
                           lat=msg["lat"], lon=msg["lon"], alt=0.0, vel=[0, 0, 0],
                           acc=[0, 0, 0], attitude_q=[1, 0, 0, 0], rates=[0, 0, 0],
                           position_cov=[0, 0, 0], custom_state=0)
            self.link.send("COMMAND_INT", target_system=SYS, target_component=1, frame=0,
                           command=mc.MAV_CMD_GUIDED_CHANGE_SPEED, current=0,
                           autocontinue=0, param1=0.0, param2=22.0, param3=1.0, param4=0.0,
                           x=0, y=0, z=0.0)
            self.link.send("SET_ATTITUDE_TARGET", target_system=SYS, target_component=1,
                           **attitude_target_fields(self.bank, ms))


def short(scenario: Scenario, seconds: float) -> Scenario:
    return scenario.model_copy(update={"duration_s": seconds})


async def fly(scenario: Scenario, options: RunOptions, companion_kw: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], FakeCompanion]:
    bus = VirtualBus((SYS, 1), (SYS, mc.MAV_COMP_ID_ONBOARD_COMPUTER))
    fake = FakeCompanion(bus.b, **(companion_kw or {}))
    task = asyncio.create_task(fake.run())
    try:
        summary = await asyncio.wait_for(SimRunner(scenario, 3, bus.a, options).run(), 30)
    finally:
        task.cancel()
    return summary, fake


async def test_lockstep_applies_every_decision(scenario: Scenario, tmp_path: Path) -> None:
    out = tmp_path / "summary.json"
    summary, fake = await fly(short(scenario, 6), RunOptions(lockstep=True, summary_path=out))
    assert fake.positions == 6
    assert summary["decisions_applied"] == 6 and summary["decisions_missed"] == 0
    assert summary["estimates_received"] == 6 and summary["policy"] == "fake"
    assert summary["guided_timeouts"] == 0 and summary["sim_time_s"] == pytest.approx(6.0)
    assert summary["max_abs_bank_deg_applied"] == pytest.approx(math.degrees(0.2), abs=1e-4)
    assert summary["mean_decision_time_s"] == pytest.approx(0.01)
    # the fake "estimates" the UAV's own position: the error is the UAV-target distance
    assert summary["mean_distance_error_m"] > 100
    written = json.loads(out.read_text())
    for key in ("run", "seed", "mean_distance_error_m", "mean_decision_time_s",
                "danger_waypoints", "nofly_waypoints", "min_nofly_clearance_m", "policy",
                "decisions_applied", "decisions_missed", "decisions_released",
                "estimates_received",
                "commands_rejected", "guided_timeouts", "max_abs_bank_deg_applied",
                "sim_time_s", "wall_time_s"):
        assert key in written
    assert written["seed"] == 3


async def test_lockstep_counts_missed_decisions_and_timeout(scenario: Scenario) -> None:
    options = RunOptions(lockstep=True, decision_timeout=0.1)
    skip = frozenset({2000, 3000, 4000, 5000})
    summary, _ = await fly(short(scenario, 8), options, {"skip": skip})
    assert summary["decisions_missed"] == 4 and summary["decisions_applied"] == 4
    assert summary["guided_timeouts"] == 1  # last setpoint at 1 s, dropped at 4 s


async def test_lockstep_matches_turn_rate_of_model(scenario: Scenario) -> None:
    """Holding the bank for one period turns the course by g tan(phi) / v * T."""
    bus = VirtualBus((SYS, 1), (SYS, mc.MAV_COMP_ID_ONBOARD_COMPUTER))
    fake = FakeCompanion(bus.b, bank=0.3)
    runner = SimRunner(short(scenario, 1), 3, bus.a, RunOptions(lockstep=True))
    course0, speed = runner.world.uav.course, runner.world.uav.speed
    task = asyncio.create_task(fake.run())
    try:
        await asyncio.wait_for(runner.run(), 30)
    finally:
        task.cancel()
    # speed ramps 20 -> 21 m/s over the second (change-speed rate 1 m/s^2)
    assert runner.world.uav.speed == pytest.approx(min(22.0, speed + 1.0), abs=1e-6)
    turned = runner.world.uav.course - course0
    v_mean = speed + 0.5
    assert turned == pytest.approx(9.80665 * math.tan(0.3) / v_mean, rel=2e-3)


async def test_realtime_with_speedup(scenario: Scenario) -> None:
    summary, fake = await fly(short(scenario, 5), RunOptions(speedup=10.0))
    assert summary["sim_time_s"] == pytest.approx(5.0)
    # Paced, not free-running: 5 s at x10 is 0.5 s of wall time (a loose upper bound:
    # a loaded CI machine must not fail this).
    assert 0.4 <= summary["wall_time_s"] < 20.0
    assert fake.positions >= 15  # 4 Hz default stream
    assert summary["decisions_applied"] >= 1 and summary["decisions_missed"] == 0
    # Real time does not wait for the companion: a loaded machine may answer fewer.
    assert 1 <= summary["estimates_received"] <= fake.positions
    assert summary["policy"] == "fake"


async def test_stale_setpoints_are_dropped(scenario: Scenario) -> None:
    bus = VirtualBus((SYS, 1), GCS)
    runner = SimRunner(short(scenario, 1), 0, bus.a, RunOptions())
    for ms, bank in ((2000, 0.2), (1000, -0.2)):
        runner._on_attitude_target(Message(
            "SET_ATTITUDE_TARGET",
            {"target_system": SYS, "target_component": 1, **attitude_target_fields(bank, ms)},
        ))
    assert runner.modes.rejected["attitude_stale"] == 1
    assert runner.modes.update(0.0, nav_state(runner.world)).bank == pytest.approx(0.2, abs=1e-6)


async def test_lockstep_over_signed_udp(scenario: Scenario, tmp_path: Path) -> None:
    """The whole lockstep loop on 127.0.0.1 with MAVLink 2 signing required both ways."""
    from companion.mavlink.signing import SigningConfig
    from companion.mavlink.transports import MavlinkLink, open_link
    from sim_autopilot.runs.runner import run_sim

    signing = SigningConfig(bytes(range(32)), require=True)
    companion = await open_link("udpin:127.0.0.1:0", SYS, mc.MAV_COMP_ID_ONBOARD_COMPUTER,
                                signing=signing)
    assert isinstance(companion, MavlinkLink)
    port = companion.local_address[1]  # type: ignore[attr-defined]
    fake = FakeCompanion(companion)
    scn = tmp_path / "short.yaml"
    scn.write_text(yaml.safe_dump(short(scenario, 4).model_dump()))

    async def companion_side() -> None:
        await companion.recv()  # wait for the sim's heartbeat: then the peer is known
        await fake.run()

    task = asyncio.create_task(companion_side())
    try:
        summary = await asyncio.wait_for(
            run_sim(scn, 5, f"udpout:127.0.0.1:{port}",
                    RunOptions(lockstep=True, connect_timeout=10), signing=signing,
                    tlog_path=tmp_path / "sim.tlog"),
            30,
        )
    finally:
        task.cancel()
        await companion.close()
    assert summary["decisions_applied"] == 4 and summary["decisions_missed"] == 0
    assert summary["estimates_received"] == 4 and summary["policy"] == "fake"
    assert not summary["link_rejected"]
    assert (tmp_path / "sim.tlog").stat().st_size > 0
