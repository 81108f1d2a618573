"""The target's GPS beacon on the MAVLink vehicle port (companion/mavlink/beacon.py and
its hook in companion/mavlink/vehicle.py): decoding, routing, and that the beacon can
never stand in for the autopilot."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from companion.config import FieldConfig
from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.beacon import beacon_report
from companion.mavlink.identity import IdentityBook
from companion.mavlink.message import Message
from companion.mavlink.messages import follow_target_fields, global_position_int
from companion.mavlink.vehicle import MavlinkVehicle
from companion.stats import ServiceStats
from companion.testing.memory_link import MemoryLink
from companion.types import TargetEstimate, UAVState
from companion.vehicle.fixes import PositionFix
from companion.vehicle.radar import RadarFix

ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}
FRAME = LocalFrame(ORIGIN["lat_deg"], ORIGIN["lon_deg"], ORIGIN["alt_m"])
BEACON = 42
BOOT_OFFSET_MS = 3_600_250  # the beacon's clock is this far ahead of the autopilot's


def heartbeat(sysid: int = 1) -> Message:
    return Message("HEARTBEAT", {"type": mc.MAV_TYPE_FIXED_WING,
                                 "autopilot": mc.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                 "base_mode": 0x81, "custom_mode": mc.PLANE_MODE_GUIDED,
                                 "system_status": 4, "mavlink_version": 3},
                   src_system=sysid, src_component=1)


def position(north: float, east: float, t_ms: int, sysid: int = 1, comp: int = 1) -> Message:
    fields = global_position_int(UAVState(north, east, 15.0, 1.5), FRAME, t_ms, 0.0)
    return Message("GLOBAL_POSITION_INT", fields, src_system=sysid, src_component=comp)


class Rig:
    """A vehicle port on explicit receiver time, its autopilot at system 1."""

    def __init__(self, **target: Any) -> None:
        self.now = 100.0
        cfg = FieldConfig.model_validate({"origin": ORIGIN, "target": target})
        self.v = MavlinkVehicle(cfg, MemoryLink(), ServiceStats(), clock=lambda: self.now)
        self.v.dispatch(heartbeat())

    def autopilot(self, t_ms: int) -> None:
        self.v.dispatch(position(-200.0, -100.0, t_ms))

    def beacon(self, msg: Message) -> None:
        self.v.dispatch(msg)

    @property
    def rejected(self) -> dict[str, int]:
        return dict(self.v.stats.rejected)

    def beacon_fixes(self, t_us: int) -> list[PositionFix]:
        return [f for f in self.v.take_radar(t_us) if isinstance(f, PositionFix)]


def beacon_rig() -> Rig:
    return Rig(source="beacon", beacon_system_id=BEACON, beacon_std_m=3.0)


def test_a_beacon_position_becomes_a_fix_on_the_autopilot_clock() -> None:
    rig = beacon_rig()
    for k in range(5):
        rig.autopilot(1000 * k)
        rig.beacon(position(30.0 + k, 450.0, 1000 * k + BOOT_OFFSET_MS, sysid=BEACON))
        rig.now += 1.0
    fixes = rig.beacon_fixes(4_000_000)
    assert [f.t_us for f in fixes] == [0, 1_000_000, 2_000_000, 3_000_000, 4_000_000]
    assert np.allclose(fixes[-1].position, [34.0, 450.0], atol=0.02)
    assert np.allclose(fixes[-1].cov, np.eye(2) * 9.0)
    assert rig.v.history.latest is not None and rig.v.history.latest.state.north == \
        pytest.approx(-200.0, abs=0.02)  # the beacon's position never enters the UAV's


def test_follow_target_is_taken_with_its_declared_covariance_when_asked() -> None:
    rig = Rig(source="beacon", beacon_system_id=BEACON, beacon_declared_cov=True)
    rig.autopilot(1000)
    est = TargetEstimate(0.0, np.array([10.0, 20.0, 0.0, 0.0]), np.diag([4.0, 1.0, 1.0, 1.0]))
    fields = follow_target_fields(est, FRAME, 1000 + BOOT_OFFSET_MS, 488.0)
    rig.beacon(Message("FOLLOW_TARGET", fields, src_system=BEACON, src_component=1))
    (fix,) = rig.beacon_fixes(1_000_000)
    assert np.allclose(fix.position, [10.0, 20.0], atol=0.02)
    assert np.allclose(fix.cov, np.diag([4.0, 1.0]), atol=1e-5)


def test_a_foreign_system_that_is_not_the_beacon_is_still_rejected() -> None:
    rig = beacon_rig()
    rig.autopilot(1000)
    rig.beacon(position(30.0, 450.0, 1000, sysid=43))
    assert rig.rejected.get("foreign_system") == 1
    assert rig.beacon_fixes(10_000_000) == []


def test_only_the_two_position_messages_of_the_beacon_are_read() -> None:
    rig = beacon_rig()
    rig.autopilot(1000)
    rig.beacon(Message("RADAR_TARGET_MEASUREMENT", {"time_usec": 1000, "range": 50.0,
                                                    "bearing": 0.1, "range_std": 0.0,
                                                    "bearing_std": 0.0, "flags": 0},
                       src_system=BEACON, src_component=1))
    assert rig.rejected.get("foreign_system") == 1
    assert [f for f in rig.v.take_radar(10_000_000) if isinstance(f, RadarFix)] == []


def test_with_source_radar_the_beacon_system_is_foreign() -> None:
    rig = Rig(source="radar", beacon_system_id=BEACON)
    rig.autopilot(1000)
    rig.beacon(position(30.0, 450.0, 1000 + BOOT_OFFSET_MS, sysid=BEACON))
    assert rig.rejected.get("foreign_system") == 1
    assert rig.beacon_fixes(10_000_000) == []


def test_a_configured_component_is_required() -> None:
    rig = Rig(source="beacon", beacon_system_id=BEACON, beacon_component=mc.MAV_COMP_ID_USER1)
    rig.autopilot(1000)
    rig.beacon(position(30.0, 450.0, 1000 + BOOT_OFFSET_MS, sysid=BEACON, comp=1))
    assert rig.rejected.get("foreign_system") == 1
    rig.beacon(position(30.0, 450.0, 1000 + BOOT_OFFSET_MS, sysid=BEACON,
                        comp=mc.MAV_COMP_ID_USER1))
    assert len(rig.beacon_fixes(10_000_000)) == 1


def test_follow_target_from_the_vehicles_own_system_is_not_a_beacon_fix() -> None:
    rig = beacon_rig()
    rig.autopilot(1000)
    est = TargetEstimate(0.0, np.array([10.0, 20.0, 0.0, 0.0]), np.eye(4))
    rig.beacon(Message("FOLLOW_TARGET", follow_target_fields(est, FRAME, 1000, 488.0),
                       src_system=1, src_component=mc.MAV_COMP_ID_USER1))
    assert rig.rejected.get("follow_target_not_from_beacon") == 1
    assert rig.beacon_fixes(10_000_000) == []


def test_the_beacon_id_is_never_the_vehicles() -> None:
    """A vehicle whose (learned) id is the beacon's: its positions are the autopilot's,
    never taken as the target's."""
    rig = Rig(source="beacon", beacon_system_id=1)
    rig.autopilot(1000)
    rig.autopilot(2000)
    assert rig.beacon_fixes(10_000_000) == []
    assert rig.v.history.latest is not None and rig.v.history.latest.t_ms == 2000


