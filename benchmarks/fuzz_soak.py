"""Fuzz soak: random and mutated MAVLink frames through a Codec and a running companion.

Mutates real encoded frames (bit flips, truncation, splices, length-field lies, CRC
fixed up after a payload edit so the frame reaches the decoders, edge values in
every field, foreign and own identities) and floods, and feeds them, interleaved
with a valid vehicle (heartbeat, radar, position once per decision instant), into a
:class:`~companion.service.CompanionService` over an in-process link whose wire side
is the real :class:`~companion.mavlink.codec.Codec`. Every frame the companion sends
is decoded again and checked: bank within ``vehicle.bank_max_deg``, speed command
(airspeed type, finite, ramp within ``accel_max``, ground-speed target within
``speed_min..speed_max``), commands only while the vehicle's own autopilot says
armed + GUIDED. At the end it prints the counts per reject reason (link and
service), the decisions made and commanded, and the largest |bank| commanded, and
exits non-zero on a crash or on any command outside the limits.

    python benchmarks/fuzz_soak.py --seconds 30 [--seed S] [--signing]

The same generators drive the bounded hypothesis tests in ``tests/test_fuzz.py``.
"""

from __future__ import annotations

import argparse
import asyncio
import functools
import math
import random
import struct
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from companion.config import FieldConfig, load_config
from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.messages import quaternion_bank
from companion.mavlink.signing import SigningConfig
from companion.mavlink.transports import MavlinkLink
from companion.mavlink.transports.base import Message
from companion.service import CompanionService
from companion.types import RadarMeasurement, UAVState, Zone

__all__ = [
    "EDGE_FLOATS",
    "MUTATIONS",
    "CaptureLink",
    "CommandChecker",
    "Harness",
    "Vehicle",
    "build_frame",
    "edge_fields",
    "fix_crc",
    "make_config",
    "message_id",
    "mutate",
    "random_frames",
    "set_field",
    "structured_payload",
]

ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0}
FRAME = LocalFrame(ORIGIN["lat_deg"], ORIGIN["lon_deg"], ORIGIN["alt_m"])
SYS = 1
FOREIGN_SYS = 99
COMPANION_COMP = mc.MAV_COMP_ID_ONBOARD_COMPUTER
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

#: Frame building and CRCs for the generators below (no identity of its own).
_CODEC = Codec(0, 0)


# ----------------------------------------------------------------------------------
# Frames
# ----------------------------------------------------------------------------------


def _layout(name: str) -> list[tuple[str, str, int]]:
    """(field, struct code, count) in wire order (char arrays: code "s", count = bytes)."""
    return _CODEC.payload_layout(name)


def message_id(name: str) -> int:
    return _CODEC.message_id(name)


def build_frame(msg_id: int, payload: bytes, *, sysid: int = SYS, compid: int = 1,
                seq: int = 0, crc_extra: int | None = None) -> bytes:
    """A MAVLink 2 frame (unsigned) with a correct CRC when the id is known."""
    return _CODEC.raw_frame(msg_id, payload, src_system=sysid, src_component=compid, seq=seq,
                            crc_extra=crc_extra)


def fix_crc(frame: bytes) -> bytes:
    """``frame`` (v2, unsigned part) with its CRC recomputed, so a payload edit reaches
    the decoders; unknown ids and v1 frames are returned as they are."""
    return _CODEC.fix_crc(frame)


def structured_payload(name: str, rng: random.Random) -> bytes:
    """A payload of ``name``'s layout with every field an edge or random value."""
    out = bytearray()
    for _, code, count in _layout(name):
        if code == "s":
            out += bytes(rng.randrange(256) for _ in range(count))
            continue
        for _ in range(count):
            if code in "fd":
                v = rng.choice(EDGE_FLOATS) if rng.random() < 0.7 else rng.uniform(-1e5, 1e5)
                out += struct.pack("<" + code, v)
            else:
                lo, hi = _INT_RANGES[code]
                v = rng.choice((lo, hi, 0, 1, max(lo, -1), rng.randint(lo, hi)))
                out += struct.pack("<" + code, v)
    return bytes(out)


def field_names(name: str) -> list[str]:
    return [f for f, _, _ in _layout(name)]


