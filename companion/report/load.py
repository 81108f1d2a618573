"""Read a run's logs for the report: the decision log, checked line by line, and the tlog.

Both logs are put on one time axis, the autopilot's clock (s): a decision carries the
autopilot time of the state it was made on, and a tlog message without a time of its
own (VFR_HUD, STATUSTEXT, COMMAND_ACK...) takes the latest ``time_boot_ms`` the
autopilot sent before it (GLOBAL_POSITION_INT, ATTITUDE). What cannot be read is
kept as a problem to show on the page, never raised: the report shows what is there.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from companion.decision_log import DECISIONS_FILE, TLOG_FILE
from companion.mavlink import constants as mc
from companion.mavlink.messages import quaternion_bank

log = logging.getLogger(__name__)

__all__ = ["FlightLog", "LogProblem", "TlogSeries", "find_run_dir", "load_flight",
           "read_decision_lines", "read_tlog_series"]

#: The sim autopilot's run summary (the demo writes it two levels above the run dir).
SUMMARY_FILE = "summary.json"


@dataclass(frozen=True, slots=True)
class LogProblem:
    """Something a log lacks or holds wrongly; ``bad_input`` ones make the exit code 2."""

    file: str
    text: str
    bad_input: bool = False

    def line(self) -> str:
        return f"{self.file}: {self.text}"


@dataclass(slots=True)
class TlogSeries:
    """What the report takes from a tlog, each on the autopilot clock (s)."""

    frames: int = 0
    start_wall: float = 0.0  # UNIX stamp of the first frame
    positions: list[float] = field(default_factory=list)  # GLOBAL_POSITION_INT times
    position_wall: list[float] = field(default_factory=list)  # their tlog (UNIX) stamps
    heartbeat_wall: list[float] = field(default_factory=list)  # the autopilot's, UNIX s
    companion_heartbeat_wall: list[float] = field(default_factory=list)
    attitude: list[tuple[float, float]] = field(default_factory=list)  # (t, roll rad)
    vfr_hud: list[tuple[float, float, float]] = field(default_factory=list)  # (t, as, gs)
    bank_targets: list[tuple[float, float]] = field(default_factory=list)  # (t, bank rad)
    speed_commands: list[tuple[float, float]] = field(default_factory=list)  # (t, airspeed)
    statustexts: list[tuple[float, int, str]] = field(default_factory=list)  # companion's
    refusals: Counter[str] = field(default_factory=Counter)  # "command N: result R"
    policies: list[tuple[float, str]] = field(default_factory=list)  # (t, announced)
    stopped_at: str | None = None  # why reading stopped early, if it did
    clock_restarts: int = 0


@dataclass(slots=True)
class FlightLog:
    """A run's logs as the report reads them."""

    run_dir: Path
    decisions: list[dict[str, Any]]
    tlog: TlogSeries | None
    problems: list[LogProblem]
    sim_summary: dict[str, Any] | None = None
    decisions_file: Path | None = None
    tlog_file: Path | None = None

    @property
    def policy(self) -> str | None:
        """The policies announced, in order ("hierarchical, constrained from 5.0 s")."""
        if self.tlog is None or not self.tlog.policies:
            return None
        first, *then = self.tlog.policies
        return ", ".join([first[1], *(f"{p} from {t:.1f} s" for t, p in then)])

    @property
    def bad_input(self) -> list[LogProblem]:
        return [p for p in self.problems if p.bad_input]

    @property
    def decision_period(self) -> float:
        """The median time between decisions (1 s when it cannot be told)."""
        ts = sorted(float(d["time"]) for d in self.decisions)
        steps = sorted(b - a for a, b in itertools.pairwise(ts) if b > a)
        return steps[len(steps) // 2] if steps else 1.0


def find_run_dir(path: str | os.PathLike[str]) -> Path:
    """The run directory ``path`` names: itself when it holds a decision log or a tlog,
    else its newest subdirectory (at most two levels down: ``logs/`` or a demo's
    ``--out``) that does. Raises FileNotFoundError naming ``path``."""
    root = Path(path)
    if not root.is_dir():
        raise FileNotFoundError(f"{os.fspath(path)}: no such directory")

    def is_run(p: Path) -> bool:
        return (p / DECISIONS_FILE).is_file() or (p / TLOG_FILE).is_file()

    if is_run(root):
        return root
    found = [p for p in root.glob("*") if p.is_dir() and is_run(p)]
    found += [p for p in root.glob("*/*") if p.is_dir() and is_run(p)]
    if not found:
        raise FileNotFoundError(f"{os.fspath(path)}: no {DECISIONS_FILE} or {TLOG_FILE} here "
                                "or in a run directory below")
    return max(found, key=lambda p: (p.name, p.stat().st_mtime))


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _record_problem(obj: Any) -> str | None:
    """Why a decoded line is not a decision record (None: it is one)."""
    if not isinstance(obj, dict):
        return "not a JSON object"
    if not _number(obj.get("time")):
        return "no numeric 'time'"
    uav = obj.get("uav")
    if not isinstance(uav, dict) or not (_number(uav.get("north")) and _number(uav.get("east"))):
        return "no 'uav' north/east"
    return None


def read_decision_lines(path: Path) -> tuple[list[dict[str, Any]], list[LogProblem]]:
    """The records of a ``decisions.jsonl`` and what was wrong with it.

    A bad line is skipped and reported as bad input, except a last line with no newline
    after it: the decision log flushes every cycle, so that is the cycle a crash or a
    power cut tore, which the page mentions without calling the log bad.
    """
    name = os.fspath(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        return [], [LogProblem(name, f"cannot read: {exc.strerror or exc}", True)]
    text = data.decode("utf-8", errors="replace")
    lines = text.split("\n")
    torn_last = not text.endswith("\n")
    records: list[dict[str, Any]] = []
    bad: list[int] = []
    torn = False
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
            why = _record_problem(obj)
        except json.JSONDecodeError:
            why = "not JSON"
        if why is None:
            records.append(obj)
        elif torn_last and i == len(lines):
            torn = True
        else:
            bad.append(i)
    problems: list[LogProblem] = []
    if bad:
        shown = ", ".join(str(n) for n in bad[:10]) + (" ..." if len(bad) > 10 else "")
        problems.append(LogProblem(name, f"{len(bad)} corrupt line(s) skipped (line {shown})",
                                   True))
    if torn:
        problems.append(LogProblem(name, "the last line was cut short (the run ended "
                                         "mid-write) and is left out"))
    if not records:
        problems.append(LogProblem(name, "no decision records", True))
    return records, problems


def _names(prefix: str) -> dict[int, str]:
    return {int(v): k for k, v in vars(mc).items()
            if k.startswith(prefix) and isinstance(v, int) and not isinstance(v, bool)}


_COMMANDS = _names("MAV_CMD_")
_RESULTS = _names("MAV_RESULT_")


def _refusal(command: int, result: int) -> str:
    """``"MAV_CMD_X (n): MAV_RESULT_Y"`` of a refused command."""
    return (f"{_COMMANDS.get(command, 'command')} ({command}): "
            f"{_RESULTS.get(result, f'result {result}')}")


def _autopilot_ids(messages: list[tuple[float, Any]]) -> tuple[int, int] | None:
    """(system, component) of the autopilot: the first heartbeat that is one."""
    for _, m in messages:
        if m.name == "HEARTBEAT" and int(m.get("autopilot", mc.MAV_AUTOPILOT_INVALID)) != (
                mc.MAV_AUTOPILOT_INVALID) and int(m.get("type", 0)) not in (
                mc.MAV_TYPE_GCS, mc.MAV_TYPE_ONBOARD_CONTROLLER):
            return m.src_system, m.src_component
    return None


def read_tlog_series(path: Path, companion_component: int = mc.MAV_COMP_ID_ONBOARD_COMPUTER
                     ) -> TlogSeries:
    """The report's series from a tlog (a bad record ends the reading; it is noted)."""
    from companion.mavlink.tlog import read_tlog

    stops: list[str] = []

    class _Catch(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            stops.append(record.getMessage())

    tlog_log = logging.getLogger("companion.mavlink.tlog")
    catch = _Catch(logging.WARNING)
    tlog_log.addHandler(catch)
    try:
        messages = list(read_tlog(path))
    finally:
        tlog_log.removeHandler(catch)
    out = TlogSeries(frames=len(messages), start_wall=messages[0][0] if messages else 0.0,
                     stopped_at=stops[0] if stops else None)
    ap = _autopilot_ids(messages) or (1, mc.MAV_COMP_ID_AUTOPILOT1)
    now: float | None = None
    last_ms = -1
    for wall, m in messages:
        ours = m.src_component == companion_component
        from_ap = (m.src_system, m.src_component) == ap
        if from_ap and m.name in ("GLOBAL_POSITION_INT", "ATTITUDE"):
            ms = int(m.get("time_boot_ms", 0))
            if ms + 2000 < last_ms:
                out.clock_restarts += 1
            last_ms = ms
            now = ms * 1e-3
        t = now if now is not None else 0.0
        name = m.name
        if from_ap:
            if name == "HEARTBEAT":
                out.heartbeat_wall.append(wall)
            elif name == "GLOBAL_POSITION_INT":
                out.positions.append(t)
                out.position_wall.append(wall)
            elif name == "ATTITUDE":
                out.attitude.append((t, float(m["roll"])))
            elif name == "VFR_HUD":
                out.vfr_hud.append((t, float(m["airspeed"]), float(m["groundspeed"])))
            elif name == "COMMAND_ACK" and int(m["result"]) not in (
                    mc.MAV_RESULT_ACCEPTED, mc.MAV_RESULT_IN_PROGRESS):
                out.refusals[_refusal(int(m["command"]), int(m["result"]))] += 1
        elif ours:
            if name == "HEARTBEAT":
                out.companion_heartbeat_wall.append(wall)
            elif name == "SET_ATTITUDE_TARGET":
                out.bank_targets.append((t, quaternion_bank(list(m["q"]))))
            elif name in ("COMMAND_INT", "COMMAND_LONG") and int(
                    m["command"]) == mc.MAV_CMD_GUIDED_CHANGE_SPEED:
                out.speed_commands.append((t, float(m["param2"])))
            elif name == "STATUSTEXT":
                text = str(m["text"]).rstrip("\x00")
                if text.startswith(mc.STATUSTEXT_POLICY_PREFIX):
                    name = text[len(mc.STATUSTEXT_POLICY_PREFIX):]
                    if not out.policies or out.policies[-1][1] != name:
                        out.policies.append((t, name))
                else:
                    out.statustexts.append((t, int(m["severity"]), text))
    return out


def _sim_summary(run_dir: Path) -> dict[str, Any] | None:
    """The sim autopilot's run summary, where a demo leaves it (``OUT/logs/<run>/``)."""
    for p in (run_dir, run_dir.parent, run_dir.parent.parent):
        f = p / SUMMARY_FILE
        if f.is_file():
            try:
                data = json.loads(f.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                return None
            ok = isinstance(data, dict) and "decisions_applied" in data
            return data if ok else None
    return None


def load_flight(path: str | os.PathLike[str]) -> FlightLog:
    """Everything the report shows from the run at ``path`` (see :func:`find_run_dir`)."""
    run_dir = find_run_dir(path)
    problems: list[LogProblem] = []
    decisions: list[dict[str, Any]] = []
    dfile = run_dir / DECISIONS_FILE
    if dfile.is_file():
        decisions, found = read_decision_lines(dfile)
        problems += found
    else:
        problems.append(LogProblem(os.fspath(dfile), "missing: no decision log (the "
                                   "trajectory, modes, estimate and decision times need it)",
                                   True))
    tfile = run_dir / TLOG_FILE
    tlog: TlogSeries | None = None
    if tfile.is_file():
        try:
            tlog = read_tlog_series(tfile)
        except OSError as exc:
            problems.append(LogProblem(os.fspath(tfile), f"cannot read: {exc.strerror or exc}"))
        else:
            if tlog.stopped_at:
                problems.append(LogProblem(os.fspath(tfile), "read up to a bad record: "
                                           + tlog.stopped_at.split(": ", 1)[-1]))
            if tlog.frames == 0:
                problems.append(LogProblem(os.fspath(tfile), "no MAVLink frames"))
    else:
        problems.append(LogProblem(os.fspath(tfile), "missing: no tlog (achieved bank and "
                                   "airspeed, announced reasons and link health need it)"))
    return FlightLog(run_dir, decisions, tlog, problems, _sim_summary(run_dir),
                     dfile if dfile.is_file() else None, tfile if tfile.is_file() else None)
