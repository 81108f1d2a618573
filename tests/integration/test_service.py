"""The companion service through an in-process VirtualBus (no sockets).

A fake autopilot on the other end of the bus sends HEARTBEAT, GLOBAL_POSITION_INT,
radar and zones as the sim would; the tests check what the service answers.
"""

from __future__ import annotations

import asyncio
import io
import itertools
import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from companion.decision_log import DecisionLog, DecisionRecord, read_decisions
from companion.mavlink import constants as mc
from companion.mavlink import messages as wire
from companion.mavlink.messages import quaternion_bank
from companion.mavlink.transports import VirtualBus
from companion.service import mavlink_service
from companion.status import StatusLine, format_status
from companion.testing.fake_autopilot import attitude, fly, named, statustext
from companion.testing.harness import on_bus as running
from companion.testing.site import ALT, FRAME
from companion.testing.site import field_config as make_config
from companion.testing.wire_frames import templates
from companion.types import Control, Decision, UAVState, Zone

pytestmark = pytest.mark.timeout(60)
UAV0 = UAVState(-200.0, -100.0, 20.0, math.pi / 2)


# -- identity, streams, the decision outputs ------------------------------------------


async def test_guided_armed_decision_outputs() -> None:
    cfg = make_config()
    async with running(cfg) as (service, ap):
        hb = await ap.expect(named("HEARTBEAT"))
        assert (hb["type"], hb["autopilot"]) == (mc.MAV_TYPE_ONBOARD_CONTROLLER,
                                                 mc.MAV_AUTOPILOT_INVALID)
        assert (hb.src_system, hb.src_component) == (1, 191)
        ap.heartbeat()
        await ap.expect(statustext("policy=hierarchical"))
        ap.step(0, UAV0)
        att = await ap.expect(attitude(0))
        msgs = ap.received
        names = [m.name for m in msgs]
        # Streams requested on connect.
        intervals = {int(m["param1"]) for m in msgs if m.name == "COMMAND_LONG"
                     and m["command"] == mc.MAV_CMD_SET_MESSAGE_INTERVAL}
        assert {33, 30, 74, 168, 0} <= intervals
        # The decision: estimate and values first, then speed, then the attitude target.
        ft = next(m for m in msgs if m.name == "FOLLOW_TARGET")
        assert ft["timestamp"] == 0
        nvf = {m["name"]: m["value"] for m in msgs if m.name == "NAMED_VALUE_FLOAT"}
        assert set(nvf) == {"dec_time", "info_gain"} and nvf["dec_time"] >= 0.0
        speed = next(m for m in msgs if m.name == "COMMAND_INT")
        assert names.index("COMMAND_INT") < names.index("SET_ATTITUDE_TARGET")
        assert speed["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED
        assert speed["param1"] == mc.SPEED_TYPE_AIRSPEED
        rec = service.last_record
        assert rec is not None and rec.commanded and rec.mode == "TRACK"
        lim = cfg.vehicle
        expect_v = min(max(UAV0.speed + rec.control.accel * 1.0, lim.speed_min), lim.speed_max)
        assert speed["param2"] == pytest.approx(expect_v, abs=0.02)  # no wind: air = ground
        assert speed["param3"] == pytest.approx(abs(rec.control.accel), abs=1e-5)
        assert att["type_mask"] == 0xC6
        assert (att["target_system"], att["target_component"]) == (1, 1)
        assert att["thrust"] == 0.0 and att["body_roll_rate"] == 0.0
        assert quaternion_bank(att["q"]) == pytest.approx(rec.control.bank, abs=1e-6)
        await ap.expect(statustext("TRACK"))
        # A position between instants decides nothing; the one reaching 1 s does.
        ap.position(500, fly(UAV0, 0.5))
        ap.step(1000, fly(UAV0, 1.0))
        await ap.expect(attitude(1000))
        assert service.stats.decisions == 2
        assert not [m for m in ap.received if m.name == "SET_ATTITUDE_TARGET"
                    and m["time_boot_ms"] == 500]


async def test_messages_before_the_first_heartbeat_are_not_lost() -> None:
    """The lockstep sim may publish step 0 before its first heartbeat arrives."""
    async with running(make_config()) as (service, ap):
        ap.step(0, UAV0)
        await asyncio.sleep(0.05)
        ap.heartbeat()
        await ap.expect(attitude(0))
        assert service.stats.radar_fused == 1


@pytest.mark.parametrize(("armed", "mode", "reason"), [
    (True, mc.PLANE_MODE_LOITER, "not GUIDED"),
    (False, mc.PLANE_MODE_GUIDED, "not armed"),
])
async def test_nothing_commanded_unless_guided_and_armed(armed: bool, mode: int,
                                                         reason: str) -> None:
    async with running(make_config()) as (service, ap):
        ap.heartbeat(armed=armed, mode=mode)
        for k in range(3):
            ap.step(k * 1000, fly(UAV0, k))
            await ap.expect(named("FOLLOW_TARGET", timestamp=k * 1000))
        await ap.expect(statustext(f"IDLE: {reason}"))
        await ap.drain(0.3)
        assert not [m for m in ap.received if m.name in ("SET_ATTITUDE_TARGET", "COMMAND_INT")]
        assert service.stats.decisions == 3 and service.stats.commands == 0
        # Switching to GUIDED and arming starts the commanding.
        ap.heartbeat()
        ap.step(3000, fly(UAV0, 3))
        await ap.expect(attitude(3000))


async def test_controls_are_clamped_to_the_limits() -> None:
    cfg = make_config(**{"vehicle.bank_max_deg": 20.0, "vehicle.accel_max": 1.0})
    async with running(cfg) as (service, ap):
        wild = Decision(Control(50.0, 3.0), "TRACK", 0.0, np.zeros((2, cfg.guidance.horizon)))
        service.step.core.decide = lambda t, uav, zones: wild  # type: ignore[method-assign]
        ap.heartbeat()
        ap.step(0, UAV0)
        att = await ap.expect(attitude(0))
        speed = next(m for m in ap.received if m.name == "COMMAND_INT")
        assert quaternion_bank(att["q"]) == pytest.approx(math.radians(20.0), abs=1e-6)
        assert speed["param2"] == pytest.approx(UAV0.speed + 1.0, abs=1e-4)
        assert speed["param3"] == pytest.approx(1.0)


async def test_bank_never_beyond_limits_over_a_run() -> None:
    cfg = make_config(**{"vehicle.bank_max_deg": 25.0})
    async with running(cfg) as (_, ap):
        ap.heartbeat()
        uav = UAVState(50.0, 0.0, 20.0, 0.0)  # flying away from the target: hard turns
        for k in range(6):
            ap.step(k * 1000, uav)
            att = await ap.expect(attitude(k * 1000))
            assert abs(quaternion_bank(att["q"])) <= math.radians(25.0) + 1e-6
            uav = fly(uav, 1.0)


async def test_bad_input_is_counted_not_fatal() -> None:
    async with running(make_config()) as (service, ap):
        ap.heartbeat()
        ap.radar(0, UAV0, flags=0)
        ap.radar(0, UAV0, range=math.nan)
        ap.radar(0, UAV0, range=-5.0)
        ap.link.send_as(mc.RADAR_COMPONENT_ID, "RADAR_TARGET_MEASUREMENT", flags=1)  # no fields
        ap.link.send("GLOBAL_POSITION_INT", time_boot_ms=0, lat=10**10, lon=0, alt=0, vx=0,
                     vy=0, hdg=0)
        ap.link.send_as(mc.OBSTACLE_SENSOR_COMPONENT_ID, "NO_FLY_ZONE",
                        **{**wire.no_fly_zone(Zone(1, 0, 0, 80, 150), FRAME, 0.0),
                           "radius_nofly": 500.0})
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        rej = service.stats.rejected
        assert rej["radar_invalid_flag"] == 1
        assert rej["radar_not_finite"] == 1
        assert rej["radar_bad_range"] == 1
        assert rej["radar_target_measurement_malformed"] == 1
        assert rej["position_out_of_range"] == 1
        assert rej["zone_bad_radii"] == 1
        assert service.stats.radar_fused == 1


async def test_other_systems_are_rejected_and_counted() -> None:
    async with running(make_config()) as (service, ap):
        ap.heartbeat()
        await ap.expect(statustext("policy="))
        ap.link.system_id = 7  # another vehicle on the same link
        ap.step(0, UAV0)
        ap.heartbeat()
        ap.link.system_id = 1
        await ap.drain(0.2)
        assert service.stats.rejected["foreign_system"] == 3
        assert service.stats.decisions == 0


# -- modes and safety -----------------------------------------------------------------


async def test_mode_changes_are_announced() -> None:
    async with running(make_config()) as (_, ap):
        ap.heartbeat()
        ap.step(0, UAV0, radar=False)
        await ap.expect(statustext("COAST: no track yet"))
        ap.step(1000, fly(UAV0, 1))
        await ap.expect(statustext("TRACK"))
        texts = [m["text"] for m in ap.received if m.name == "STATUSTEXT"]
        assert texts.count("TRACK") == 1


async def test_lost_target_flies_wings_level() -> None:
    cfg = make_config(**{"tracker.stale_after_s": 1.0, "tracker.lost_after_s": 2.0,
                         "fallback.reposition": False})  # the old fallback
    async with running(cfg) as (service, ap):
        ap.heartbeat()
        uav = UAV0
        ap.step(0, uav)
        await ap.expect(attitude(0))
        for k in range(1, 4):
            uav = fly(uav, 1.0)
            ap.step(k * 1000, uav, radar=False)
            await ap.expect(attitude(k * 1000))
        texts = [m["text"] for m in ap.received if m.name == "STATUSTEXT"]
        assert "COAST: radar stale" in texts
        assert "IDLE: target lost, wings level" in texts
        last = [m for m in ap.received if m.name == "SET_ATTITUDE_TARGET"][-1]
        assert quaternion_bank(last["q"]) == 0.0
        speed = [m for m in ap.received if m.name == "COMMAND_INT"][-1]
        assert speed["param2"] == pytest.approx(uav.speed, abs=0.02)
        assert service.mode == "IDLE"


async def test_bank_resent_between_decisions_then_released() -> None:
    cfg = make_config(**{"setpoints.bank_resend_hz": 10.0, "setpoints.max_hold_s": 0.3})
    async with running(cfg) as (_, ap):
        ap.heartbeat()
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        t0 = asyncio.get_running_loop().time()
        window = await ap.drain_timed(0.6)
        resends = [(t, m) for t, m in window if m.name == "SET_ATTITUDE_TARGET"]
        assert len(resends) >= 3  # >= 5 Hz over 0.6 s
        assert all(m["time_boot_ms"] == 0 for _, m in resends)
        times = [t0, *(t for t, _ in resends)]
        assert max(b - a for a, b in itertools.pairwise(times)) < 0.2  # every gap
        # Without a new decision the re-sends stop after T + max_hold_s (1.3 s).
        await ap.drain(1.0)
        late = await ap.drain(0.4)
        assert not [m for m in late if m.name == "SET_ATTITUDE_TARGET"]


async def test_link_loss_stops_commanding_and_recovers() -> None:
    cfg = make_config(**{"mavlink.link_timeout_s": 0.4})
    async with running(cfg) as (service, ap):
        ap.heartbeat()
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        await ap.drain(0.8)  # no heartbeat: the link is declared lost
        assert service.stats.link_losses == 1
        quiet = await ap.drain(0.3)
        assert not [m for m in quiet if m.name == "SET_ATTITUDE_TARGET"]
        ap.step(1000, fly(UAV0, 1))  # positions without heartbeat: no command
        await ap.expect(named("FOLLOW_TARGET", timestamp=1000))
        await ap.drain(0.1)
        assert not [m for m in ap.received if m.name == "SET_ATTITUDE_TARGET"
                    and m["time_boot_ms"] == 1000]
        ap.heartbeat()
        await ap.expect(statustext("link restored"))
        await ap.drain(0.1)
        texts = [m["text"] for m in ap.received if m.name == "STATUSTEXT"]
        assert texts.count("policy=hierarchical") == 3  # at start, on connect, on restore
        ap.step(2000, fly(UAV0, 2))
        await ap.expect(attitude(2000))


# -- obstacles ----------------------------------------------------------------------


async def test_zones_kept_dropped_and_predicted_once_unseen() -> None:
    cfg = make_config(**{"obstacles.zone_timeout_s": 2.5})
    async with running(cfg) as (service, ap):
        ap.heartbeat()
        ap.zone(0, Zone(3, 100.0, 200.0, 80.0, 150.0))
        ap.zone(0, Zone(4, -300.0, 200.0, 50.0, 90.0))
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        rec = service.last_record
        assert rec is not None and sorted(z.zone_id for z in rec.zones) == [3, 4]
        z3 = next(z for z in rec.zones if z.zone_id == 3)
        assert (z3.north, z3.east) == (pytest.approx(100.0, abs=0.05),
                                       pytest.approx(200.0, abs=0.05))
        ap.zone(1000, Zone(4, -300.0, 200.0, 50.0, 90.0), active=False)
        ap.step(1000, fly(UAV0, 1))
        await ap.expect(attitude(1000))
        assert [z.zone_id for z in service.last_record.zones] == [3]  # type: ignore[union-attr]
        for k in (2, 3, 4):
            ap.step(k * 1000, fly(UAV0, k))
            await ap.expect(attitude(k * 1000))
        (z3,) = service.last_record.zones  # type: ignore[union-attr]
        growth = cfg.obstacles.unseen_growth_mps * 4.0  # unseen 2.5 s after its report at 0
        assert (z3.zone_id, z3.r_nofly, z3.r_danger) == (
            3, pytest.approx(80.0 + growth), pytest.approx(150.0 + growth))


async def test_adsb_traffic_becomes_a_moving_zone() -> None:
    cfg = make_config(**{"obstacles.adsb_protection_radius_m": 100.0,
                         "obstacles.adsb_danger_radius_m": 250.0})
    async with running(cfg) as (service, ap):
        ap.heartbeat()
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        adsb = templates()["ADSB_VEHICLE"][1]  # 300 m north, 40 m/s east
        ap.send("ADSB_VEHICLE", adsb)
        ap.send("ADSB_VEHICLE", {**adsb, "ICAO_address": 1, "lat": 0, "lon": 0, "flags": 0})
        ap.step(1000, fly(UAV0, 1))
        await ap.expect(attitude(1000))
        (zone,) = service.last_record.zones  # type: ignore[union-attr]
        assert (zone.r_nofly, zone.r_danger) == (100.0, 250.0)
        assert zone.vel_east == pytest.approx(40.0, abs=1e-6)
        assert zone.vel_north == pytest.approx(0.0, abs=1e-6)
        assert zone.north == pytest.approx(300.0, abs=0.05)
        assert service.stats.rejected["adsb_no_coords"] == 1


async def test_fence_exclusion_circles_downloaded_as_static_zones() -> None:
    cfg = make_config(**{"obstacles.fence_danger_buffer_m": 40.0})
    lat, lon, _ = FRAME.to_geodetic(500.0, -250.0)
    items = [
        {"command": mc.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, "param1": 120.0,
         "x": round(lat * 1e7), "y": round(lon * 1e7)},
        {"command": mc.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, "param1": 5000.0, "x": 0, "y": 0},
    ]
    async with running(cfg) as (service, ap):
        ap.heartbeat()
        req, *asks, ack = await ap.serve_fence(items)
        assert req["mission_type"] == mc.MAV_MISSION_TYPE_FENCE
        assert [(a["seq"], a["mission_type"]) for a in asks] == [(0, 1), (1, 1)]
        assert ack["type"] == mc.MAV_MISSION_ACCEPTED and ack["mission_type"] == 1
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        (zone,) = service.last_record.zones  # type: ignore[union-attr]
        assert (zone.r_nofly, zone.r_danger) == (120.0, 160.0)
        assert (zone.north, zone.east) == (pytest.approx(500.0, abs=0.05),
                                           pytest.approx(-250.0, abs=0.05))


async def test_fence_request_retried_when_unanswered() -> None:
    async with running(make_config()) as (_, ap):
        ap.heartbeat()
        await ap.expect(named("MISSION_REQUEST_LIST"))
        await ap.expect(named("MISSION_REQUEST_LIST"), timeout=2.5)


# -- sinks: decision log and status -------------------------------------------------


async def test_decision_log_written_every_cycle(tmp_path: Path) -> None:
    dlog = DecisionLog(tmp_path / "logs")
    assert dlog.run_dir is not None and dlog.run_dir.parent == tmp_path / "logs"
    async with running(make_config(), sinks=(dlog,)) as (_, ap):
        ap.heartbeat()
        ap.zone(0, Zone(3, 100.0, 200.0, 80.0, 150.0))
        ap.step(0, UAV0)
        await ap.expect(attitude(0))
        assert dlog.decisions_path is not None
        rows = read_decisions(dlog.decisions_path)  # flushed: readable while running
        assert len(rows) == 1
    dlog.close()
    row = rows[0]
    assert row["time"] == 0.0 and row["mode"] == "TRACK" and row["commanded"] is True
    assert len(row["target"]["mean"]) == 4 and len(row["target"]["cov"]) == 4
    assert row["obstacles"][0]["id"] == 3
    assert set(row) >= {"uav", "control", "objective", "info_gain", "decision_time_s"}
    json.dumps(row, allow_nan=False)


def test_unwritable_log_dir_warns_once_and_carries_on(tmp_path: Path,
                                                      caplog: pytest.LogCaptureFixture) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with caplog.at_level(logging.WARNING):
        dlog = DecisionLog(blocker / "logs")
        dlog(_record())
        dlog(_record())
    assert dlog.run_dir is None and dlog.tlog_path is None
    assert len([r for r in caplog.records if r.levelno == logging.WARNING]) == 1


def _record(mode: str = "TRACK") -> DecisionRecord:
    return DecisionRecord(time=1.0, mode=mode, policy_mode=mode, commanded=True, uav=UAV0,
                          altitude_m=ALT, estimate=None, zones=(), control=Control(0.5, 0.1),
                          airspeed_cmd=20.5, objective=math.nan, info_gain=1.0,
                          decision_time_s=0.012)


def test_status_line_in_place_on_a_tty() -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    out = Tty()
    status = StatusLine(out)
    status(_record())
    status(_record("AVOID"))
    status.close()
    text = out.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and "AVOID" in text
    assert "phi=" in format_status(_record()) and "dec= 12.0ms" in format_status(_record())


def test_status_logs_periodically_without_a_tty(caplog: pytest.LogCaptureFixture) -> None:
    out = io.StringIO()
    status = StatusLine(out, interval_s=3600.0)
    with caplog.at_level(logging.INFO, logger="companion.status"):
        for _ in range(5):
            status(_record())
    assert out.getvalue() == ""
    assert len(caplog.records) == 1


async def test_stop_is_prompt() -> None:
    bus = VirtualBus((1, 191), (1, 1))
    service = mavlink_service(make_config(), bus.a)
    task = asyncio.create_task(service.run())
    await asyncio.sleep(0.05)
    service.stop()
    await asyncio.wait_for(task, 1.0)
