"""Bad input: rejected with a counted reason, never a crash, never a command outside limits.

The companion runs in-process over a link whose wire side is the real Codec (so every
value is what MAVLink carries: float32, int ranges, CRCs); one
:class:`~companion.testing.fake_autopilot.FakeAutopilot` plays the autopilot (component
1), the radar (25) and the obstacle sensor (26). Every frame the companion sends is
decoded and checked as it is sent (:mod:`companion.testing.harness`'s CommandChecker:
bank within ``vehicle.bank_max_deg``, speed and ramp within the limits, commands only
after an armed + GUIDED heartbeat of the vehicle's own autopilot).

Which senders are obeyed (docs/field-config.md, ``mavlink.autopilot_component``):

* only the vehicle's system id (configured, else learned from the autopilot's
  heartbeat and position stream); anything else is ``foreign_system``;
* HEARTBEAT (presence, arming, mode), GLOBAL_POSITION_INT, HOME_POSITION, WIND, the
  fence download (MISSION_COUNT / MISSION_ITEM_INT) and COMMAND_ACK only from the
  autopilot component (``mavlink.autopilot_component``, default 1);
* RADAR_TARGET_MEASUREMENT, NO_FLY_ZONE and ADSB_VEHICLE from any component of the
  vehicle's system (sensors are components of their own), except the companion's own
  component id (``own_identity``: an echo or a spoof);
* addressed messages (mission, COMMAND_ACK) only when addressed to us or broadcast.

Also here: config, scenario and key-file errors exit 2 with one line naming the file
and the key, and no traceback.
"""

from __future__ import annotations

import asyncio
import math
import os
import struct
import subprocess
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import pytest

from companion.config import FieldConfig
from companion.mavlink import constants as mc
from companion.testing import fake_autopilot, harness, site, wire_frames
from companion.testing.fake_autopilot import FakeAutopilot
from companion.types import Zone
from companion.vehicle import MAX_LIVE_ZONES

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.timeout(60)

FRAME = site.FRAME
RADAR_COMP = mc.RADAR_COMPONENT_ID
ZONE_COMP = mc.OBSTACLE_SENSOR_COMPONENT_ID


@asynccontextmanager
async def companion(config: FieldConfig | None = None
                    ) -> AsyncIterator[tuple[harness.Harness, FakeAutopilot]]:
    h = harness.Harness(config or harness.make_config())
    task = asyncio.create_task(h.service.run())
    try:
        yield h, h.autopilot()
        assert not task.done(), task.exception() if task.done() else None
        assert h.violations == []
    finally:
        h.service.stop()
        await asyncio.wait_for(task, fake_autopilot.WAIT)  # re-raises if the service crashed


async def _started(h: harness.Harness, v: FakeAutopilot) -> None:
    v.heartbeat()
    v.step(0)
    assert await h.decided(0)


# -- radar ------------------------------------------------------------------------------


BAD_RADAR = [
    ({"range": math.nan}, "radar_not_finite"),
    ({"range": math.inf}, "radar_not_finite"),
    ({"range": -math.inf}, "radar_not_finite"),
    ({"bearing": math.nan}, "radar_not_finite"),
    ({"range_std": math.inf}, "radar_not_finite"),
    ({"range": -5.0}, "radar_bad_range"),
    ({"range": 2e6}, "radar_bad_range"),
    ({"bearing": 3.2}, "radar_bad_bearing"),
    ({"bearing": -3.2}, "radar_bad_bearing"),
    ({"bearing": -math.pi}, "radar_bad_bearing"),  # float32(-pi) < -pi: outside (-pi, pi]
    ({"bearing": 7.0}, "radar_bad_bearing"),
    ({"range_std": -1.0}, "radar_bad_std"),
    ({"bearing_std": -0.01}, "radar_bad_std"),
    ({"range_std": 1e9}, "radar_bad_std"),
    ({"bearing_std": 1e30}, "radar_bad_std"),  # once an OverflowError that killed the service
    ({"bearing_std": 2.0}, "radar_bad_std"),
    ({"flags": 0}, "radar_invalid_flag"),
    ({"flags": 2}, "radar_invalid_flag"),
    # No std given (0 = unknown): the model's bearing std sigma_phi * r = 2 rad at 20 km.
    ({"range": 20_000.0, "bearing_std": 0.0}, "radar_too_uncertain"),
]


