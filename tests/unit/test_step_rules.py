"""The decision step's degraded-path rules (companion/step.py) as the vehicle and the
operator see them: a radar measurement the filter breaks on or refuses costs only that
measurement; a solver failure is logged with its instant and flies level at the speed
held; the wind is in the airspeed sent; the announced reasons; the fallback point
follows the target while it is tracked and stays at its last estimate once it is lost."""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
import pytest

from companion.estimation import TrackerConfig
from companion.guidance import GuidanceConfig
from companion.loop import DecisionLoop
from companion.step import DecisionStep
from companion.testing.ports import RecordingPort, radar_fix
from companion.testing.site import PAPER_LIMITS
from companion.types import Control, Decision, Mode, RadarMeasurement, UAVState
from companion.vehicle import StateSample
from companion.vehicle.fixes import Fix, PositionFix

UAV = UAVState(0.0, 0.0, 20.0, math.pi / 2)  # flying east at 20 m/s


def make_loop(lost_after_s: float = 15.0) -> tuple[RecordingPort, DecisionLoop]:
    config = GuidanceConfig(limits=PAPER_LIMITS,
                            tracker=TrackerConfig(stale_after_s=1.0, lost_after_s=lost_after_s)
                            ).with_guidance(policy="hierarchical")
    port = RecordingPort()
    return port, DecisionLoop(DecisionStep(config), port)


def sample(t_ms: int) -> StateSample:
    return StateSample(t_ms, UAV, 120.0)


def fixed(decision: Decision | Exception) -> tuple[RecordingPort, DecisionLoop]:
    """A loop whose policy returns ``decision`` (or raises it)."""
    port, loop = make_loop()

    def decide(t: float, uav: UAVState, zones: Any) -> Decision:
        if isinstance(decision, Exception):
            raise decision
        return decision

    loop.step.core.decide = decide  # type: ignore[method-assign]
    return port, loop


def straight(threats: tuple[int, ...] = ()) -> Decision:
    return Decision(Control(0.0, 0.0), Mode.TRACK, 0.0, np.zeros((2, 5)), threats)


# -- fusing ------------------------------------------------------------------------


def test_a_measurement_the_filter_breaks_on_costs_only_itself(
        caplog: pytest.LogCaptureFixture) -> None:
    port, loop = make_loop()
    step = loop.step
    on_radar = step.core.on_radar
    bad_times = {0.0, 1.0}

    def breaks(measurement: RadarMeasurement, uav: UAVState) -> bool:
        if measurement.time in bad_times:
            raise np.linalg.LinAlgError("singular")
        return on_radar(measurement, uav)

    step.core.on_radar = breaks  # type: ignore[method-assign]
    caplog.set_level(logging.DEBUG, "companion.step")
    port.fixes += [radar_fix(0, UAV, (0.0, 100.0)), radar_fix(500, UAV, (0.0, 100.0))]
    loop.cycle(sample(500))
    assert step.stats.rejected["radar_filter_error"] == 1
    assert step.stats.radar_fused == 1  # the next one in the same batch still fused
    port.fixes.append(radar_fix(1000, UAV, (0.0, 100.0)))
    loop.cycle(sample(1000))
    assert step.stats.rejected["radar_filter_error"] == 2
    logged = [r for r in caplog.records if "could not be fused" in r.getMessage()]
    # The first failure is an ERROR with its traceback; the repeats only DEBUG.
    assert [(r.levelno, r.getMessage()) for r in logged] == [
        (logging.ERROR, "radar measurement at t=0.000 s could not be fused"),
        (logging.DEBUG, "radar measurement at t=1.000 s could not be fused")]
    assert all(r.exc_info and r.exc_info[0] is np.linalg.LinAlgError for r in logged)


def test_a_measurement_the_filter_refuses_is_counted_and_the_next_fused() -> None:
    port, loop = make_loop()
    step = loop.step
    on_radar = step.core.on_radar

    def refuses_the_first(measurement: RadarMeasurement, uav: UAVState) -> bool:
        return measurement.time != 0.0 and on_radar(measurement, uav)

    step.core.on_radar = refuses_the_first  # type: ignore[method-assign]
    port.fixes += [radar_fix(0, UAV, (0.0, 100.0)), radar_fix(500, UAV, (0.0, 100.0))]
    loop.cycle(sample(500))
    assert step.stats.rejected["radar_rejected_by_filter"] == 1
    assert step.stats.radar_fused == 1


def test_a_duplicate_costs_only_itself() -> None:
    port, loop = make_loop()
    fix = radar_fix(0, UAV, (0.0, 100.0))
    port.fixes += [fix, fix, radar_fix(500, UAV, (0.0, 100.0))]
    loop.cycle(sample(500))
    assert loop.step.stats.radar_fused == 2
    assert loop.step.stats.rejected["radar_duplicate"] == 1


