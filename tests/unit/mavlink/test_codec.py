"""Codec: private dialect round trips, wire fidelity, and rejection of bad frames."""

from __future__ import annotations

import math
import struct

import pytest

from companion.errors import LinkError
from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec, frame_length
from companion.mavlink.dialect import load_dialect
from companion.mavlink.signing import SigningConfig

RADAR = {
    "time_usec": 123_456_789,
    "target_id": 7,
    "range": 812.25,
    "bearing": -2.5,
    "range_std": 8.1,
    "bearing_std": 0.081,
    "flags": 1,
}
ZONE = {
    "time_usec": 42_000_000,
    "zone_id": 3,
    "lat": 473_977_420,
    "lon": 85_455_940,
    "radius_nofly": 80.0,
    "radius_danger": 150.0,
    "vel_north": -1.5,
    "vel_east": 2.0,
    "flags": 1,
    "minor_ratio": 0.4,
    "orientation": 0.7,
}


def f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def heartbeat(codec: Codec) -> bytes:
    return codec.encode(
        "HEARTBEAT",
        {"type": 1, "autopilot": 3, "base_mode": 129, "custom_mode": 15,
         "system_status": 4, "mavlink_version": 3},
    )


def test_dialect_is_private_and_cached() -> None:
    first = load_dialect()
    assert load_dialect() is first
    assert first.__name__.startswith("_fisher_guidance_dialect_")
    assert first.MAVLINK_MSG_ID_RADAR_TARGET_MEASUREMENT == 53000
    assert first.MAVLINK_MSG_ID_NO_FLY_ZONE == 53001
    assert first.WIRE_PROTOCOL_VERSION == "2.0"


def test_private_messages_round_trip_with_extensions() -> None:
    tx, rx = Codec(1, 25), Codec(255, 190)
    (radar,) = rx.decode(tx.encode("RADAR_TARGET_MEASUREMENT", RADAR))
    assert radar.name == "RADAR_TARGET_MEASUREMENT"
    assert (radar.src_system, radar.src_component, radar.signed) == (1, 25, False)
    for key, value in RADAR.items():
        assert radar[key] == (f32(value) if isinstance(value, float) else value)
    (zone,) = rx.decode(tx.encode("NO_FLY_ZONE", ZONE, component_id=26))
    assert zone.src_component == 26
    assert zone["minor_ratio"] == f32(0.4) and zone["orientation"] == f32(0.7)
    assert zone["lat"] == ZONE["lat"] and zone["vel_north"] == -1.5
    assert list(zone.fields) == list(ZONE)  # XML order, extensions last


def test_extension_fields_default_to_zero_and_field_order() -> None:
    codec = Codec(1, 1)
    base = {k: v for k, v in ZONE.items() if k not in ("minor_ratio", "orientation")}
    zone = codec.roundtrip("NO_FLY_ZONE", base)
    assert zone["minor_ratio"] == 0.0 and zone["orientation"] == 0.0
    assert codec.field_names("RADAR_TARGET_MEASUREMENT") == list(RADAR)


def test_roundtrip_is_wire_faithful_and_converts_types() -> None:
    codec = Codec(1, 191)
    msg = codec.roundtrip(
        "SET_ATTITUDE_TARGET",
        {"time_boot_ms": 5000, "target_system": 1, "target_component": 1,
         "type_mask": 0xC6, "q": (math.cos(0.2), math.sin(0.2), 0.0, 0.0),
         "body_roll_rate": 0.0, "body_pitch_rate": 0.0, "body_yaw_rate": 0.0, "thrust": 0.0},
    )
    assert isinstance(msg["q"], list) and msg["q"][0] == f32(math.cos(0.2))
    text = codec.roundtrip("STATUSTEXT", {"severity": 6, "text": "policy=hierarchical"})
    assert text["text"] == "policy=hierarchical"
    assert codec.stats.sent == 0 and codec.stats.received == 0


def test_encode_errors_are_link_errors() -> None:
    codec = Codec(1, 1)
    with pytest.raises(LinkError):
        codec.encode("NO_SUCH_MESSAGE", {})
    with pytest.raises(LinkError):
        codec.encode("RADAR_TARGET_MEASUREMENT", {"time_usec": 1})  # missing fields
    with pytest.raises(LinkError):
        codec.encode("RADAR_TARGET_MEASUREMENT", {**RADAR, "target_id": 70000})  # uint16
    with pytest.raises(LinkError):
        codec.encode("RADAR_TARGET_MEASUREMENT", {**RADAR, "bogus": 1})


def test_several_frames_and_garbage_in_one_chunk() -> None:
    tx, rx = Codec(1, 1), Codec(2, 1)
    radar = tx.encode("RADAR_TARGET_MEASUREMENT", RADAR)
    data = b"\x00\x01garbage" + heartbeat(tx) + b"\x55" + radar
    msgs = rx.decode(data)
    assert [m.name for m in msgs] == ["HEARTBEAT", "RADAR_TARGET_MEASUREMENT"]
    assert rx.stats.rejected["bad_prefix"] == 2
    assert rx.stats.received == 2