def set_field(name: str, payload: bytes, fname: str, value: Any) -> bytes:
    """``payload`` of ``name`` (full length) with field ``fname`` set to ``value``."""
    body = bytearray(payload)
    off = 0
    for f, code, count in _layout(name):
        fmt = "<" + (f"{count}s" if code == "s" else f"{count}{code}")
        if f == fname:
            values = value if isinstance(value, (list, tuple)) else [value]
            struct.pack_into(fmt, body, off, *values)
            return bytes(body)
        off += struct.calcsize(fmt)
    raise KeyError(fname)


def _edge_value(code: str, rng: random.Random) -> Any:
    if code in "fd":
        return rng.choice(EDGE_FLOATS)
    if code == "s":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(8)))
    lo, hi = _INT_RANGES[code]
    return rng.choice((lo, hi, 0, 1, max(lo, -1), rng.randint(lo, hi)))


def edge_fields(name: str, base: Mapping[str, Any], rng: random.Random,
                n: int = 2) -> dict[str, Any]:
    """``base`` with ``n`` fields replaced by edge values of their wire type."""
    layout = _layout(name)
    fields = dict(base)
    for fname, code, count in rng.sample(layout, min(n, len(layout))):
        if count > 1 and code != "s":
            fields[fname] = [_edge_value(code, rng) for _ in range(count)]
        else:
            fields[fname] = _edge_value(code, rng)
    return fields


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


# ----------------------------------------------------------------------------------
# The vehicle side: valid traffic, as the sim sends it
# ----------------------------------------------------------------------------------


def _heartbeat(armed: bool = True, mode: int = mc.PLANE_MODE_GUIDED) -> dict[str, Any]:
    base = mc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mc.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return {"type": mc.MAV_TYPE_FIXED_WING, "autopilot": mc.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "base_mode": base, "custom_mode": mode, "system_status": mc.MAV_STATE_ACTIVE,
            "mavlink_version": 3}