def test_a_beacon_fix_is_fused_at_its_own_time_and_a_refused_one_counted() -> None:
    _, loop = make_loop()
    seen: list[float] = []

    def on_position(t: float, position: Any, cov: Any) -> bool:
        seen.append(t)
        return t > 0.25

    loop.step.core.on_position = on_position  # type: ignore[method-assign]
    cov = np.eye(2)
    fixes: list[Fix] = [PositionFix(250_000, np.array([0.0, 100.0]), cov),
                        PositionFix(500_000, np.array([0.0, 101.0]), cov),
                        PositionFix(750_000, np.array([0.0, 102.0]), cov),
                        radar_fix(500, UAV, (0.0, 100.0))]
    loop.step.fuse(fixes)
    assert seen == [0.25, 0.5, 0.75]  # stamped in microseconds, fused in seconds
    assert loop.step.stats.rejected["beacon_rejected_by_filter"] == 1
    assert loop.step.stats.radar_fused == 1  # the radar after them still fused


def test_a_clock_restart_forgets_the_track_and_its_fallback_point() -> None:
    port, loop = make_loop()
    for t_ms in (0, 1000):
        port.fixes.append(radar_fix(t_ms, UAV, (0.0, 300.0)))
        loop.cycle(sample(t_ms))
    loop.step.reset()
    rec = loop.cycle(sample(0))  # the new clock, no radar yet
    assert rec.estimate is None
    n, e, alt = port.of("reposition")[-1]  # near the UAV, not the old target
    shield = loop.step.shield
    assert shield is not None and (n, e) == shield.centre and alt == 120.0
    assert math.hypot(n - UAV.north, e - UAV.east) < math.hypot(n - 0.0, e - 300.0)


# -- deciding ----------------------------------------------------------------------


def test_every_decision_is_counted() -> None:
    _, loop = make_loop()
    for t_ms in (0, 1000, 2000):
        loop.cycle(sample(t_ms))
    assert loop.step.stats.decisions == 3


def test_a_solver_failure_is_logged_with_its_instant_and_holds_the_speed(
        caplog: pytest.LogCaptureFixture) -> None:
    port, loop = fixed(RuntimeError("boom"))
    caplog.set_level(logging.ERROR, "companion.step")
    loop.cycle(sample(2000))
    (rec,) = caplog.records
    assert rec.getMessage() == "decision failed at t=2.000"
    assert rec.exc_info and rec.exc_info[0] is RuntimeError
    assert port.of("airspeed") == [(UAV.speed, 0.0)]  # level and the speed held: no ramp
    assert port.statuses()[-1] == "IDLE: fault, wings level"


def test_the_wind_is_in_the_airspeed_sent() -> None:
    """Flying east into a 5 m/s wind from the east: 20 m/s over ground is 25 m/s of air."""
    port, loop = fixed(straight())
    port.wind = (0.0, -5.0)
    loop.cycle(sample(0))
    assert port.of("airspeed") == [(pytest.approx(25.0), 0.0)]


def test_the_threats_go_in_the_record() -> None:
    _, loop = fixed(straight(threats=(7, 9)))
    assert loop.cycle(sample(0)).threats == (7, 9)


# -- announcing --------------------------------------------------------------------


def test_tracking_is_announced_bare_and_a_stale_radar_as_coast() -> None:
    port, loop = make_loop()
    for t_ms in (0, 1000, 2000):
        port.fixes.append(radar_fix(t_ms, UAV, (0.0, 100.0)))
        loop.cycle(sample(t_ms))
    assert port.statuses()[-1] in ("TRACK", "AVOID")
    assert port.of("estimate") == [0, 1000, 2000]  # the estimate reported every decision
    rec = loop.cycle(sample(4000))  # 2 s without radar: past stale_after_s = 1 s
    assert rec.mode == Mode.COAST and port.statuses()[-1] == "COAST: radar stale"


# -- the fallback point ------------------------------------------------------------


def moving_target(t_ms: int) -> tuple[float, float]:
    return (0.0, 300.0 + 15.0 * t_ms * 1e-3)  # 15 m/s east


def track_moving(port: RecordingPort, loop: DecisionLoop, until_ms: int) -> None:
    for t_ms in range(0, until_ms + 1, 1000):
        port.fixes.append(radar_fix(t_ms, UAV, moving_target(t_ms)))
        loop.cycle(sample(t_ms))


def test_while_tracked_the_fallback_point_follows_the_target() -> None:
    port, loop = make_loop()
    track_moving(port, loop, 4000)
    n, e, _ = port.of("reposition")[-1]
    assert math.hypot(n - 0.0, e - moving_target(4000)[1]) < 40.0  # not where the UAV is


def test_once_lost_the_fallback_point_stays_at_the_last_estimate() -> None:
    port, loop = make_loop(lost_after_s=3.0)
    track_moving(port, loop, 2000)
    last_tracked = port.of("reposition")[-1]
    for t_ms in range(6000, 12001, 1000):  # lost from 6 s: the prediction runs on east
        rec = loop.cycle(sample(t_ms))
        assert rec.notes == ("target lost: loitering",)
    n, e, _ = port.of("reposition")[-1]
    assert math.hypot(n - last_tracked[0], e - last_tracked[1]) < 1.0

