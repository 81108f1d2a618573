"""Synthetic run logs for the report's tests: decision records and a field-like tlog."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.messages import attitude_target_fields
from companion.mavlink.tlog import TlogWriter

FRAME = LocalFrame(47.397742, 8.545594, 488.0)


def record(t: float, *, mode: str = "TRACK", commanded: bool = True, north: float = 0.0,
           east: float | None = None, target: bool = True, zones: Iterable[dict[str, Any]] = (),
           notes: Iterable[str] = (), bank_deg: float = 10.0) -> dict[str, Any]:
    """One decision record as ``decisions.jsonl`` holds it (a UAV flying east at 20 m/s,
    a target driving east at 10 m/s from 300 m north)."""
    east = 20.0 * t if east is None else east
    est = None
    if target:
        est = {"time": t, "mean": [300.0, 10.0 * t, 0.0, 10.0],
               "cov": [[4.0, 1.0, 0.0, 0.0], [1.0, 9.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                       [0.0, 0.0, 0.0, 1.0]], "stale": False}
    return {"time": t, "mode": mode, "policy_mode": mode, "commanded": commanded,
            "uav": {"north": north, "east": east, "speed": 20.0, "course_deg": 90.0,
                    "altitude_m": 608.0},
            "target": est, "obstacles": list(zones),
            "control": {"accel": 0.0, "bank_deg": bank_deg}, "airspeed_cmd": 20.0,
            "objective": 1.0, "info_gain": 1.0, "decision_time_s": 0.004,
            "threats": [], "notes": list(notes)}


def zone(zid: int = 1, north: float = 100.0, east: float = 200.0, **extra: Any
         ) -> dict[str, Any]:
    return {"id": zid, "north": north, "east": east, "r_nofly": 30.0, "r_danger": 60.0,
            "vel_north": 0.0, "vel_east": 0.0, "minor_ratio": 1.0, "orientation_deg": 0.0,
            "time": 0.0, **extra}


def write_decisions(run: Path, records: Iterable[dict[str, Any]]) -> Path:
    run.mkdir(parents=True, exist_ok=True)
    path = run / "decisions.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def write_field_tlog(run: Path, seconds: int = 30, *, attitude: bool = True,
                     heartbeat_gap: tuple[int, int] | None = (10, 16)) -> Path:
    """A real-time tlog as beside ArduPlane: 10 Hz positions (and ATTITUDE, VFR_HUD),
    1 Hz heartbeats of both (the autopilot's silent over ``heartbeat_gap`` s), the
    companion's bank and speed commands, STATUSTEXTs and a refused command."""
    run.mkdir(parents=True, exist_ok=True)
    path = run / "mavlink.tlog"
    ap, comp = Codec(1, mc.MAV_COMP_ID_AUTOPILOT1), Codec(1, mc.MAV_COMP_ID_ONBOARD_COMPUTER)
    tlog = TlogWriter(path)
    wall0 = 1_700_000_000.0
    hb = {"type": mc.MAV_TYPE_FIXED_WING, "autopilot": 3, "base_mode": 153,
          "custom_mode": mc.PLANE_MODE_GUIDED, "system_status": 4, "mavlink_version": 3}
    lat, lon, _ = FRAME.to_geodetic(0.0, 0.0, 0.0)

    frames: list[tuple[float, int, bytes]] = []

    def put(codec: Codec, name: str, when: float, **fields: Any) -> None:
        frames.append((when, len(frames), codec.encode(name, fields)))

    put(comp, "STATUSTEXT", 0.0, severity=6, text="policy=constrained", id=0, chunk_seq=0)
    for k in range(seconds * 10):
        t = k / 10.0
        ms = int(t * 1000)
        gap = heartbeat_gap is not None and heartbeat_gap[0] <= t < heartbeat_gap[1]
        if k % 10 == 0:
            if not gap:
                put(ap, "HEARTBEAT", t, **hb)
            put(comp, "HEARTBEAT", t, type=mc.MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot=mc.MAV_AUTOPILOT_INVALID, base_mode=0, custom_mode=0,
                system_status=4, mavlink_version=3)
        put(ap, "GLOBAL_POSITION_INT", t, time_boot_ms=ms, lat=int(lat * 1e7),
            lon=int(lon * 1e7), alt=608000, relative_alt=120000, vx=0, vy=2000, vz=0,
            hdg=9000)
        if attitude:
            put(ap, "ATTITUDE", t, time_boot_ms=ms, roll=math.radians(8.0), pitch=0.0,
                yaw=1.57, rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0)
        put(ap, "VFR_HUD", t, airspeed=19.5, groundspeed=20.0, heading=90, throttle=50,
            alt=120.0, climb=0.0)
        fields = attitude_target_fields(math.radians(10.0), (ms // 1000) * 1000)
        put(comp, "SET_ATTITUDE_TARGET", t, target_system=1, target_component=1, **fields)
        if k % 10 == 0:
            put(comp, "COMMAND_INT", t, target_system=1, target_component=1, frame=0,
                command=mc.MAV_CMD_GUIDED_CHANGE_SPEED, current=0, autocontinue=0,
                param1=0.0, param2=20.0, param3=1.0, param4=0.0, x=0, y=0, z=0.0)
    put(comp, "STATUSTEXT", 0.1, severity=5, text="TRACK", id=0, chunk_seq=0)
    put(comp, "STATUSTEXT", 20.0, severity=5, text="IDLE: not GUIDED (FBWA)", id=0,
        chunk_seq=0)
    put(ap, "COMMAND_ACK", 1.0, command=mc.MAV_CMD_GUIDED_CHANGE_SPEED,
        result=mc.MAV_RESULT_DENIED, progress=0, result_param2=0, target_system=1,
        target_component=191)
    for when, _, frame in sorted(frames):
        tlog.write(frame, wall0 + when)
    tlog.close()
    return path


def field_records(seconds: int = 30) -> list[dict[str, Any]]:
    """Decisions of the field tlog: TRACK, then stand-down from 20 s (not GUIDED)."""
    return [record(float(t), commanded=t < 20, mode="TRACK" if t < 20 else "IDLE")
            for t in range(seconds)]