def test_bad_crc_and_truncated_are_counted_not_raised() -> None:
    tx, rx = Codec(1, 1), Codec(2, 1)
    frame = bytearray(tx.encode("RADAR_TARGET_MEASUREMENT", RADAR))
    frame[12] ^= 0xFF
    assert rx.decode(bytes(frame)) == []
    assert rx.stats.rejected["bad_crc"] == 1
    good = heartbeat(tx)
    assert rx.decode(good[:-3]) == []
    assert rx.stats.rejected["truncated"] == 1
    assert rx.decode(b"") == [] and rx.decode(b"\xfd") == []
    # after all that, a good frame still decodes
    assert [m.name for m in rx.decode(good)] == ["HEARTBEAT"]


def test_unknown_id_is_rejected() -> None:
    tx, rx = Codec(1, 1), Codec(2, 1)
    frame = bytearray(heartbeat(tx))
    frame[7:10] = (60000).to_bytes(3, "little")  # no such message id
    assert rx.decode(bytes(frame)) == []
    assert rx.stats.rejected["unknown_id"] == 1


def test_stream_feed_reassembles_split_frames() -> None:
    tx, rx = Codec(1, 1), Codec(2, 1)
    data = heartbeat(tx) + tx.encode("NO_FLY_ZONE", ZONE)
    got = []
    for i in range(0, len(data), 7):
        got += rx.feed(data[i : i + 7])
    assert [m.name for m in got] == ["HEARTBEAT", "NO_FLY_ZONE"]
    assert not rx.stats.rejected


KEY = bytes(range(32))


def test_signed_frames_accepted_and_marked() -> None:
    tx = Codec(1, 1, SigningConfig(KEY, require=True, link_id=2))
    rx = Codec(2, 1, SigningConfig(KEY, require=True))
    (msg,) = rx.decode(heartbeat(tx))
    assert msg.signed
    assert heartbeat(tx)[2] & 0x01  # incompat flag: signed


def test_unsigned_rejected_when_required_and_accepted_otherwise() -> None:
    plain = Codec(1, 1)
    strict = Codec(2, 1, SigningConfig(KEY, require=True))
    lax = Codec(2, 1, SigningConfig(KEY, require=False))
    assert strict.decode(heartbeat(plain)) == []
    assert strict.stats.rejected["unsigned"] == 1
    (msg,) = lax.decode(heartbeat(plain))
    assert not msg.signed


def test_wrong_key_rejected() -> None:
    tx = Codec(1, 1, SigningConfig(bytes(32), require=True))
    rx = Codec(2, 1, SigningConfig(KEY, require=True))
    assert rx.decode(heartbeat(tx)) == []
    assert rx.stats.rejected["bad_signature"] == 1


def test_replayed_frame_rejected() -> None:
    tx = Codec(1, 1, SigningConfig(KEY, require=True))
    rx = Codec(2, 1, SigningConfig(KEY, require=True))
    frame = heartbeat(tx)
    assert len(rx.decode(frame)) == 1
    assert rx.decode(frame) == []
    assert rx.stats.rejected["replay"] == 1
    assert len(rx.decode(heartbeat(tx))) == 1  # the next, fresher frame is fine


def test_tampered_signed_frame_rejected() -> None:
    tx = Codec(1, 1, SigningConfig(KEY, require=True))
    rx = Codec(2, 1, SigningConfig(KEY, require=True))
    frame = bytearray(tx.encode("RADAR_TARGET_MEASUREMENT", RADAR))
    frame[-1] ^= 0x01  # signature byte
    assert rx.decode(bytes(frame)) == []
    assert rx.stats.rejected["bad_signature"] == 1


def test_message_id_constants_match_the_dialect() -> None:
    dialect = load_dialect()
    ids = {name: value for name, value in vars(mc).items() if name.startswith("MSG_ID_")}
    assert {"MSG_ID_WIND", "MSG_ID_ADSB_VEHICLE", "MSG_ID_FENCE_STATUS"} <= set(ids)
    for name, value in ids.items():
        assert getattr(dialect, "MAVLINK_MSG_ID_" + name.removeprefix("MSG_ID_")) == value


def test_raw_frames_and_crc_repair() -> None:
    tx, rx = Codec(1, 25), Codec(255, 190)
    good = tx.encode("RADAR_TARGET_MEASUREMENT", RADAR)
    plen = good[1]
    raw = tx.raw_frame(53000, good[10 : 10 + plen], src_system=1, src_component=25, seq=good[4])
    assert raw == good
    assert frame_length(raw) == len(raw) and frame_length(b"\x00\x01\x02") is None
    edited = bytearray(good)
    edited[-3] ^= 0x01  # a payload byte: the CRC no longer matches
    assert rx.decode(bytes(edited)) == []
    assert rx.stats.rejected["bad_crc"] == 1
    (msg,) = rx.decode(tx.fix_crc(bytes(edited)))
    assert msg.name == "RADAR_TARGET_MEASUREMENT"
    assert tx.fix_crc(b"\xfe\x00") == b"\xfe\x00"
    layout = tx.payload_layout("RADAR_TARGET_MEASUREMENT")
    assert [f for f, _, _ in layout][:1] == ["time_usec"] and layout[0][1] == "Q"


def test_decode_recorded_checks_crc_but_not_signatures_and_counts_nothing() -> None:
    signed = Codec(1, 1, SigningConfig(KEY, require=True))
    frame = heartbeat(signed)
    reader = Codec(0, 0, SigningConfig(bytes(32), require=True))
    (msg,) = reader.decode_recorded(frame)
    assert msg.name == "HEARTBEAT" and not msg.signed
    assert reader.decode_recorded(frame[:-20] + bytes(20)) == []
    assert reader.stats.received == 0 and not reader.stats.rejected