@pytest.mark.parametrize(("over", "reason"), BAD_RADAR,
                         ids=[f"{r}:{next(iter(o))}={next(iter(o.values()))}"
                              for o, r in BAD_RADAR])
async def test_bad_radar_is_rejected_counted_and_the_loop_goes_on(over: dict[str, Any],
                                                                   reason: str) -> None:
    async with companion() as (h, v):
        await _started(h, v)
        v.radar(1000, **over)
        v.radar(1000, **over)
        v.position(1000)
        assert await h.decided(1000)
        assert h.service.stats.rejected[reason] == 2
        assert h.service.stats.radar_fused == 1  # only the valid one of step 0
        v.step(2000)
        assert await h.decided(2000)
        assert h.service.stats.radar_fused == 2
        assert h.service.stats.faults == 0


@pytest.mark.parametrize("over", [
    {"bearing": math.pi},  # float32(pi) is a hair above pi: still the (-pi, pi] end
    {"bearing": -3.1415925},
    {"range_std": 0.0, "bearing_std": 0.0},  # 0 = unknown: the configured radar model
    {"range_std": 1e-30, "bearing_std": 1e-30},  # floored by the tracker
    {"range_std": 5e4, "bearing_std": 0.9},
    {"range": 0.0},
], ids=["pi", "near-minus-pi", "zero-std", "tiny-std", "huge-std", "zero-range"])
async def test_edge_radar_values_are_fused_safely(over: dict[str, Any]) -> None:
    """Zero std means "unknown" (docs/mavlink.md, RADAR_TARGET_MEASUREMENT), not bad
    input; the other edges are legal values: fused, and the decisions stay finite and
    within the limits."""
    async with companion() as (h, v):
        await _started(h, v)
        v.radar(1000, **over)
        v.position(1000)
        assert await h.decided(1000)
        assert h.service.stats.radar_fused == 2
        for k in (2, 3):
            v.step(k * 1000)
            assert await h.decided(k * 1000)
        est = h.service.last_record.estimate
        assert est is not None and all(math.isfinite(x) for x in est.mean)
        assert h.service.stats.faults == 0 and not h.service.stats.rejected


# -- zones ------------------------------------------------------------------------------


def _far_latlon(north: float, east: float) -> dict[str, int]:
    lat, lon, _ = FRAME.to_geodetic(north, east)
    return {"lat": round(lat * 1e7), "lon": round(lon * 1e7)}


BAD_ZONES = [
    ({"radius_nofly": 200.0, "radius_danger": 150.0}, "zone_bad_radii"),
    ({"radius_nofly": 0.0}, "zone_bad_radii"),
    ({"radius_nofly": -10.0}, "zone_bad_radii"),
    ({"radius_danger": 1e9}, "zone_bad_radii"),
    ({"radius_nofly": math.nan}, "zone_not_finite"),
    ({"radius_danger": math.inf}, "zone_not_finite"),
    ({"vel_north": math.nan}, "zone_not_finite"),
    ({"orientation": math.inf}, "zone_not_finite"),
    ({"lat": 910_000_000}, "zone_bad_position"),
    ({"lat": -2_000_000_000}, "zone_bad_position"),
    ({"lon": 1_810_000_000}, "zone_bad_position"),
    (_far_latlon(300_000.0, 0.0), "zone_too_far"),
    ({"lat": -890_000_000, "lon": -1_790_000_000}, "zone_too_far"),
    ({"minor_ratio": 1.5}, "zone_bad_ratio"),
    ({"minor_ratio": -0.2}, "zone_bad_ratio"),
    ({"vel_north": 600.0}, "zone_bad_velocity"),
]


@pytest.mark.parametrize(("over", "reason"), BAD_ZONES,
                         ids=[f"{r}:{'+'.join(o)}" for o, r in BAD_ZONES])
async def test_bad_zone_is_rejected_and_not_avoided(over: dict[str, Any], reason: str) -> None:
    async with companion() as (h, v):
        await _started(h, v)
        v.zone(1000, Zone(7, 100.0, 200.0, 80.0, 150.0), **over)
        v.step(1000)
        assert await h.decided(1000)
        assert h.service.stats.rejected[reason] == 1
        assert h.service.last_record.zones == ()


