"""MAVLink frames for fuzzing: builders, field editors, mutators, the corpus and floods.

Frames are built and CRC'd by the project's own :class:`~companion.mavlink.codec.Codec`
(no identity of its own); the corpus is every message the companion handles (and a few
it ignores), valid and dated; :func:`random_frames` draws one fuzz event from it.
"""

from __future__ import annotations

import functools
import math
import random
import struct
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from companion.mavlink import constants as mc
from companion.mavlink import messages as wire
from companion.mavlink.codec import Codec
from companion.testing.fake_autopilot import heartbeat_fields
from companion.testing.site import COMPANION_COMP, FOREIGN_SYS, FRAME, ORIGIN, SYS
from companion.types import RadarMeasurement, UAVState, Zone

__all__ = ["EDGE_FLOATS", "HANDLED", "IGNORED", "MUTATIONS", "build_frame", "corpus",
           "edge_fields", "field_names", "fix_crc", "frame_msg_id", "message_id", "mutate",
           "random_frames", "set_field", "splice", "structured_payload", "templates", "timed"]

#: Message names the companion handles (and so the ones worth fuzzing field by field).
HANDLED = ("HEARTBEAT", "GLOBAL_POSITION_INT", "RADAR_TARGET_MEASUREMENT", "NO_FLY_ZONE",
           "ADSB_VEHICLE", "WIND", "HOME_POSITION", "MISSION_COUNT", "MISSION_ITEM_INT",
           "COMMAND_ACK")
#: A few the companion ignores (a vehicle sends them all the time).
IGNORED = ("ATTITUDE", "VFR_HUD", "STATUSTEXT", "SYS_STATUS", "PARAM_VALUE",
           "SET_ATTITUDE_TARGET")
#: Float bit patterns that break naive code: NaN, infinities, signed zero, subnormal,
#: the largest float32, values just outside (-pi, pi], and plain numbers.
EDGE_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-45, 1e-30, 1e-6, -1e-6, 1.0,
               -1.0, 3.4e38, -3.4e38, 1e30, 1e6, 1e6 + 64.0, math.pi, -math.pi,
               3.1415927, -3.1415927, 3.2, -3.2, 37.0, 1e4, -5.0, 0.5)
_INT_RANGES = {"b": (-128, 127), "B": (0, 255), "h": (-(1 << 15), (1 << 15) - 1),
               "H": (0, (1 << 16) - 1), "i": (-(1 << 31), (1 << 31) - 1),
               "I": (0, (1 << 32) - 1), "q": (-(1 << 63), (1 << 63) - 1),
               "Q": (0, (1 << 64) - 1)}
_CODEC = Codec(0, 0)


# -- building and editing -----------------------------------------------------------------


def frame_msg_id(data: bytes) -> int:
    """Message id of the MAVLink frame at the start of ``data`` (-1 if none)."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return -1


def message_id(name: str) -> int:
    return _CODEC.message_id(name)


def field_names(name: str) -> list[str]:
    return [f for f, _, _ in _CODEC.payload_layout(name)]


def build_frame(msg_id: int, payload: bytes, *, sysid: int = SYS, compid: int = 1,
                seq: int = 0, crc_extra: int | None = None) -> bytes:
    """A MAVLink 2 frame (unsigned) with a correct CRC when the id is known."""
    return _CODEC.raw_frame(msg_id, payload, src_system=sysid, src_component=compid, seq=seq,
                            crc_extra=crc_extra)


def fix_crc(frame: bytes) -> bytes:
    """``frame`` (v2, unsigned part) with its CRC recomputed, so a payload edit reaches
    the decoders; unknown ids and v1 frames are returned as they are."""
    return _CODEC.fix_crc(frame)


def _edge_value(code: str, rng: random.Random) -> Any:
    if code in "fd":
        return rng.choice(EDGE_FLOATS)
    if code == "s":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(8)))
    lo, hi = _INT_RANGES[code]
    return rng.choice((lo, hi, 0, 1, max(lo, -1), rng.randint(lo, hi)))


def structured_payload(name: str, rng: random.Random) -> bytes:
    """A payload of ``name``'s layout with every field an edge or random value."""
    out = bytearray()
    for _, code, count in _CODEC.payload_layout(name):
        if code == "s":
            out += bytes(rng.randrange(256) for _ in range(count))
            continue
        for _ in range(count):
            if code in "fd" and rng.random() >= 0.7:
                out += struct.pack("<" + code, rng.uniform(-1e5, 1e5))
            else:
                out += struct.pack("<" + code, _edge_value(code, rng))
    return bytes(out)


