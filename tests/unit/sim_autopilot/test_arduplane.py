"""The sim autopilot's MAVLink answers as ArduPlane gives them: streams, parameters,
DO_REPOSITION, the fence's reports, the navigation reports (over a VirtualBus)."""

from __future__ import annotations

import pytest

from companion.mavlink import constants as mc
from companion.mavlink.message import Message
from sim_autopilot.testing.sim_rig import SimRig
from sim_autopilot.world.airframe import GuidedAirframe, nav_state
from sim_autopilot.world.scenario import Scenario, load_scenario

SYS = 1


@pytest.fixture
def scenario() -> Scenario:
    return load_scenario("reference")




def command(rig: SimRig, cmd: int, *params: float) -> None:
    rig.command(cmd, *params)


def names(msgs: list[Message]) -> list[str]:
    return [m.name for m in msgs]


def with_params(scenario: Scenario, **params: float) -> Scenario:
    """The scenario with ``autopilot_params`` replaced (validated as a file would be)."""
    data = scenario.model_dump()
    data["autopilot_params"] = params
    return Scenario.model_validate(data)


def statustexts(msgs: list[Message]) -> list[str]:
    return [m["text"] for m in msgs if m.name == "STATUSTEXT"]


def command_int(rig: SimRig, cmd: int, frame: int, *params: float, x: int = 0, y: int = 0,
                z: float = 0.0) -> None:
    p = [*params, *[0.0] * (4 - len(params))]
    rig.tell("COMMAND_INT", target_system=SYS, target_component=1, frame=frame, command=cmd,
             current=0, autocontinue=0, **{f"param{i + 1}": float(v) for i, v in enumerate(p)},
             x=x, y=y, z=z)


def test_message_intervals_as_arduplane_maps_them(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_HEARTBEAT, 500_000)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_WIND, 200_000)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, 27, 200_000)  # RAW_IMU: mapped, no sensor
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, 253, 200_000)  # STATUSTEXT: no stream
    msgs = rig.drain()
    acks = [m["result"] for m in msgs if m.name == "COMMAND_ACK"]
    assert acks == [mc.MAV_RESULT_ACCEPTED] * 3 + [mc.MAV_RESULT_FAILED]
    assert statustexts(msgs) == ["No ap_message for mavlink id (253)"]
    text = next(m for m in msgs if m.name == "STATUSTEXT")
    assert text["severity"] == mc.MAV_SEVERITY_INFO
    streamed = rig.run_streams(1.0)
    winds = [m for m in streamed if m.name == "WIND"]
    assert len(winds) == 5 and names(streamed).count("HEARTBEAT") == 2
    assert winds[0]["speed"] == 0.0 and winds[0]["speed_z"] == 0.0  # the world has no wind