async def test_a_good_zone_is_used() -> None:
    async with companion() as (h, v):
        await _started(h, v)
        v.zone(1000, Zone(7, 100.0, 200.0, 80.0, 150.0, minor_ratio=0.3, orientation=1.0))
        v.step(1000)
        assert await h.decided(1000)
        assert [z.zone_id for z in h.service.last_record.zones] == [7]


# -- positions and the autopilot ------------------------------------------------------------


async def test_bad_positions_are_rejected_and_decide_nothing() -> None:
    async with companion() as (h, v):
        await _started(h, v)
        v.position(1000, lat=2_000_000_000)  # 200 deg
        v.position(1000, lon=-2_000_000_000)
        assert not await h.decided(1000, timeout=0.3)
        v.position(1000, comp=2)  # not the autopilot
        assert not await h.decided(1000, timeout=0.3)
        v.step(1000)
        assert await h.decided(1000)
        v.position(900)  # older than the newest (a reordered packet)
        v.position(1000)  # a duplicate
        rej = h.service.stats.rejected
        await asyncio.sleep(0.05)
        assert rej["position_out_of_range"] == 2
        assert rej["position_not_from_autopilot"] == 1
        assert rej["position_out_of_order"] == 2
        assert h.service.stats.decisions == 2


@pytest.mark.parametrize("learned", [False, True], ids=["configured-id", "learned-id"])
async def test_foreign_heartbeat_claiming_guided_is_not_obeyed(learned: bool) -> None:
    """A HEARTBEAT from system 99 claiming armed + GUIDED must not start the commanding
    while the vehicle's own autopilot says LOITER."""
    cfg = harness.make_config(**({"mavlink.system_id": None} if learned else {}))
    async with companion(cfg) as (h, v):
        v.heartbeat(mode=mc.PLANE_MODE_LOITER)
        for k in range(4):
            v.heartbeat(sysid=99)  # another vehicle (or a spoofer) says GUIDED, armed
            v.heartbeat(comp=2)  # another component of the vehicle says so too
            v.heartbeat(type=mc.MAV_TYPE_GCS)  # and a "GCS" on the autopilot's component
            v.heartbeat(autopilot=mc.MAV_AUTOPILOT_INVALID)
            v.step(k * 1000)
            assert await h.reported(k * 1000)
        await asyncio.sleep(0.2)
        assert h.stamps == set() and h.service.stats.commands == 0
        assert h.service.stats.rejected["foreign_system"] == 4
        assert h.service.vehicle.vehicle_id == site.SYS
        assert h.service.mode == "IDLE"
        v.heartbeat()  # the vehicle's own autopilot switches to GUIDED: now we command
        v.step(4000)
        assert await h.decided(4000)


async def test_first_heartbeat_from_a_gcs_or_system_0_is_not_the_vehicle() -> None:
    cfg = harness.make_config(**{"mavlink.system_id": None})
    async with companion(cfg) as (h, v):
        v.heartbeat(sysid=255, comp=190, type=mc.MAV_TYPE_GCS,
                    autopilot=mc.MAV_AUTOPILOT_INVALID)
        v.heartbeat(sysid=0)
        await asyncio.sleep(0.1)
        assert h.service.vehicle.vehicle_id is None
        assert h.service.stats.rejected["bad_system_id"] == 1
        await _started(h, v)
        assert h.service.vehicle.vehicle_id == site.SYS


async def test_radar_and_zones_from_another_system_are_ignored() -> None:
    async with companion() as (h, v):
        await _started(h, v)
        v.radar(1000, sysid=99, range=50.0)
        v.zone(1000, Zone(9, 50.0, 50.0, 30.0, 60.0), sysid=99)
        v.position(1000)
        assert await h.decided(1000)
        assert h.service.stats.radar_fused == 1
        assert h.service.last_record.zones == ()
        assert h.service.stats.rejected["foreign_system"] == 2


