"""The decision log and the tlog survive SIGKILL; an unwritable or full log directory
costs a warning, and the flying goes on.

Real processes on 127.0.0.1 (the sim autopilot in lockstep on a shortened reference
scenario, the companion beside it):

* SIGKILL of a running companion: every line of ``decisions.jsonl`` but possibly the
  last parses, the tlog reads record by record up to at most a truncated last frame,
  and at most the cycle in flight is missing (the sim applied no decision the log
  does not hold, but possibly the last).
* ``--log-dir`` under a regular file (root ignores chmod, so a permission bit would
  not stop it): one warning, no logs, every decision still applied.
* A full disk (``/dev/full`` as the decisions file and the tlog, in-process): one
  warning each, every decision still applied.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import random
import signal
import struct
import time
from pathlib import Path

import pytest

from companion.config import load_config
from companion.mavlink.codec import Codec
from companion.mavlink.tlog import read_tlog
from sim_autopilot.testing.processes import ProcessLoop

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(120)]


def _loop(tmp: Path, steps: int, *, log_dir: Path | None, companion: bool = True,
          decision_timeout: float = 5.0) -> ProcessLoop:
    """The sim (lockstep, seed 2, ``steps`` s of the reference) and the companion."""
    return ProcessLoop(tmp, duration_s=steps, seed=2, companion=companion, log_dir=log_dir,
                       sim_args=["--decision-timeout", str(decision_timeout),
                                 "--connect-timeout", "40", "--settle-time", "0.5"])


def _tlog_records(path: Path) -> tuple[list[bytes], bytes]:
    """The complete (stamp + frame) records of a tlog, and the incomplete tail."""
    data = path.read_bytes()
    pos, out = 0, []
    while pos < len(data):
        start = pos + 8
        if start + 3 > len(data):
            break
        magic = data[start]
        assert magic in (0xFD, 0xFE), f"bad record at byte {pos}"
        if magic == 0xFD:
            total = 12 + data[start + 1] + (13 if data[start + 2] & 1 else 0)
        else:
            total = 8 + data[start + 1]
        if start + total > len(data):
            break
        out.append(data[pos:start + total])
        pos = start + total
    return out, data[pos:]


def test_decision_log_and_tlog_survive_sigkill(tmp_path: Path,
                                               loops: list[ProcessLoop]) -> None:
    loop = _loop(tmp_path, 30, log_dir=tmp_path / "logs", decision_timeout=0.3)
    loops.append(loop)
    assert loop.companion is not None
    deadline = time.monotonic() + 60
    decisions: Path | None = None
    while time.monotonic() < deadline:
        runs = list((tmp_path / "logs").glob("*/decisions.jsonl"))
        if runs and runs[0].read_bytes().count(b"\n") >= 8:
            decisions = runs[0]
            break
        time.sleep(0.01)
    assert decisions is not None, loop.log("companion")
    time.sleep(random.Random(7).uniform(0.0, 0.04))  # somewhere inside a cycle
    loop.companion.send_signal(signal.SIGKILL)  # mid-run, no chance to flush or close
    assert loop.companion.wait(10) == -signal.SIGKILL
    summary = loop.sim_summary(60)

    # decisions.jsonl: every line but possibly the last is a whole JSON object.
    raw = decisions.read_bytes()
    lines = raw.split(b"\n")
    whole, tail = lines[:-1], lines[-1]  # tail: b"" unless the last write was torn
    rows = [json.loads(line) for line in whole]
    assert len(rows) >= 8
    if tail:
        with pytest.raises(json.JSONDecodeError):
            json.loads(tail)
    times = [r["time"] for r in rows]
    assert times == sorted(times) and len(set(times)) == len(times)
    # At most the cycle in flight is lost: the sim applied no decision the log lacks,
    # but possibly the last one (a decision the sim gave up waiting for is logged, not
    # applied: hence no lower bound here; the tlog check below bounds it from our side).
    assert summary["decisions_applied"] <= len(rows) + 1

    # The tlog: every record whole and decodable but possibly a truncated last one.
    tlog = decisions.with_name("mavlink.tlog")
    records, rest = _tlog_records(tlog)
    assert len(records) > 50
    codec = Codec(0, 0)
    for rec in records:
        (stamp,) = struct.unpack_from(">Q", rec)
        assert abs(stamp / 1e6 - time.time()) < 600
        assert len(codec.decode(rec[8:])) == 1, rec
    assert len(rest) < 8 + 280
    msgs = [m for _, m in read_tlog(tlog)]
    assert len(msgs) == len(records)
    # Every decision logged went out first (the setpoints are sent before the log line).
    sent = {m["time_boot_ms"] for m in msgs if m.name == "SET_ATTITUDE_TARGET"}
    logged = {round(r["time"] * 1000) for r in rows if r["commanded"]}
    assert logged <= sent and len(sent - logged) <= 1


def test_unwritable_log_dir_warns_and_flying_goes_on(tmp_path: Path,
                                                     loops: list[ProcessLoop]) -> None:
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a regular file where the log directory's parent should be\n")
    loop = _loop(tmp_path, 8, log_dir=blocker / "logs")
    loops.append(loop)
    summary = loop.sim_summary(60)
    assert loop.companion is not None
    loop.companion.send_signal(signal.SIGTERM)
    assert loop.companion.wait(20) == 0
    assert summary["decisions_applied"] == 8 and summary["decisions_missed"] == 0
    text = (tmp_path / "companion.log").read_text()
    warnings = [line for line in text.splitlines() if "WARNING" in line and "log" in line]
    assert len(warnings) == 1, text
    assert "carrying on without a decision log" in warnings[0]
    assert str(blocker) in warnings[0]
    assert blocker.read_text().startswith("a regular file")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
async def test_full_disk_warns_and_flying_goes_on(tmp_path: Path,
                                                  loops: list[ProcessLoop],
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    """Writes to /dev/full fail with ENOSPC: the companion (in-process) warns once per
    log and keeps deciding and commanding."""
    import companion.decision_log as dl
    from companion.service import run_companion

    monkeypatch.setattr(dl, "DECISIONS_FILE", "/dev/full")  # run_dir / "/dev/full"
    monkeypatch.setattr(dl, "TLOG_FILE", "/dev/full")
    steps = 6
    loop = _loop(tmp_path, steps, log_dir=None, companion=False)
    loops.append(loop)
    config = load_config(None, {**loop.overrides, "mavlink.url": f"udpout:127.0.0.1:{loop.port}",
                                "logging.dir": str(tmp_path / "logs")})
    stop = asyncio.Event()
    with caplog.at_level(logging.WARNING):
        task = asyncio.create_task(run_companion(config, stop=stop, install_signals=False))
        while loop.sim.poll() is None and not task.done():
            await asyncio.sleep(0.05)
        stop.set()
        run = await asyncio.wait_for(task, 20)
    summary = loop.sim_summary(10)
    assert summary["decisions_applied"] == steps and summary["decisions_missed"] == 0
    assert run.stats.commands == steps
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    decisions = [w for w in warned if "decision log" in w]
    tlog = [w for w in warned if "tlog" in w]
    assert len(decisions) == 1 and "No space left" in decisions[0], warned
    assert len(tlog) == 1 and "No space left" in tlog[0], warned
