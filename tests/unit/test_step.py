"""The decision step and loop: every safety rule of companion/step.py, without a link."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from companion.decision_log import DecisionRecord
from companion.estimation import TrackerConfig
from companion.guidance import GuidanceConfig
from companion.guidance.fallback import FallbackSettings
from companion.loop import DecisionLoop
from companion.maths.airspeed import airspeed_setpoint
from companion.step import DecisionStep
from companion.testing.ports import RecordingPort, radar_fix
from companion.testing.site import PAPER_LIMITS
from companion.types import (
    Control,
    Decision,
    Mode,
    UAVState,
    Zone,
)
from companion.vehicle import Authority, Snapshot, StateSample

LIMITS = PAPER_LIMITS
UAV = UAVState(0.0, 0.0, 20.0, math.pi / 2)  # flying east at 20 m/s
GRANTED = Authority(True)


def make_step(policy: str = "hierarchical", lost_after_s: float = 15.0) -> DecisionStep:
    config = GuidanceConfig(limits=LIMITS,
                            tracker=TrackerConfig(stale_after_s=1.0, lost_after_s=lost_after_s)
                            ).with_guidance(policy=policy)
    return DecisionStep(config)


def sample(t_ms: int, uav: UAVState = UAV) -> StateSample:
    return StateSample(t_ms, uav, 120.0)


def track(step: DecisionStep, port: RecordingPort, loop: DecisionLoop,
          until_ms: int, target: tuple[float, float] = (0.0, 100.0)) -> DecisionRecord:
    """Fly decisions each second up to ``until_ms`` with a radar fix each time."""
    rec = None
    for t_ms in range(0, until_ms + 1, 1000):
        port.fixes.append(radar_fix(t_ms, UAV, target))
        rec = loop.cycle(sample(t_ms))
    assert rec is not None
    return rec


def tracked_then_silent(lost_after_s: float = 3.0) -> tuple[RecordingPort, DecisionLoop]:
    """A loop that tracked for 2 s (radar each second) and heard no radar since."""
    port = RecordingPort()
    step = make_step(lost_after_s=lost_after_s)
    loop = DecisionLoop(step, port)
    track(step, port, loop, 2000)
    return port, loop


class FixedDecisionStep(DecisionStep):
    """A step whose policy returns a fixed decision (or raises)."""

    def __init__(self, decision: Decision | Exception) -> None:
        super().__init__(GuidanceConfig(limits=LIMITS))
        self._fixed = decision

        def decide(t: float, uav: UAVState, zones: Any) -> Decision:
            if isinstance(self._fixed, Exception):
                raise self._fixed
            return self._fixed

        self.core.decide = decide  # type: ignore[method-assign]


def test_commands_go_out_airspeed_before_bank_with_the_decisions_stamp() -> None:
    port = RecordingPort()
    step = make_step()
    loop = DecisionLoop(step, port)
    track(step, port, loop, 3000)
    names = port.names()
    assert names.index("airspeed") < names.index("bank")
    assert port.of("bank")[-1][1] == 3000
    assert step.stats.commands == 4 and step.stats.radar_fused == 4


def test_nothing_is_commanded_without_authority() -> None:
    port = RecordingPort(Authority(False, "not GUIDED (LOITER)"))
    step = make_step()
    loop = DecisionLoop(step, port)
    rec = track(step, port, loop, 2000)
    assert "bank" not in port.names() and "airspeed" not in port.names()
    assert port.names().count("release") == 3
    assert rec.mode == Mode.IDLE and not rec.commanded
    assert port.statuses() == ["IDLE: not GUIDED (LOITER)"]  # announced once
    assert rec.estimate is not None  # still estimating
    assert step.stats.commands == 0


def test_authority_is_read_again_after_the_policy() -> None:
    """A hand-back to the pilot while the policy runs stops the command it produced."""
    port = RecordingPort()
    step = make_step()
    snap = Snapshot(sample(0), (), (0.0, 0.0), Authority(True))
    proposal = step.decide(snap)
    result = step.conclude(proposal, Authority(False, "not armed"))
    assert result.command is None and result.mode == Mode.IDLE
    assert result.reason == "not armed"
    del port


@pytest.mark.parametrize("control", [Control(9.0, math.radians(80.0)),
                                     Control(-9.0, -math.radians(80.0)),
                                     Control(math.nan, math.inf)])
def test_controls_are_clamped_before_they_are_sent(control: Control) -> None:
    decision = Decision(control, Mode.TRACK, 0.0, np.zeros((2, 5)))
    step = FixedDecisionStep(decision)
    port = RecordingPort()
    DecisionLoop(step, port).cycle(sample(0))
    (bank, _), = port.of("bank")
    (airspeed, ramp), = port.of("airspeed")
    assert abs(bank) <= LIMITS.bank_max
    assert LIMITS.speed_min <= airspeed <= LIMITS.speed_max
    assert 0.0 <= ramp <= LIMITS.accel_max
    if not math.isfinite(control.bank):
        assert bank == 0.0 and airspeed == UAV.speed  # non-finite: wings level, hold speed


def test_a_solver_failure_flies_level_and_reports_one_fault() -> None:
    step = FixedDecisionStep(RuntimeError("boom"))
    port = RecordingPort()
    loop = DecisionLoop(step, port)
    for t_ms in (0, 1000, 2000):
        rec = loop.cycle(sample(t_ms))
    banks = port.banks()
    assert banks == [0.0, 0.0, 0.0]
    assert rec.mode == Mode.IDLE and rec.notes == ("fault: wings level",)
    assert port.statuses().count("FAULT decision failed: RuntimeError") == 1
    assert step.stats.faults == 3


def test_a_failing_sink_does_not_stop_the_loop() -> None:
    seen: list[DecisionRecord] = []

    def broken(record: DecisionRecord) -> None:
        raise OSError("disk full")

    port = RecordingPort()
    loop = DecisionLoop(make_step(), port, sinks=(broken, seen.append))
    loop.cycle(sample(0))
    loop.cycle(sample(1000))
    assert len(seen) == 2
    assert port.names().count("bank") == 2


def test_lost_target_escapes_a_zone_ahead() -> None:
    """Radar silent past lost_after_s, a zone straight ahead: AVOID, not wings level."""
    port, loop = tracked_then_silent()
    port.zones = (Zone(7, 0.0, 150.0, 30.0, 60.0),)  # 150 m east, on the UAV's course
    rec = loop.cycle(sample(6000))
    assert rec.mode == Mode.AVOID and rec.notes == ("target lost: avoiding",)
    bank = port.banks()[-1]
    assert abs(bank) > math.radians(10.0)
    assert port.statuses()[-1] == "AVOID: target lost"


def test_lost_target_without_a_zone_flies_wings_level() -> None:
    port, loop = tracked_then_silent()
    loop.step.fallback.settings = FallbackSettings(reposition=False)  # the old fallback
    rec = loop.cycle(sample(6000))
    assert rec.mode == Mode.IDLE and rec.notes == ("target lost: wings level",)
    assert port.banks()[-1] == 0.0
    assert port.statuses()[-1] == "IDLE: target lost, wings level"


def test_not_lost_just_before_the_limit() -> None:
    _, loop = tracked_then_silent()
    rec = loop.cycle(sample(5000))  # 3.0 s of silence: stale, not lost
    assert rec.notes == ()
    assert rec.mode in (Mode.TRACK, Mode.COAST)


def test_a_repeated_radar_stamp_is_fused_once() -> None:
    port = RecordingPort()
    step = make_step()
    loop = DecisionLoop(step, port)
    fix = radar_fix(0, UAV, (0.0, 100.0))
    port.fixes += [fix, fix]
    loop.cycle(sample(0))
    assert step.stats.radar_fused == 1 and step.stats.rejected["radar_duplicate"] == 1


def test_no_track_yet_coasts_level() -> None:
    port = RecordingPort()
    rec = DecisionLoop(make_step(), port).cycle(sample(0))
    assert rec.mode == Mode.COAST and rec.control == Control(0.0, 0.0)
    assert port.statuses() == ["COAST: no track yet"]


def test_the_airspeed_setpoint_converts_ground_speed_in_the_wind() -> None:
    """Flying east into a 5 m/s wind from the east (blowing west): more airspeed."""
    headwind = (0.0, -5.0)
    tailwind = (0.0, 5.0)
    assert airspeed_setpoint(UAV, 0.0, LIMITS, 1.0, headwind) == pytest.approx(25.0)
    assert airspeed_setpoint(UAV, 0.0, LIMITS, 1.0, tailwind) == pytest.approx(15.0)
    assert airspeed_setpoint(UAV, 0.0, LIMITS, 1.0, (0.0, -50.0)) == LIMITS.speed_max