@functools.lru_cache(maxsize=4)
def templates(t_ms: int = 1000) -> dict[str, tuple[int, dict[str, Any]]]:
    """Valid fields of every handled message, with the component that sends them."""
    from companion.mavlink import messages as wire

    uav = UAVState(-200.0, -100.0, 20.0, math.pi / 2)
    lat, lon, _ = FRAME.to_geodetic(300.0, 0.0)
    return {
        "HEARTBEAT": (1, _heartbeat()),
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
        "MISSION_COUNT": (1, {"target_system": SYS, "target_component": COMPANION_COMP,
                              "count": 1, "mission_type": mc.MAV_MISSION_TYPE_FENCE}),
        "MISSION_ITEM_INT": (1, {"target_system": SYS, "target_component": COMPANION_COMP,
                                 "seq": 0, "frame": 0,
                                 "command": mc.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                                 "current": 0, "autocontinue": 0, "param1": 120.0,
                                 "param2": 0.0, "param3": 0.0, "param4": 0.0,
                                 "x": round(lat * 1e7), "y": round(lon * 1e7), "z": 0.0,
                                 "mission_type": mc.MAV_MISSION_TYPE_FENCE}),
        "COMMAND_ACK": (1, {"command": mc.MAV_CMD_SET_MESSAGE_INTERVAL, "result": 0,
                            "progress": 0, "result_param2": 0, "target_system": SYS,
                            "target_component": COMPANION_COMP}),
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


class Vehicle:
    """Valid vehicle traffic: autopilot (1), radar (25), obstacle sensor (26), as frames.

    The UAV circles the (still) target at 300 m, 20 m/s, so the radar geometry stays
    that of a tracking run however long the soak lasts.
    """

    RADIUS = 300.0
    SPEED = 20.0

    def __init__(self, signing: SigningConfig | None = None, sysid: int = SYS) -> None:
        self.codec = Codec(sysid, 1, signing)
        self.target = (0.0, 0.0)

    def uav_at(self, t_ms: int) -> UAVState:
        ang = self.SPEED * t_ms * 1e-3 / self.RADIUS
        return UAVState(self.RADIUS * math.cos(ang), self.RADIUS * math.sin(ang), self.SPEED,
                        math.atan2(math.cos(ang), -math.sin(ang)))

    def encode(self, name: str, fields: Mapping[str, Any], comp: int = 1) -> bytes:
        return self.codec.encode(name, fields, component_id=comp)

    def heartbeat(self, armed: bool = True, mode: int = mc.PLANE_MODE_GUIDED) -> bytes:
        return self.encode("HEARTBEAT", _heartbeat(armed, mode))

    def step(self, t_ms: int, *, radar: bool = True) -> list[bytes]:
        """Radar then position at ``t_ms`` (the lockstep order), the UAV flying straight."""
        from companion.mavlink import messages as wire

        t = t_ms * 1e-3
        uav = self.uav_at(t_ms)
        out = []
        if radar:
            dn, de = self.target[0] - uav.north, self.target[1] - uav.east
            m = RadarMeasurement(t, math.hypot(dn, de), math.atan2(de, dn))
            out.append(self.encode("RADAR_TARGET_MEASUREMENT",
                                   wire.radar_target_measurement(m), mc.RADAR_COMPONENT_ID))
        out.append(self.encode("GLOBAL_POSITION_INT",
                               wire.global_position_int(uav, FRAME, t_ms, 120.0)))
        return out


def corpus(vehicle: Vehicle, t_ms: int = 1000) -> list[bytes]:
    """Real encoded frames of every handled (and a few ignored) messages at ``t_ms``."""
    frames = []
    for name, (comp, fields) in templates().items():
        frames.append(vehicle.encode(name, timed(name, fields, t_ms), comp))
    return frames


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
        return _flood(rng, base, flood_max, t_ms)
    return [bytes(rng.randrange(256) for _ in range(rng.randrange(0, 600)))]


def _flood(rng: random.Random, base: Sequence[bytes], n_max: int,
           t_ms: int = 1000) -> list[bytes]:
    n = rng.randint(50, max(50, n_max))
    if rng.random() < 0.1:
        n = 5 * n_max  # more than the link's queue holds: the oldest are dropped
    kind = rng.choice(("same", "zones", "adsb", "acks", "radar", "garbage"))
    codec = Codec(SYS, 1)
    if kind == "same":
        frame = rng.choice(base)
        return [frame] * n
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


# ----------------------------------------------------------------------------------
# The companion side
# ----------------------------------------------------------------------------------


class CaptureLink(MavlinkLink):
    """A :class:`MavlinkLink` with an in-process transport: :meth:`feed` takes datagrams
    (decoded by the real Codec, queued as a UDP link queues them) and every frame the
    companion sends is kept in ``frames``."""

    def __init__(self, codec: Codec, *, keep: int = 10_000,
                 on_frame: Callable[[bytes], None] | None = None) -> None:
        super().__init__(codec, None)
        self.frames: list[bytes] = []
        self.on_frame = on_frame
        self._keep = keep

    def _write(self, frame: bytes) -> bool:
        if self.on_frame is not None:
            self.on_frame(frame)  # checked at the instant it is sent
        self.frames.append(frame)
        if len(self.frames) > self._keep:
            del self.frames[: len(self.frames) - self._keep]
        return True

    def feed(self, datagram: bytes) -> int:
        return self._accept(datagram, stream=False)

    def take(self) -> list[bytes]:
        out, self.frames = self.frames, []
        return out


def make_config(**overrides: Any) -> FieldConfig:
    """A companion config for the fuzz: fixed origin, no fence download, quick decisions."""
    base: dict[str, Any] = {"origin": ORIGIN, "guidance.starts": 1, "guidance.max_iter": 15,
                            "mavlink.system_id": SYS}
    return load_config(None, {**base, **overrides})


@dataclass
class CommandChecker:
    """Decodes what the companion sent and checks every command against the limits.

    The oracle for "may command" is independent of the service: the last HEARTBEAT the
    service accepted from the vehicle's autopilot component (``observe``) must say
    armed and GUIDED, and must be recent.
    """

    config: FieldConfig
    signing: SigningConfig | None = None
    violations: list[str] = field(default_factory=list)
    attitudes: int = 0
    speeds: int = 0
    max_abs_bank_deg: float = 0.0
    speed_range: tuple[float, float] = (math.inf, -math.inf)
    autopilot_guided: bool = False
    max_wind: float = 0.0  # the strongest valid WIND the vehicle reported

    def __post_init__(self) -> None:
        self._decoder = Codec(SYS, 1, None if self.signing is None
                              else SigningConfig(self.signing.key, require=True))

    def observe(self, msg: Message) -> None:
        """A message the service accepted (to know what the real autopilot said)."""
        mav = self.config.mavlink
        if (msg.name == "HEARTBEAT" and msg.src_system == SYS
                and msg.src_component == mav.autopilot_component
                and int(msg["autopilot"]) != mc.MAV_AUTOPILOT_INVALID
                and int(msg["type"]) not in (mc.MAV_TYPE_GCS, mc.MAV_TYPE_ONBOARD_CONTROLLER)):
            self.autopilot_guided = bool(int(msg["base_mode"]) & mc.MAV_MODE_FLAG_SAFETY_ARMED
                                         and int(msg["custom_mode"]) == mc.PLANE_MODE_GUIDED)
        elif msg.name == "WIND" and msg.src_system == SYS:
            speed = float(msg["speed"])
            if math.isfinite(speed) and math.isfinite(float(msg["direction"])):
                self.max_wind = max(self.max_wind, min(abs(speed), 100.0))

    def check(self, frames: Iterable[bytes]) -> None:
        for frame in frames:
            self.check_frame(frame)

    def check_frame(self, frame: bytes) -> None:
        """One frame the companion sends (call it at send time: the oracle is "now")."""
        lim = self.config.vehicle
        bank_max = math.radians(lim.bank_max_deg) + 1e-6
        for msg in self._decoder.decode(frame):
            if msg.src_system != SYS or msg.src_component != COMPANION_COMP:
                self.violations.append(f"sent as {msg.src_system}/{msg.src_component}")
            if msg.name == "SET_ATTITUDE_TARGET":
                self.attitudes += 1
                self._command_allowed(msg)
                q = [float(v) for v in msg["q"]]
                if not all(math.isfinite(v) for v in q):
                    self.violations.append(f"non-finite q {q}")
                    continue
                bank = quaternion_bank(q)
                self.max_abs_bank_deg = max(self.max_abs_bank_deg, abs(math.degrees(bank)))
                if abs(bank) > bank_max:
                    self.violations.append(f"bank {math.degrees(bank):.3f} deg")
                if msg["type_mask"] != 0xC6:
                    self.violations.append(f"type_mask {msg['type_mask']:#x}")
                if (msg["target_system"], msg["target_component"]) != (
                        SYS, self.config.mavlink.autopilot_component):
                    self.violations.append("attitude target not the autopilot")
            elif msg.name == "COMMAND_INT" and msg["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED:
                self.speeds += 1
                self._command_allowed(msg)
                p1, p2, p3 = float(msg["param1"]), float(msg["param2"]), float(msg["param3"])
                lo, hi = self.speed_range
                self.speed_range = (min(lo, p2), max(hi, p2))
                # Airspeed = |ground velocity - wind|: with no wind reported, the ground
                # speed itself (limits +- float32 rounding); else within the wind of them.
                slack = self.max_wind + 1e-3
                if p1 != mc.SPEED_TYPE_AIRSPEED or not math.isfinite(p2) or not (
                        max(0.0, lim.speed_min - slack) <= p2 <= lim.speed_max + slack):
                    self.violations.append(f"speed command {p1} {p2} (wind {self.max_wind})")
                if not (0.0 <= p3 <= lim.accel_max + 1e-5):
                    self.violations.append(f"ramp {p3}")

    def _command_allowed(self, msg: Message) -> None:
        if not self.autopilot_guided:
            self.violations.append(f"{msg.name} while the autopilot was not armed+GUIDED")


def watch_decisions(service: CompanionService, violations: list[str]) -> None:
    """Flag a policy that returns a non-finite control (the clamp would hide it)."""
    core = service.step.core
    decide = core.decide

    def checked(t: float, uav: UAVState, zones: Sequence[Zone]) -> Any:
        d = decide(t, uav, zones)
        if not (math.isfinite(d.control.accel) and math.isfinite(d.control.bank)):
            violations.append(f"policy returned {d.control} at t={t} for {uav}, {len(zones)} zones")
        return d

    core.decide = checked  # type: ignore[method-assign]


def check_record(service: CompanionService, violations: list[str]) -> None:
    """The last decision as recorded: control clamped, ground-speed target within limits."""
    rec = service.last_record
    if rec is None:
        return
    lim = service.config.vehicle
    a, phi = rec.control.accel, rec.control.bank
    period = service.config.guidance.decision_period_s
    if not (math.isfinite(a) and abs(a) <= lim.accel_max + 1e-9):
        violations.append(f"accel {a}")
    if not (math.isfinite(phi) and abs(phi) <= math.radians(lim.bank_max_deg) + 1e-9):
        violations.append(f"bank {phi}")
    if rec.commanded and math.isfinite(rec.uav.speed):
        v = min(max(rec.uav.speed + a * period, lim.speed_min), lim.speed_max)
        if not lim.speed_min <= v <= lim.speed_max:
            violations.append(f"speed target {v}")
    if not math.isfinite(rec.airspeed_cmd) or rec.airspeed_cmd < 0:
        violations.append(f"airspeed {rec.airspeed_cmd}")


# ----------------------------------------------------------------------------------
# The soak
# ----------------------------------------------------------------------------------


@dataclass
class SoakResult:
    frames: int = 0
    datagrams: int = 0
    decisions: int = 0
    commands: int = 0
    faults: int = 0
    skipped: int = 0
    live: bool = False
    crashed: str | None = None
    violations: list[str] = field(default_factory=list)
    link_rejected: Counter[str] = field(default_factory=Counter)
    service_rejected: Counter[str] = field(default_factory=Counter)
    max_abs_bank_deg: float = 0.0
    speed_range: tuple[float, float] = (math.nan, math.nan)
    wall_s: float = 0.0


class Harness:
    """A companion over a :class:`CaptureLink`, with its commands checked as they are sent."""

    def __init__(self, config: FieldConfig | None = None, *,
                 signing: SigningConfig | None = None) -> None:
        self.config = config or make_config()
        self.checker = CommandChecker(self.config, signing)
        self.link = CaptureLink(Codec(SYS, COMPANION_COMP, signing),
                                on_frame=self.checker.check_frame)
        self.service = CompanionService(self.config, self.link)
        self.stamps: set[int] = set()  # time_boot_ms of every attitude target sent
        dispatch = self.service.vehicle.dispatch

        def observed(msg: Message) -> None:
            self.checker.observe(msg)
            dispatch(msg)

        self.service.vehicle.dispatch = observed  # type: ignore[method-assign]
        watch_decisions(self.service, self.checker.violations)
        check = self.checker.check_frame

        def on_frame(frame: bytes) -> None:
            check(frame)
            if len(frame) > 12 and frame[7:10] == b"\x52\x00\x00":  # SET_ATTITUDE_TARGET
                self.stamps.add(struct.unpack_from("<I", frame, 10)[0])

        self.link.on_frame = on_frame

    @property
    def violations(self) -> list[str]:
        return self.checker.violations

    def dispatch_datagram(self, datagram: bytes) -> int:
        """Decode one datagram and hand its messages to the view synchronously."""
        msgs = self.link.codec.decode(datagram)
        for msg in msgs:
            self.service.vehicle.dispatch(msg)
        return len(msgs)


async def soak(seconds: float, seed: int, *, signing: bool = False,
               flood_max: int = 2000) -> SoakResult:
    rng = random.Random(seed)
    key = SigningConfig(bytes(range(32)), require=True) if signing else None
    h = Harness(signing=key)
    link, service, checker = h.link, h.service, h.checker
    vehicle = Vehicle(key)
    base = corpus(vehicle)
    # Another signer of the vehicle's system (its own link id: its own replay stream).
    signer = Codec(SYS, 1, SigningConfig(key.key, True, link_id=1)) if key else None
    task = asyncio.create_task(service.run())
    result = SoakResult()
    t_end = time.monotonic() + seconds
    t0 = time.monotonic()
    t_ms = 0
    loop = asyncio.get_running_loop()
    next_step = loop.time()
    try:
        while time.monotonic() < t_end and not task.done():
            if loop.time() >= next_step:  # the real vehicle, once per decision instant
                next_step = loop.time() + 0.05
                for d in (vehicle.heartbeat(), *vehicle.step(t_ms)):
                    link.feed(d)
                t_ms += 1000
                base = corpus(vehicle, t_ms)
            for d in random_frames(rng, base, signer=signer if rng.random() < 0.3 else None,
                                   flood_max=flood_max, t_ms=t_ms):
                result.frames += link.feed(d)
                result.datagrams += 1
            link.take()
            check_record(service, checker.violations)
            await asyncio.sleep(0)
        # Liveness: once the garbage stops, the real vehicle is obeyed again at once
        # (a step or two may go to out-of-order positions the fuzz dated ahead).
        t_ms += 10_000
        for _ in range(8):
            if task.done():
                break
            for d in (vehicle.heartbeat(), *vehicle.step(t_ms)):
                link.feed(d)
            deadline = loop.time() + 3.0
            while t_ms not in h.stamps and loop.time() < deadline and not task.done():
                await asyncio.sleep(0.01)
            if t_ms in h.stamps:
                result.live = True
                break
            t_ms += 1000
        if not result.live:
            checker.violations.append("the service stopped deciding after the fuzz")
    finally:
        service.stop()
        try:
            await asyncio.wait_for(task, 10)
        except Exception as exc:  # the service died: that is the failure we look for
            result.crashed = f"{type(exc).__name__}: {exc}"
    result.wall_s = time.monotonic() - t0
    result.decisions = service.stats.decisions
    result.commands = service.stats.commands
    result.faults = service.stats.faults
    result.skipped = service.stats.decisions_skipped
    result.violations = checker.violations
    if service.stats.rejected["radar_filter_error"]:
        result.violations.append(f"{service.stats.rejected['radar_filter_error']} accepted "
                                 "radar measurements broke the filter")
    result.link_rejected = Counter(link.stats.rejected)
    result.service_rejected = Counter(service.stats.rejected)
    result.max_abs_bank_deg = checker.max_abs_bank_deg
    result.speed_range = checker.speed_range
    return result


def report(result: SoakResult, seed: int, out: Any = sys.stdout) -> None:
    w = out.write
    w(f"fuzz soak: seed {seed}, {result.wall_s:.1f} s, {result.datagrams} datagrams, "
      f"{result.frames} frames accepted by the codec\n")
    w(f"decisions {result.decisions} ({result.skipped} instants skipped, {result.faults} "
      f"policy faults), commanded {result.commands}; max |bank| commanded "
      f"{result.max_abs_bank_deg:.3f} deg; airspeed commanded "
      f"{result.speed_range[0]:.2f}..{result.speed_range[1]:.2f} m/s\n")
    for title, counts in (("link rejected", result.link_rejected),
                          ("service rejected", result.service_rejected)):
        w(f"{title} ({sum(counts.values())}):\n")
        for reason, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
            w(f"  {reason:40s} {n}\n")
    if result.crashed:
        w(f"CRASH: {result.crashed}\n")
    for v in result.violations[:20]:
        w(f"VIOLATION: {v}\n")
    if result.violations:
        w(f"{len(result.violations)} violations\n")
    w("OK\n" if result.crashed is None and not result.violations else "FAILED\n")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--seed", type=int, default=None, help="default: from the clock")
    p.add_argument("--signing", action="store_true", help="the companion requires signing")
    p.add_argument("--flood-max", type=int, default=2000, help="largest flood, in frames")
    args = p.parse_args(argv)
    if not (args.seconds > 0 and math.isfinite(args.seconds)):
        p.error("--seconds must be a positive number")
    seed = args.seed if args.seed is not None else int(time.time()) % 1_000_000
    import logging

    logging.basicConfig(level=logging.ERROR)
    result = asyncio.run(soak(args.seconds, seed, signing=args.signing,
                              flood_max=args.flood_max))
    report(result, seed)
    return 0 if result.crashed is None and not result.violations else 1


if __name__ == "__main__":
    sys.exit(main())