async def test_which_components_are_listened_to() -> None:
    cfg = harness.make_config(**{"origin": None, "mavlink.home_wait_s": 30.0})
    async with companion(cfg) as (h, v):
        v.heartbeat()
        home = wire_frames.templates()["HOME_POSITION"][1]
        v.send("HOME_POSITION", {**home, "latitude": 0, "longitude": 0}, comp=ZONE_COMP)
        v.send("WIND", {"direction": 0.0, "speed": 30.0, "speed_z": 0.0}, comp=RADAR_COMP)
        await asyncio.sleep(0.05)
        assert h.service.vehicle.origin.frame is None  # not the autopilot's home
        assert h.service.vehicle.state.wind == (0.0, 0.0)
        v.send("HOME_POSITION", home)  # the autopilot's
        await asyncio.sleep(0.05)
        assert h.service.vehicle.origin.frame is not None
        # Radar from any component of the vehicle but our own.
        v.step(0)
        assert await h.decided(0)
        for k, comp in enumerate((1, 26, 154, 191), start=1):
            v.radar(k * 1000, comp=comp)
            v.position(k * 1000)
            assert await h.decided(k * 1000)
        assert h.service.stats.radar_fused == 4
        ack = wire_frames.templates()["COMMAND_ACK"][1]
        v.send("COMMAND_ACK", {**ack, "command": 400, "result": 4})  # not a command of ours
        v.send("COMMAND_ACK", {**ack, "result": 4, "target_component": 190})  # not for us
        v.send("MISSION_COUNT", {**wire_frames.templates()["MISSION_COUNT"][1],
                                 "target_component": 190})
        await asyncio.sleep(0.05)
        rej = h.service.stats.rejected
        assert rej["own_identity"] == 1
        assert rej["home_position_not_from_autopilot"] == 1
        assert rej["wind_not_from_autopilot"] == 1
        assert rej["command_ack_not_ours"] == 1
        assert rej["not_for_us"] == 2


# -- the wire ------------------------------------------------------------------------------


def _bad_datagrams(good: bytes) -> list[tuple[bytes, str]]:
    flipped = bytearray(good)
    flipped[12] ^= 0x10
    unknown = wire_frames.build_frame(60_000, b"\x01\x02\x03")
    lie = bytearray(good)
    lie[1] = 200
    return [
        (good[:5], "truncated"),
        (good[:-3], "truncated"),
        (bytes(flipped), "bad_crc"),
        (good[:-2] + bytes([good[-2] ^ 1, good[-1]]), "bad_crc"),
        (unknown, "unknown_id"),
        (bytes(lie), "truncated"),
        (bytes([good[0], good[1], 0x04]) + good[3:], "bad_incompat_flags"),
        (b"hello, autopilot", "bad_prefix"),
    ]


async def test_bad_frames_on_the_wire_are_counted_and_the_loop_goes_on() -> None:
    async with companion() as (h, v):
        await _started(h, v)
        spare = FakeAutopilot.on_wire()  # its frames kept, not sent
        spare.radar(1000)
        (good,) = spare.take()
        cases = _bad_datagrams(good)
        for datagram, _ in cases:
            h.link.feed(datagram)
        v.position(1000)
        assert await h.decided(1000)
        rej = h.link.stats.rejected
        for reason in {r for _, r in cases}:
            assert rej[reason] >= sum(1 for _, r in cases if r == reason), (reason, rej)
        assert h.service.stats.radar_fused == 1


# -- floods --------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["radar", "zones", "adsb", "acks", "heartbeats", "garbage"])
async def test_floods_are_survived(kind: str) -> None:
    async with companion() as (h, v):
        await _started(h, v)
        n = 6000  # more than the link's 4096-message queue
        adsb = wire_frames.templates()["ADSB_VEHICLE"][1]
        ack = wire_frames.templates()["COMMAND_ACK"][1]
        for i in range(n):
            if kind == "radar":
                v.radar(900 + i % 100)
            elif kind == "zones":
                z = Zone(i & 0xFFFF, 100.0 + i % 300, -200.0 + i % 400, 20.0, 40.0)
                v.zone(900, z)
            elif kind == "adsb":
                v.send("ADSB_VEHICLE", {**adsb, "ICAO_address": i})
            elif kind == "acks":
                v.send("COMMAND_ACK", {**ack, "command": mc.MAV_CMD_SET_MESSAGE_INTERVAL,
                                       "result": i % 256})
            elif kind == "heartbeats":
                v.heartbeat(sysid=2 + i % 200)
            else:
                h.link.feed(struct.pack("<B", 0xFD) + bytes(40))
            if i % 1000 == 999:
                await asyncio.sleep(0)  # the reader gets a turn now and then
        v.heartbeat()
        # Zones flooded all around the aircraft leave no fallback the shield can verify,
        # so it sends no bank (an unverified command never goes out): the decisions
        # are made, and not commanded.
        made = h.reported if kind in ("zones", "adsb") else h.decided
        v.step(1000)
        assert await made(1000, timeout=15)
        v.step(2000)
        assert await made(2000, timeout=15)
        stats = h.service.stats
        assert len(stats.rejected) <= 257
        rec = h.service.last_record
        assert len(rec.zones) <= MAX_LIVE_ZONES
        if kind in ("zones", "adsb"):
            assert stats.rejected["zone_overflow"] > 0
        if kind == "garbage":
            assert sum(h.link.stats.rejected.values()) >= n