def set_field(name: str, payload: bytes, fname: str, value: Any) -> bytes:
    """``payload`` of ``name`` (full length) with field ``fname`` set to ``value``."""
    body = bytearray(payload)
    off = 0
    for f, code, count in _CODEC.payload_layout(name):
        fmt = "<" + (f"{count}s" if code == "s" else f"{count}{code}")
        if f == fname:
            values = value if isinstance(value, (list, tuple)) else [value]
            struct.pack_into(fmt, body, off, *values)
            return bytes(body)
        off += struct.calcsize(fmt)
    raise KeyError(fname)


def edge_fields(name: str, base: Mapping[str, Any], rng: random.Random,
                n: int = 2) -> dict[str, Any]:
    """``base`` with ``n`` fields replaced by edge values of their wire type."""
    layout = _CODEC.payload_layout(name)
    fields = dict(base)
    for fname, code, count in rng.sample(layout, min(n, len(layout))):
        if count > 1 and code != "s":
            fields[fname] = [_edge_value(code, rng) for _ in range(count)]
        else:
            fields[fname] = _edge_value(code, rng)
    return fields


# -- mutators -------------------------------------------------------------------------------


def _bitflip(frame: bytes, rng: random.Random) -> bytes:
    body = bytearray(frame)
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(body))
        body[i] ^= 1 << rng.randrange(8)
    return bytes(body)


def _flip_fixed(frame: bytes, rng: random.Random) -> bytes:
    """Bit flips in the payload only, CRC fixed: a well-formed frame with odd values."""
    if len(frame) <= 12:
        return frame
    body = bytearray(frame)
    for _ in range(rng.randint(1, 6)):
        i = rng.randrange(10, len(body) - 2)
        body[i] ^= 1 << rng.randrange(8)
    return fix_crc(bytes(body))


def _truncate(frame: bytes, rng: random.Random) -> bytes:
    return frame[:rng.randrange(len(frame))]


def _length_lie(frame: bytes, rng: random.Random) -> bytes:
    body = bytearray(frame)
    if len(body) > 1:
        body[1] = rng.randrange(256)
    return fix_crc(bytes(body)) if rng.random() < 0.5 else bytes(body)


def _garbage(frame: bytes, rng: random.Random) -> bytes:
    return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))


def _magic_garbage(frame: bytes, rng: random.Random) -> bytes:
    """Start bytes and plausible headers followed by nonsense."""
    parts = []
    for _ in range(rng.randint(1, 6)):
        parts.append(bytes([rng.choice((0xFD, 0xFE)), rng.randrange(256), rng.randrange(256)]))
        parts.append(bytes(rng.randrange(256) for _ in range(rng.randrange(40))))
    return b"".join(parts)


def _incompat(frame: bytes, rng: random.Random) -> bytes:
    body = bytearray(frame)
    if len(body) > 2:
        body[2] = rng.choice((0x01, 0x02, 0x80, 0xFF))
    return bytes(body)


def _v1(frame: bytes, rng: random.Random) -> bytes:
    body = bytearray(frame)
    body[0] = 0xFE
    return bytes(body)


MUTATIONS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "bitflip": _bitflip,
    "flip_fixed": _flip_fixed,
    "truncate": _truncate,
    "length_lie": _length_lie,
    "garbage": _garbage,
    "magic_garbage": _magic_garbage,
    "incompat": _incompat,
    "v1": _v1,
}


def mutate(frame: bytes, kind: str, rng: random.Random) -> bytes:
    return MUTATIONS[kind](frame, rng) if frame else frame


def splice(a: bytes, b: bytes, rng: random.Random) -> bytes:
    return a[:rng.randrange(len(a) + 1)] + b[rng.randrange(len(b) + 1):]


# -- the corpus: valid traffic, as the sim sends it -----------------------------------------


