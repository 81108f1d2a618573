"""The decision loop's rules (companion/loop.py): the service's path (the policy in a
worker thread) commands nothing once the pilot took back control meanwhile; a fault is
reported as an ERROR, again after a recovery; only the radar due by the decision's
instant is fused; a broken sink is logged by name; leaving AVOID is announced once
settled, counted from the last AVOID."""

from __future__ import annotations

import logging
import math
from typing import Any

import pytest

from companion.decision_log import DecisionRecord
from companion.estimation import TrackerConfig
from companion.guidance import GuidanceConfig
from companion.loop import DecisionLoop, ModeAnnouncer
from companion.step import DecisionStep
from companion.testing.ports import RecordingPort, radar_fix
from companion.testing.site import PAPER_LIMITS
from companion.types import Decision, Mode, UAVState
from companion.vehicle import Authority, StateSample
from companion.vehicle.port import Severity

UAV = UAVState(0.0, 0.0, 20.0, math.pi / 2)


def make_loop(sinks: tuple[Any, ...] = ()) -> tuple[RecordingPort, DecisionLoop]:
    config = GuidanceConfig(limits=PAPER_LIMITS,
                            tracker=TrackerConfig(stale_after_s=1.0, lost_after_s=15.0)
                            ).with_guidance(policy="hierarchical")
    port = RecordingPort()
    return port, DecisionLoop(DecisionStep(config), port, sinks=sinks)


def sample(t_ms: int) -> StateSample:
    return StateSample(t_ms, UAV, 120.0)


async def test_the_async_cycle_fuses_decides_and_commands() -> None:
    port, loop = make_loop()
    port.fixes.append(radar_fix(1000, UAV, (0.0, 100.0)))
    rec = await loop.cycle_async(sample(1000))
    assert loop.step.stats.radar_fused == 1 and rec.estimate is not None
    assert rec.time == 1.0 and rec.commanded
    names = port.names()
    assert names.index("airspeed") == names.index("bank") - 1  # the speed of the turn first
    assert port.of("bank") == [(rec.control.bank, 1000)]


async def test_the_async_cycle_reads_the_authority_again_after_the_policy() -> None:
    """The pilot switches out of GUIDED while the policy runs: nothing is commanded."""
    port, loop = make_loop()
    decide = loop.step.core.decide

    def pilot_takes_over(t: float, uav: UAVState, zones: Any) -> Decision:
        port.auth = Authority(False, "not GUIDED (FBWA)")
        return decide(t, uav, zones)

    loop.step.core.decide = pilot_takes_over  # type: ignore[method-assign]
    rec = await loop.cycle_async(sample(0))
    assert not rec.commanded and "bank" not in port.names()
    assert port.names()[-1] == "release"
    assert port.statuses()[-1] == "IDLE: not GUIDED (FBWA)"


def test_a_fault_is_an_error_reported_once_and_again_after_a_recovery() -> None:
    port, loop = make_loop()
    decide = loop.step.core.decide
    failing = {0, 1000, 3000}

    def sometimes(t: float, uav: UAVState, zones: Any) -> Decision:
        if round(t * 1000) in failing:
            raise RuntimeError("boom")
        return decide(t, uav, zones)

    loop.step.core.decide = sometimes  # type: ignore[method-assign]
    for t_ms in (0, 1000, 2000, 3000):
        loop.cycle(sample(t_ms))
    faults = [(text, sev) for text, sev in zip(port.statuses(), port.severities, strict=True)
              if text.startswith("FAULT")]
    assert faults == [("FAULT decision failed: RuntimeError", Severity.ERROR)] * 2


def test_only_the_radar_due_by_the_decision_instant_is_fused() -> None:
    port, loop = make_loop()
    port.fixes.append(radar_fix(1001, UAV, (0.0, 100.0)))  # 1 ms after the instant
    loop.cycle(sample(1000))
    assert loop.step.stats.radar_fused == 0 and len(port.fixes) == 1
    loop.cycle(sample(2000))
    assert loop.step.stats.radar_fused == 1


def test_the_last_record_is_kept_for_the_status_line() -> None:
    _, loop = make_loop()
    rec = loop.cycle(sample(0))
    assert loop.last_record is rec


def test_a_broken_sink_is_logged_by_name(caplog: pytest.LogCaptureFixture) -> None:
    def broken_display(record: DecisionRecord) -> None:
        raise OSError("gone")

    _, loop = make_loop(sinks=(broken_display,))
    caplog.set_level(logging.ERROR, "companion.loop")
    loop.cycle(sample(0))
    (rec,) = caplog.records
    assert rec.getMessage() == f"decision sink {broken_display!r} failed"
    assert rec.exc_info and rec.exc_info[0] is OSError


def test_leaving_avoid_is_announced_after_settle_updates_counted_from_the_last_avoid(
        ) -> None:
    port = RecordingPort()
    ann = ModeAnnouncer(port, settle=3)
    for mode in (Mode.TRACK, Mode.AVOID, Mode.TRACK, Mode.AVOID):
        ann.update(mode)
    assert port.statuses() == ["TRACK", "AVOID"]
    assert not ann.update(Mode.TRACK) and not ann.update(Mode.TRACK)  # 2 of 3
    assert port.statuses() == ["TRACK", "AVOID"]
    assert ann.update(Mode.TRACK)
    assert port.statuses() == ["TRACK", "AVOID", "TRACK"]


def test_a_repeated_mode_sends_nothing() -> None:
    port = RecordingPort()
    ann = ModeAnnouncer(port)
    assert ann.update(Mode.TRACK)
    assert not ann.update(Mode.TRACK)
    assert port.statuses() == ["TRACK"]

