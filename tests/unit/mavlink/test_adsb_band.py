"""ADS-B in 3-D on the MAVLink vehicle port: traffic outside the configured vertical
band is ignored (and its zone dropped), and a receiver with its own system id is taken
when it is on the allow-list (anything else from it still refused)."""

from __future__ import annotations

from typing import Any

import pytest

from companion.config import FieldConfig
from companion.errors import ConfigError
from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.message import Message
from companion.mavlink.messages import ADSB_ZONE_BASE, global_position_int
from companion.mavlink.vehicle import MavlinkVehicle
from companion.stats import ServiceStats
from companion.testing.memory_link import MemoryLink
from companion.types import UAVState

ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}
FRAME = LocalFrame(ORIGIN["lat_deg"], ORIGIN["lon_deg"], ORIGIN["alt_m"])
OUR_ALT_M = 100.0  # above the origin: 588 m AMSL
RECEIVER = 77


def vehicle(**obstacles: Any) -> MavlinkVehicle:
    cfg = FieldConfig.model_validate({"origin": ORIGIN, "obstacles": obstacles})
    v = MavlinkVehicle(cfg, MemoryLink(), ServiceStats(), clock=lambda: 100.0)
    v.dispatch(Message("HEARTBEAT", {"type": mc.MAV_TYPE_FIXED_WING,
                                     "autopilot": mc.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                     "base_mode": 0x81, "custom_mode": mc.PLANE_MODE_GUIDED,
                                     "system_status": 4, "mavlink_version": 3},
                       src_system=1, src_component=1))
    fields = global_position_int(UAVState(0.0, 0.0, 20.0, 0.0), FRAME, 1000, OUR_ALT_M)
    v.dispatch(Message("GLOBAL_POSITION_INT", fields, src_system=1, src_component=1))
    return v


def adsb(alt_amsl_m: float, *, icao: int = 0xABCDEF, sysid: int = 1, flags: int = 0x1 | 0x2
         ) -> Message:
    lat, lon, _ = FRAME.to_geodetic(300.0, 0.0)
    return Message("ADSB_VEHICLE", {
        "ICAO_address": icao, "lat": round(lat * 1e7), "lon": round(lon * 1e7),
        "altitude_type": 1, "altitude": round(alt_amsl_m * 1000.0), "heading": 0,
        "hor_velocity": 0, "ver_velocity": 0, "callsign": "TEST", "emitter_type": 1,
        "tslc": 0, "flags": flags, "squawk": 1200}, src_system=sysid, src_component=156)


def adsb_ids(v: MavlinkVehicle) -> list[int]:
    return [z.zone_id - ADSB_ZONE_BASE for z in v.zones.in_view(v.autopilot_now(), (0.0, 0.0))]


def test_traffic_outside_the_band_is_ignored_and_its_zone_dropped() -> None:
    v = vehicle(adsb_vertical_band_m=300.0)
    ours = ORIGIN["alt_m"] + OUR_ALT_M
    v.dispatch(adsb(ours + 250.0))
    assert adsb_ids(v) == [0xABCDEF]
    v.dispatch(adsb(ours + 350.0))  # climbed out of the band
    assert adsb_ids(v) == []
    v.dispatch(adsb(ours - 299.0))
    assert adsb_ids(v) == [0xABCDEF]


def test_without_a_band_or_a_valid_altitude_every_report_counts() -> None:
    v = vehicle()
    v.dispatch(adsb(10_000.0))  # an airliner overhead, as the planar model sees it
    assert adsb_ids(v) == [0xABCDEF]
    v = vehicle(adsb_vertical_band_m=300.0)
    v.dispatch(adsb(10_000.0, flags=0x1))  # altitude not flagged valid
    assert adsb_ids(v) == [0xABCDEF]


def test_a_receiver_on_the_allow_list_is_taken_and_nothing_else_from_it() -> None:
    ours = ORIGIN["alt_m"] + OUR_ALT_M
    v = vehicle()
    v.dispatch(adsb(ours, sysid=RECEIVER))
    assert adsb_ids(v) == [] and v.stats.rejected["foreign_system"] == 1
    v = vehicle(adsb_receiver_sysids=[RECEIVER])
    v.dispatch(adsb(ours, sysid=RECEIVER))
    assert adsb_ids(v) == [0xABCDEF]
    fields = global_position_int(UAVState(500.0, 0.0, 20.0, 0.0), FRAME, 2000, OUR_ALT_M)
    v.dispatch(Message("GLOBAL_POSITION_INT", fields, src_system=RECEIVER, src_component=1))
    assert v.stats.rejected["foreign_system"] == 1
    latest = v.history.latest
    assert latest is not None and latest.state.north == pytest.approx(0.0, abs=0.05)


def test_receiver_system_ids_must_be_valid() -> None:
    with pytest.raises((ConfigError, ValueError)):
        FieldConfig.model_validate({"origin": ORIGIN, "obstacles": {
            "adsb_receiver_sysids": [0]}})