def test_bad_beacon_reports_are_counted_by_reason() -> None:
    rig = beacon_rig()
    rig.autopilot(1000)
    fields = dict(position(0.0, 0.0, 1000, sysid=BEACON).fields) | {"lat": 0, "lon": 0}
    rig.beacon(Message("GLOBAL_POSITION_INT", fields, src_system=BEACON, src_component=1))
    est = TargetEstimate(0.0, np.array([10.0, 20.0, 0.0, 0.0]), np.eye(4))
    fields = follow_target_fields(est, FRAME, 1000, 488.0) | {"est_capabilities": 0b010}
    rig.beacon(Message("FOLLOW_TARGET", fields, src_system=BEACON, src_component=1))
    assert rig.rejected.get("beacon_no_fix") == 1
    assert rig.rejected.get("beacon_no_position") == 1


def test_beacon_report_decodes_both_messages() -> None:
    f = global_position_int(UAVState(12.0, -7.0, 3.0, 0.0), FRAME, 1234, 0.0)
    stamp, n, e, declared = beacon_report("GLOBAL_POSITION_INT", f, FRAME)
    assert (stamp, declared) == (1234, None)
    assert (n, e) == pytest.approx((12.0, -7.0), abs=0.02)
    with pytest.raises(ValueError, match="beacon_position_out_of_range"):
        beacon_report("GLOBAL_POSITION_INT", f | {"lat": 95 * 10**7}, FRAME)


def test_a_beacon_cannot_take_the_autopilot_lock() -> None:
    """Relayed on the autopilot's address: the beacon's positions (no heartbeats) confirm
    no system of theirs; with mavlink.system_id pinned, not even an ArduPilot beacon's
    heartbeats and positions make it a second autopilot."""
    addr = ("10.0.0.1", 14550)
    for pinned, beacon_heartbeats in ((None, False), (1, True)):
        book = IdentityBook(open_=True, system_id=pinned)
        t = 0.0
        for k in range(40):
            msgs = [heartbeat()] if k % 10 == 0 else [position(0.0, 0.0, 100 * k)]
            msgs.append(position(5.0, 5.0, 100 * k, sysid=BEACON))
            if beacon_heartbeats and k % 10 == 5:
                msgs.append(heartbeat(BEACON))
            book.observe(addr, t, msgs)
            t = round(t + 0.1, 9)
        ident = book.decide(t)
        assert (ident.system, ident.conflict) == (1, ""), pinned
        assert ident.confirmed


def test_accepts_only_the_configured_beacon_and_never_the_vehicle() -> None:
    rig = beacon_rig()
    report = position(30.0, 450.0, 1000, sysid=BEACON)
    assert rig.v.beacon.accepts(report, vehicle_id=1)
    assert not rig.v.beacon.accepts(report, vehicle_id=BEACON)  # it is the vehicle
    assert not rig.v.beacon.accepts(position(30.0, 450.0, 1000, sysid=43), vehicle_id=1)