# -- config, scenario and key-file errors -------------------------------------------------------


def _env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), e.get("PYTHONPATH")) if p)
    return e


def _write(path: Path, text: str, mode: int = 0o600) -> Path:
    path.write_text(text)
    os.chmod(path, mode)
    return path


def _error_cases(tmp: Path) -> list[tuple[list[str], list[str]]]:
    """(argv after ``python -m``, words the one error line must contain)."""
    good_key = _write(tmp / "ok.key", "00" * 32 + "\n")
    two_lines = _write(tmp / "two.key", "one\ntwo\n")
    cfg_missing_key = _write(tmp / "nokey.yaml", "mavlink:\n  signing:\n    key_file: "
                             f"{tmp / 'missing.key'}\n    require: true\n")
    cfg_two_lines = _write(tmp / "twokey.yaml",
                           f"mavlink:\n  signing:\n    key_file: {two_lines}\n")
    cfg_require = _write(tmp / "require.yaml", "mavlink:\n  signing:\n    require: true\n")
    cfg_bad_type = _write(tmp / "badtype.yaml", "vehicle:\n  bank_max_deg: steep\n")
    cfg_bad_range = _write(tmp / "badrange.yaml", "vehicle:\n  bank_max_deg: 120\n")
    scn_bad = _write(tmp / "scn.yaml", "name: x\nduration_s: -5\n")
    scn_yaml = _write(tmp / "broken.yaml", "name: [unclosed\n")
    url = ["--mavlink", "udpout:127.0.0.1:9", "--log-dir", str(tmp / "logs")]
    return [
        (["companion", *url, "--config", str(cfg_missing_key)], ["missing.key"]),
        (["companion", *url, "--config", str(cfg_two_lines)], ["two.key", "one non-empty line"]),
        (["companion", *url, "--config", str(cfg_require)],
         ["require.yaml", "mavlink.signing.require"]),
        (["companion", *url, "--config", str(cfg_bad_type)],
         ["badtype.yaml", "vehicle.bank_max_deg"]),
        (["companion", *url, "--config", str(cfg_bad_range)],
         ["badrange.yaml", "vehicle.bank_max_deg"]),
        (["companion", *url, "--config", str(tmp / "absent.yaml")], ["absent.yaml"]),
        (["sim_autopilot", "--scenario", str(scn_bad)], ["scn.yaml"]),
        (["sim_autopilot", "--scenario", str(scn_yaml)], ["broken.yaml", "line"]),
        (["sim_autopilot", "--signing-key", str(two_lines)], ["two.key"]),
        (["sim_autopilot", "--signing-key", str(tmp / "gone.key")], ["gone.key"]),
        (["sim_autopilot", "--require-signing"], ["--signing-key"]),
        (["sim_autopilot", "--signing-key", str(good_key), "--system-id", "0"], ["--system-id"]),
    ]


@pytest.mark.timeout(120)
def test_config_scenario_and_key_errors_exit_2_with_one_line(tmp_path: Path) -> None:
    procs = []
    for argv, words in _error_cases(tmp_path):
        p = subprocess.Popen([sys.executable, "-m", *argv], cwd=tmp_path, env=_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append((argv, words, p))
    for argv, words, p in procs:
        out, err = p.communicate(timeout=60)
        lines = [line for line in err.splitlines() if line.strip()]
        assert p.returncode == 2, (argv, err)
        assert len(lines) == 1, (argv, err)
        assert "Traceback" not in err and out == "", (argv, err)
        for w in words:
            assert w in lines[0], (argv, w, lines[0])
    assert not (tmp_path / "logs").exists()  # nothing written for a run that never started
