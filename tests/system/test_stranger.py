"""A stranger who speaks first must not own the companion (real processes, 127.0.0.1).

The companion listens on ``udpin``; a stranger floods its port for 12 s (garbage,
garbled frames, valid-CRC frames of several system ids and, first of all, an ArduPilot
fixed-wing GUIDED heartbeat of system 42); the sim starts half a second into the flood
and flies the reference scenario in lockstep (``sim_autopilot/testing/stranger.py``). The
companion must fly it as if nobody else were there; with ``mavlink.system_id`` pinned,
the stranger's heartbeat is not even a candidate's.
"""

from __future__ import annotations

import asyncio
import re
from pathlib import Path

import pytest

from sim_autopilot.testing.rig import Clock
from sim_autopilot.testing.stranger import STRANGER_SYSTEM, run_stranger

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(400)]
BANK_LIMIT_DEG = 35.0


def _flies_undisturbed(tmp_path: Path, *, pin_system: bool) -> str:
    """Run the case; assert the outcome the issue asks for; the companion's log."""
    out = asyncio.run(run_stranger(tmp_path, clock=Clock(lockstep=True), pin_system=pin_system))
    log = (tmp_path / "companion.log").read_text(errors="replace")
    assert out.summary is not None, (tmp_path / "sim.log").read_text()[-3000:]
    s = out.summary
    assert out.checks["companion_alive"] and out.checks["companion_exit"] == 0, log[-3000:]
    assert out.checks["flood"]["sent"] > 5000  # the flood did happen, for 12 s
    assert s["decisions_applied"] >= 140, log[-3000:]
    assert s["nofly_waypoints"] == 0
    assert s["max_abs_bank_deg_applied"] <= BANK_LIMIT_DEG + 1e-4
    stranger = f"127.0.0.1:{out.checks['flood']['port']}"
    assert f"locked onto {stranger}" not in log
    assert re.search(r"locked onto 127\.0\.0\.1:\d+: system 1,", log), log[-3000:]
    assert f"vehicle system id {STRANGER_SYSTEM} " not in log
    final = re.findall(r"companion stopped: .* link rejected (\{.*\})", log)
    assert final and "foreign_peer" in final[-1]  # the flood was seen, and refused
    return log


def test_a_stranger_flooding_first_does_not_own_the_companion(tmp_path: Path) -> None:
    log = _flies_undisturbed(tmp_path, pin_system=False)
    assert re.search(r"peer 127\.0\.0\.1:\d+ refused: (mostly_unparsed|several_systems)", log)


def test_with_a_pinned_system_id_the_strangers_heartbeat_is_ignored(tmp_path: Path) -> None:
    log = _flies_undisturbed(tmp_path, pin_system=True)
    assert f"(system {STRANGER_SYSTEM})" not in log  # never even a provisional peer
    assert "provisional peer" in log and "(system 1)" in log