def test_get_and_request_message_of_unmapped_ids(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    command(rig, mc.MAV_CMD_GET_MESSAGE_INTERVAL, 9999)
    command(rig, mc.MAV_CMD_GET_MESSAGE_INTERVAL, mc.MSG_ID_WIND)
    command(rig, mc.MAV_CMD_REQUEST_MESSAGE, 9999)
    command(rig, mc.MAV_CMD_REQUEST_MESSAGE, mc.MSG_ID_WIND)
    msgs = rig.drain()
    intervals = [m["interval_us"] for m in msgs if m.name == "MESSAGE_INTERVAL"]
    assert intervals == [0, -1]  # 0 = not available, -1 = not streamed
    acks = [m["result"] for m in msgs if m.name == "COMMAND_ACK"]
    assert acks == [mc.MAV_RESULT_ACCEPTED, mc.MAV_RESULT_ACCEPTED, mc.MAV_RESULT_FAILED,
                    mc.MAV_RESULT_ACCEPTED]
    assert "WIND" in names(msgs)


def test_parameters_have_arduplane_names_defaults_and_types(scenario: Scenario) -> None:
    rig = SimRig(with_params(scenario))  # no overrides: ArduPlane's defaults
    rig.tell("PARAM_REQUEST_LIST", target_system=SYS, target_component=1)
    params = {p["param_id"]: p for p in rig.drain()}
    for name, value in {"AIRSPEED_MIN": 9, "AIRSPEED_MAX": 22, "AIRSPEED_CRUISE": 12,
                        "ROLL_LIMIT_DEG": 45, "STALL_PREVENTION": 1, "WP_LOITER_RAD": 60,
                        "FENCE_ENABLE": 0, "FENCE_ACTION": 1, "FENCE_RADIUS": 300,
                        "FENCE_ALT_MAX": 100, "FENCE_TYPE": 4, "Q_ENABLE": 0,
                        "SYSID_THISMAV": SYS}.items():
        assert params[name]["param_value"] == value, name
    assert params["AIRSPEED_MAX"]["param_type"] == 4  # AP_Int16 -> MAV_PARAM_TYPE_INT16
    assert params["ROLL_LIMIT_DEG"]["param_type"] == mc.MAV_PARAM_TYPE_REAL32
    assert "Q_GUIDED_MODE" not in params  # the Q_ group is hidden while Q_ENABLE is 0
    assert not {"ARSPD_FBW_MIN", "ARSPD_FBW_MAX", "LIM_ROLL_CD"} & set(params)
    for old in ("ARSPD_FBW_MIN", "ARSPD_FBW_MAX"):  # a firmware of today has no such names
        rig.tell("PARAM_REQUEST_READ", target_system=SYS, target_component=1,
                 param_id=old, param_index=-1)
        rig.tell("PARAM_SET", target_system=SYS, target_component=1, param_id=old,
                 param_value=30.0, param_type=mc.MAV_PARAM_TYPE_REAL32)
    assert rig.drain() == []
    # ArduPlane's AIRSPEED_MAX (22) refuses the paper's 25 m/s
    command(rig, mc.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 25.0, 1.0)
    (ack,) = rig.drain()
    assert ack["result"] == mc.MAV_RESULT_FAILED


def test_scenario_overrides_are_served_and_enforced(scenario: Scenario) -> None:
    rig = SimRig(with_params(scenario, AIRSPEED_MAX=25, Q_ENABLE=1, Q_GUIDED_MODE=1))
    rig.tell("PARAM_REQUEST_READ", target_system=SYS, target_component=1,
             param_id="AIRSPEED_MAX", param_index=-1)
    rig.tell("PARAM_REQUEST_READ", target_system=SYS, target_component=1,
             param_id="Q_GUIDED_MODE", param_index=-1)
    amax, qgm = rig.drain()
    assert amax["param_value"] == 25 and qgm["param_value"] == 1
    command(rig, mc.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 27.0, 1.0)
    rig.tell("PARAM_SET", target_system=SYS, target_component=1, param_id="AIRSPEED_MAX",
             param_value=28.0, param_type=4)
    command(rig, mc.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 27.0, 1.0)
    failed, echo, accepted = rig.drain()
    assert failed["result"] == mc.MAV_RESULT_FAILED and echo["param_value"] == 28
    assert accepted["result"] == mc.MAV_RESULT_ACCEPTED


def test_guided_change_speed_unsupported_without_the_slew_build(scenario: Scenario) -> None:
    rig = SimRig(with_params(scenario, SIM_GUIDED_SLEW=0))
    command(rig, mc.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 20.0, 1.0)
    command(rig, mc.MAV_CMD_DO_CHANGE_SPEED, 0, 20.0, -1.0)
    msgs = rig.drain()
    unsupported, accepted = (m for m in msgs if m.name == "COMMAND_ACK")
    assert unsupported["result"] == mc.MAV_RESULT_UNSUPPORTED
    assert accepted["result"] == mc.MAV_RESULT_ACCEPTED
    assert statustexts(msgs) == ["Set airspeed 20 m/s"]  # Plane::do_change_speed()


def test_do_reposition_over_command_int_and_command_long(scenario: Scenario) -> None:
    from companion.mavlink.messages import do_reposition_fields

    rig = SimRig(scenario)
    frame = scenario.origin.frame
    f = do_reposition_fields(frame, 300.0, -200.0, frame.alt_m + 150.0, radius=80.0)
    command_int(rig, mc.MAV_CMD_DO_REPOSITION, f["frame"], f["param1"], f["param2"],
                f["param3"], f["param4"], x=f["x"], y=f["y"], z=f["z"])
    (ack,) = rig.drain()
    assert ack["command"] == mc.MAV_CMD_DO_REPOSITION and ack["result"] == 0
    wp = rig.modes.waypoint
    assert wp is not None and wp.north == pytest.approx(300.0, abs=0.05)
    assert wp.altitude == pytest.approx(150.0, abs=1e-3)
    lat, lon, _ = frame.to_geodetic(-500.0, 100.0)
    command(rig, mc.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, lat, lon, frame.alt_m + 100.0)
    (ack,) = rig.drain()
    assert ack["result"] == 0 and rig.modes.waypoint is not None
    assert rig.modes.waypoint.north == pytest.approx(-500.0, abs=2.0)  # float32 lat/lon


def fenced_rig(scenario: Scenario, **params: float) -> SimRig:
    """The UAV starts 50 m inside the reference obstacle's no-fly circle, fence enabled."""
    data = scenario.model_dump()
    data["randomize"] = {"uav_position_std_m": 0.0, "obstacle_position_std_m": 0.0}
    data["uav"].update(north=0.0, east=1150.0)
    data["autopilot_params"] = {**data["autopilot_params"], "FENCE_ENABLE": 1, **params}
    return SimRig(Scenario.model_validate(data))


def test_do_reposition_refused_inside_an_exclusion_circle(scenario: Scenario) -> None:
    from companion.mavlink.messages import do_reposition_fields

    rig = fenced_rig(scenario)
    frame = scenario.origin.frame
    for east, result in ((1210.0, mc.MAV_RESULT_FAILED), (600.0, mc.MAV_RESULT_ACCEPTED)):
        f = do_reposition_fields(frame, 0.0, east, frame.alt_m + 120.0)
        command_int(rig, mc.MAV_CMD_DO_REPOSITION, f["frame"], f["param1"], 0, 0, 0,
                    x=f["x"], y=f["y"], z=f["z"])
        ack = next(m for m in rig.drain() if m.name == "COMMAND_ACK")
        assert ack["result"] == result, east


def test_fence_breach_action_guided_fence_status_and_heartbeat(scenario: Scenario) -> None:
    """FENCE_ACTION 6 (GUIDED): in LOITER inside an exclusion circle the vehicle switches
    to GUIDED towards home; FENCE_STATUS reports the breach (pushed at once, and streamed
    on request), SYS_STATUS flags the geofence, the heartbeat says GUIDED. Its
    system_status stays ACTIVE: ArduPlane's any_failsafe_triggered() has no fence in it."""
    rig = fenced_rig(scenario, FENCE_ACTION=6)
    command(rig, mc.MAV_CMD_DO_SET_MODE, 1, mc.PLANE_MODE_LOITER)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_FENCE_STATUS, 500_000)
    rig.drain()
    GuidedAirframe(rig.world, rig.modes).advance_to(0.3)
    rig.ep.poll_streams()
    rig.ep.send_heartbeat()
    msgs = rig.drain()
    assert "Polygon fence breached" in statustexts(msgs)
    status = next(m for m in msgs if m.name == "FENCE_STATUS")
    assert status["breach_status"] == 1 and status["breach_count"] == 1
    assert status["breach_type"] == 3  # FENCE_BREACH_BOUNDARY
    sys_status = next(m for m in msgs if m.name == "SYS_STATUS")
    assert sys_status["onboard_control_sensors_present"] & mc.MAV_SYS_STATUS_GEOFENCE
    assert not sys_status["onboard_control_sensors_health"] & mc.MAV_SYS_STATUS_GEOFENCE
    hb = next(m for m in msgs if m.name == "HEARTBEAT")
    assert hb["custom_mode"] == mc.PLANE_MODE_GUIDED
    assert hb["system_status"] == mc.MAV_STATE_ACTIVE
    wp = rig.modes.waypoint
    assert wp is not None and (wp.north, wp.east) == (0.0, 0.0)  # home: no return point
    assert names(rig.run_streams(1.0)).count("FENCE_STATUS") == 1  # every 0.5 s


def test_no_fence_status_while_the_fence_is_disabled(scenario: Scenario) -> None:
    rig = SimRig(scenario)
    command(rig, mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_FENCE_STATUS, 200_000)
    rig.drain()
    assert "FENCE_STATUS" not in names(rig.run_streams(1.0))


def test_nav_controller_output_and_position_target_report_the_demands(
        scenario: Scenario) -> None:
    rig = SimRig(scenario)
    rig.modes.update(0.0, nav_state(rig.world))
    command_int(rig, 43001, mc.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 2.0, z=150.0)
    (ack,) = rig.drain()
    assert ack["result"] == mc.MAV_RESULT_ACCEPTED
    rig.ep.send_message(62)
    rig.ep.send_message(87)
    nav, target = rig.drain()
    assert nav["alt_error"] == pytest.approx(30.0)  # 150 demanded, flying at 120
    assert nav["wp_dist"] == 0
    start = rig.world.uav
    lat, lon, alt = scenario.origin.frame.to_geodetic(start.north, start.east, -120.0)
    assert target["lat_int"] == round(lat * 1e7) and target["lon_int"] == round(lon * 1e7)
    assert target["alt"] == pytest.approx(alt)