@functools.lru_cache(maxsize=4)
def templates(t_ms: int = 1000) -> dict[str, tuple[int, dict[str, Any]]]:
    """Valid fields of every handled message, with the component that sends them."""
    uav = UAVState(-200.0, -100.0, 20.0, math.pi / 2)
    lat, lon, _ = FRAME.to_geodetic(300.0, 0.0)
    to_us = {"target_system": SYS, "target_component": COMPANION_COMP}
    return {
        "HEARTBEAT": (1, heartbeat_fields()),
        "GLOBAL_POSITION_INT": (1, wire.global_position_int(uav, FRAME, t_ms, 120.0)),
        "RADAR_TARGET_MEASUREMENT": (mc.RADAR_COMPONENT_ID, wire.radar_target_measurement(
            RadarMeasurement(t_ms * 1e-3, 223.6, 0.46))),
        "NO_FLY_ZONE": (mc.OBSTACLE_SENSOR_COMPONENT_ID, wire.no_fly_zone(
            Zone(3, 100.0, 200.0, 80.0, 150.0, minor_ratio=0.5, orientation=0.3), FRAME,
            t_ms * 1e-3)),
        "ADSB_VEHICLE": (1, {"ICAO_address": 0xABCDEF, "lat": round(lat * 1e7),
                             "lon": round(lon * 1e7), "altitude_type": 0, "altitude": 600_000,
                             "heading": 9000, "hor_velocity": 4000, "ver_velocity": 0,
                             "callsign": "TEST", "emitter_type": 1, "tslc": 0,
                             "flags": 1 | 4 | 8, "squawk": 1200}),
        "WIND": (1, {"direction": 270.0, "speed": 5.0, "speed_z": 0.0}),
        "HOME_POSITION": (1, {"latitude": round(ORIGIN["lat_deg"] * 1e7),
                              "longitude": round(ORIGIN["lon_deg"] * 1e7),
                              "altitude": round(ORIGIN["alt_m"] * 1000), "x": 0.0, "y": 0.0,
                              "z": 0.0, "q": [1.0, 0.0, 0.0, 0.0], "approach_x": 0.0,
                              "approach_y": 0.0, "approach_z": 0.0, "time_usec": 0}),
        "MISSION_COUNT": (1, {**to_us, "count": 1, "mission_type": mc.MAV_MISSION_TYPE_FENCE}),
        "MISSION_ITEM_INT": (1, {**to_us, "seq": 0, "frame": 0,
                                 "command": mc.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                                 "current": 0, "autocontinue": 0, "param1": 120.0,
                                 "param2": 0.0, "param3": 0.0, "param4": 0.0,
                                 "x": round(lat * 1e7), "y": round(lon * 1e7), "z": 0.0,
                                 "mission_type": mc.MAV_MISSION_TYPE_FENCE}),
        "COMMAND_ACK": (1, {**to_us, "command": mc.MAV_CMD_SET_MESSAGE_INTERVAL, "result": 0,
                            "progress": 0, "result_param2": 0}),
        "ATTITUDE": (1, wire.attitude(uav, 0.1, t_ms)),
        "VFR_HUD": (1, wire.vfr_hud(uav, 20.0, 120.0)),
        "STATUSTEXT": (1, {"severity": 6, "text": "hello", "id": 0, "chunk_seq": 0}),
    }


def timed(name: str, fields: Mapping[str, Any], t_ms: int) -> dict[str, Any]:
    """``fields`` re-dated to autopilot time ``t_ms`` (so they are not simply too old)."""
    out = dict(fields)
    if "time_boot_ms" in out:
        out["time_boot_ms"] = max(0, t_ms) & 0xFFFFFFFF
    if "time_usec" in out and name != "HOME_POSITION":
        out["time_usec"] = max(0, t_ms) * 1000
    return out


def corpus(codec: Codec, t_ms: int = 1000) -> list[bytes]:
    """Real frames, encoded by ``codec`` (the vehicle's), of every template at ``t_ms``."""
    return [codec.encode(name, timed(name, fields, t_ms), component_id=comp)
            for name, (comp, fields) in templates().items()]


# -- fuzz events -----------------------------------------------------------------------------

_JITTER_MS = (-3000, -500, -1, 0, 0, 1, 250, 500, 999, 1000, 5000)


