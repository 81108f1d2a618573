"""Per-run log directory: one JSON line per decision, and where the tlog goes.

``<log-dir>/<UTC timestamp>/decisions.jsonl`` holds one object per decision (time,
mode, UAV state, target estimate mean and covariance, obstacles in view, control,
objective, information gain, decision time), flushed every cycle so a crash or a
power cut loses at most the cycle in flight. A log directory that cannot be written
costs one warning: flying goes on without logs.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Any

from companion.types import Control, TargetEstimate, UAVState, Zone

log = logging.getLogger(__name__)

__all__ = ["DecisionLog", "DecisionRecord", "make_run_dir", "read_decisions", "zone_to_json"]

DECISIONS_FILE = "decisions.jsonl"
TLOG_FILE = "mavlink.tlog"


@dataclass(frozen=True, slots=True)
class DecisionRecord:
    """What one decision cycle saw and did (the service emits it to its sinks)."""

    time: float  # autopilot time of the state decided on, s
    mode: str  # TRACK / AVOID / COAST / IDLE, as announced
    policy_mode: str  # what the policy itself reported
    commanded: bool  # whether the setpoints went to the autopilot
    uav: UAVState
    altitude_m: float
    estimate: TargetEstimate | None
    zones: tuple[Zone, ...]
    control: Control  # clamped, as sent (or as it would have been sent)
    airspeed_cmd: float
    objective: float
    info_gain: float
    decision_time_s: float
    threats: tuple[int, ...] = ()
    notes: tuple[str, ...] = field(default_factory=tuple)
    #: The shield's verdict ("verified", "overridden", "fell back", "released"; "" off).
    shield: str = ""

    @property
    def range_to_estimate(self) -> float:
        """Distance from the UAV to the estimated target position (nan without a track)."""
        if self.estimate is None:
            return math.nan
        d = self.estimate.position - self.uav.position
        return float(math.hypot(float(d[0]), float(d[1])))


def _num(x: float) -> float | None:
    """JSON has no NaN/inf: write them as null."""
    x = float(x)
    return x if math.isfinite(x) else None


def zone_to_json(z: Zone) -> dict[str, Any]:
    """A zone as JSON, the one schema of the decision log and the campaign's runs: a
    circle or an ellipse by its centre and radii; a fence polygon also by its absolute
    (north, east) ``vertices`` and whether it is the ``inclusion`` fence
    (:func:`companion.plotting.add_zone` draws it from them)."""
    out: dict[str, Any] = {
        "id": z.zone_id,
        "north": _num(z.north),
        "east": _num(z.east),
        "r_nofly": _num(z.r_nofly),
        "r_danger": _num(z.r_danger),
        "vel_north": _num(z.vel_north),
        "vel_east": _num(z.vel_east),
        "minor_ratio": _num(z.minor_ratio),
        "orientation_deg": _num(math.degrees(z.orientation)),
        "time": _num(z.time),
    }
    if z.kind == "polygon":
        out["vertices"] = [[_num(n), _num(e)] for n, e in z.outline()]
        out["inclusion"] = z.inclusion
    return out


def record_to_json(rec: DecisionRecord) -> dict[str, Any]:
    """The JSON object of one decision (stable keys; documented in docs/field-config.md)."""
    est: dict[str, Any] | None = None
    if rec.estimate is not None:
        est = {
            "time": _num(rec.estimate.time),
            "mean": [_num(v) for v in rec.estimate.mean],
            "cov": [[_num(v) for v in row] for row in rec.estimate.cov],
            "stale": bool(rec.estimate.stale),
        }
    return {
        "time": _num(rec.time),
        "mode": rec.mode,
        "policy_mode": rec.policy_mode,
        "commanded": rec.commanded,
        "uav": {
            "north": _num(rec.uav.north),
            "east": _num(rec.uav.east),
            "speed": _num(rec.uav.speed),
            "course_deg": _num(math.degrees(rec.uav.course)),
            "altitude_m": _num(rec.altitude_m),
        },
        "target": est,
        "obstacles": [zone_to_json(z) for z in rec.zones],
        "control": {"accel": _num(rec.control.accel),
                    "bank_deg": _num(math.degrees(rec.control.bank))},
        "airspeed_cmd": _num(rec.airspeed_cmd),
        "objective": _num(rec.objective),
        "info_gain": _num(rec.info_gain),
        "decision_time_s": _num(rec.decision_time_s),
        "threats": list(rec.threats),
        "notes": list(rec.notes),
        "shield": rec.shield,
    }


def make_run_dir(log_dir: str | os.PathLike[str], now: datetime | None = None) -> Path:
    """Create ``<log_dir>/<UTC timestamp>/`` (suffixed ``-1``, ``-2``... if taken)."""
    stamp = (now or datetime.now(timezone.utc)).strftime("%Y%m%dT%H%M%SZ")
    root = Path(log_dir)
    root.mkdir(parents=True, exist_ok=True)
    for i in range(1000):
        cand = root / (stamp if i == 0 else f"{stamp}-{i}")
        try:
            cand.mkdir()
        except FileExistsError:
            continue
        return cand
    raise OSError(f"no free run directory under {root}")


class DecisionLog:
    """The run's log directory; a decision sink writing ``decisions.jsonl``.

    Never raises on I/O: the first failure logs one warning and disables the log.
    """

    def __init__(self, log_dir: str | os.PathLike[str] | None, *, decisions: bool = True,
                 fsync: bool = False) -> None:
        self.run_dir: Path | None = None
        self._file: IO[str] | None = None
        self._fsync = fsync
        self._failed = False
        self.written = 0
        if log_dir is None:
            return
        try:
            self.run_dir = make_run_dir(log_dir)
            if decisions:
                self._file = open(self.run_dir / DECISIONS_FILE, "a", encoding="utf-8")  # noqa: SIM115
        except OSError as exc:
            self._fail(f"cannot create the log directory under {os.fspath(log_dir)}: {exc}")
            self.run_dir = None
        else:
            log.info("logging this run to %s", self.run_dir)

    @property
    def tlog_path(self) -> Path | None:
        """Where the MAVLink tlog of this run goes (None without a log directory)."""
        return None if self.run_dir is None else self.run_dir / TLOG_FILE

    @property
    def decisions_path(self) -> Path | None:
        return None if self.run_dir is None else self.run_dir / DECISIONS_FILE

    def _fail(self, why: str) -> None:
        if not self._failed:
            log.warning("%s; carrying on without a decision log", why)
        self._failed = True
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.close()
            self._file = None

    def __call__(self, record: DecisionRecord) -> None:
        """Append one decision and flush it (the service calls this every cycle)."""
        if self._file is None:
            return
        try:
            self._file.write(json.dumps(record_to_json(record), allow_nan=False) + "\n")
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
            self.written += 1
        except (OSError, ValueError) as exc:
            self._fail(f"cannot write {self.decisions_path}: {exc}")

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            except OSError as exc:
                log.warning("closing %s failed: %s", self.decisions_path, exc)
            self._file = None


def read_decisions(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The decision objects of a ``decisions.jsonl`` (a torn last line is skipped)."""
    out: list[dict[str, Any]] = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                log.debug("skipping a torn line in %s", path)
    return out