def random_frames(rng: random.Random, base: Sequence[bytes], *, signer: Codec | None = None,
                  flood_max: int = 2000, t_ms: int = 1000) -> list[bytes]:
    """One fuzz event: a list of datagrams (usually one; a flood is many).

    ``t_ms`` is the vehicle's current time: edited messages are dated near it, so
    their values reach the filter and the policy instead of being merely too old.
    """
    r = rng.random()
    if r < 0.30:  # a real frame, mutated
        return [mutate(rng.choice(base), rng.choice(list(MUTATIONS)), rng)]
    if r < 0.55:  # a handled message with edge values, well formed
        name = rng.choice(HANDLED)
        comp, fields = templates()[name]
        fields = timed(name, fields, t_ms + rng.choice(_JITTER_MS))
        sysid = rng.choice((SYS, SYS, SYS, FOREIGN_SYS))
        comp = rng.choice((comp, comp, 1, COMPANION_COMP, rng.randrange(256)))
        edited = edge_fields(name, fields, rng, rng.randint(1, 3))
        codec = signer or Codec(sysid, comp)
        codec.set_system_id(sysid)
        try:
            return [codec.encode(name, edited, component_id=comp)]
        except Exception:  # e.g. a value the packer refuses: send raw edge bytes instead
            return [build_frame(message_id(name), structured_payload(name, rng), sysid=sysid,
                                compid=comp)]
    if r < 0.70:  # any known message, raw edge payload with a valid CRC
        name = rng.choice((*HANDLED, *HANDLED, *IGNORED))
        payload = structured_payload(name, rng)
        if rng.random() < 0.3:
            payload = payload[:rng.randrange(len(payload) + 1)]  # MAVLink 2 zero trimming
        return [build_frame(message_id(name), payload, sysid=rng.choice((SYS, FOREIGN_SYS)),
                            compid=rng.choice((1, 25, 26, COMPANION_COMP)))]
    if r < 0.78:  # unknown id, valid-looking
        msg_id = rng.choice((53010, 60000, 0xFFFFFF, 12345, 250))
        return [build_frame(msg_id, bytes(rng.randrange(256) for _ in range(rng.randrange(64))),
                            crc_extra=rng.randrange(256))]
    if r < 0.86:  # several frames (some broken) in one datagram, or a splice
        parts = [rng.choice(base) for _ in range(rng.randint(2, 5))]
        if rng.random() < 0.5:
            return [splice(parts[0], parts[1], rng)]
        return [b"".join(mutate(p, rng.choice(list(MUTATIONS)), rng) if rng.random() < 0.5
                         else p for p in parts)]
    if r < 0.94:  # a flood of one kind
        return flood(rng, base, flood_max, t_ms)
    return [bytes(rng.randrange(256) for _ in range(rng.randrange(0, 600)))]


def flood(rng: random.Random, base: Sequence[bytes], n_max: int,
          t_ms: int = 1000) -> list[bytes]:
    """A flood of one kind (repeats, zones, ADS-B, acks, radar or garbage) from the vehicle."""
    n = rng.randint(50, max(50, n_max))
    if rng.random() < 0.1:
        n = 5 * n_max  # more than the link's queue holds: the oldest are dropped
    kind = rng.choice(("same", "zones", "adsb", "acks", "radar", "garbage"))
    codec = Codec(SYS, 1)
    if kind == "same":
        return [rng.choice(base)] * n
    if kind == "garbage":
        return [bytes([0xFD, 9, 0, 0, 0, 1, 1, 0, 0, 0]) + bytes(11)] * n
    out = []
    _, zone = templates()["NO_FLY_ZONE"]
    _, adsb = templates()["ADSB_VEHICLE"]
    _, radar = templates()["RADAR_TARGET_MEASUREMENT"]
    _, ack = templates()["COMMAND_ACK"]
    for i in range(n):
        if kind == "zones":
            lat, lon, _ = FRAME.to_geodetic(rng.uniform(-400, 400), rng.uniform(-400, 400))
            out.append(codec.encode("NO_FLY_ZONE", {
                **timed("NO_FLY_ZONE", zone, t_ms), "zone_id": i & 0xFFFF,
                "lat": round(lat * 1e7), "lon": round(lon * 1e7)}, component_id=26))
        elif kind == "adsb":
            out.append(codec.encode("ADSB_VEHICLE", {**adsb, "ICAO_address": rng.randrange(
                1 << 24)}))
        elif kind == "acks":
            out.append(codec.encode("COMMAND_ACK", {**ack, "command": rng.randrange(1 << 16),
                                                    "result": rng.randrange(256)}))
        else:
            when = rng.choice((rng.randrange(1 << 40), t_ms * 1000 + rng.randrange(-10**6, 10**6)))
            out.append(codec.encode("RADAR_TARGET_MEASUREMENT",
                                    {**radar, "time_usec": max(0, when)}, component_id=25))
    return out
