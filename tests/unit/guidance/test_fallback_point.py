"""The fallback loiter point: pure geometry, the send threshold, and the decision step's
use of it (kept on the safe point while commanding; on target lost, released there)."""

from __future__ import annotations

import math

import pytest

from companion.estimation import TrackerConfig
from companion.guidance import GuidanceConfig
from companion.guidance.fallback import MOVE_M, FallbackPoint, FallbackSettings, safe_point
from companion.loop import DecisionLoop
from companion.step import DecisionStep
from companion.testing.ports import RecordingPort, radar_fix
from companion.testing.site import PAPER_LIMITS
from companion.types import UAVState, Zone
from companion.vehicle import Authority, RadarFix, StateSample
from companion.zones import danger_shape

UAV = UAVState(0.0, 0.0, 20.0, math.pi / 2)


def clearance(p: tuple[float, float], zone: Zone, t: float = 0.0) -> float:
    shape = danger_shape(zone)
    return shape.signed_distance(p - shape.centre_at(t))


def test_a_clear_point_stays() -> None:
    zone = Zone(1, 0.0, 1000.0, 80.0, 150.0)
    assert safe_point((10.0, 20.0), [zone], 0.0, 75.0) == (10.0, 20.0)


def test_a_point_in_a_zone_is_pushed_out_by_the_clearance() -> None:
    zone = Zone(1, 0.0, 1000.0, 80.0, 150.0)
    p = safe_point((30.0, 1000.0), [zone], 0.0, 75.0)
    assert clearance(p, zone) >= 75.0 - 1e-6
    assert clearance(p, zone) < 80.0  # the nearest such point, not far away
    assert p[1] == pytest.approx(1000.0, abs=1e-6) and p[0] > 30.0  # straight out


def test_the_centre_and_two_zones() -> None:
    a, b = Zone(1, 0.0, 0.0, 50.0, 100.0), Zone(2, 260.0, 0.0, 50.0, 100.0)
    p = safe_point((0.0, 0.0), [a, b], 0.0, 70.0)
    assert clearance(p, a) >= 70.0 - 1e-6 and clearance(p, b) >= 70.0 - 1e-6


def test_a_moving_zone_is_taken_where_it_is_at_t() -> None:
    zone = Zone(1, 0.0, 0.0, 50.0, 100.0, vel_north=10.0)
    p = safe_point((100.0, 0.0), [zone], 10.0, 50.0)  # the zone is at (100, 0) by then
    assert clearance(p, zone, 10.0) >= 50.0 - 1e-6


def test_sent_again_only_when_moved_materially() -> None:
    fb = FallbackPoint(FallbackSettings(loiter_radius_m=60.0))
    assert fb.threshold_m == min(MOVE_M, 30.0)
    assert fb.update((0.0, 0.0), [], 0.0, 15.0) == (0.0, 0.0)
    assert fb.update((0.0, 25.0), [], 0.0, 15.0) is None
    assert fb.update((0.0, 31.0), [], 0.0, 15.0) == (0.0, 31.0)
    fb.forget()
    assert fb.update((0.0, 31.0), [], 0.0, 15.0) == (0.0, 31.0)
    off = FallbackPoint(FallbackSettings(reposition=False))
    assert off.update((0.0, 0.0), [], 0.0, 15.0) is None


def fix(t_ms: int, target: tuple[float, float]) -> RadarFix:
    return radar_fix(t_ms, UAV, target)


def loop_for(settings: FallbackSettings | None = None) -> tuple[RecordingPort, DecisionLoop]:
    """The fallback point's own rules: with ``guidance.shield`` on, the point sent is the
    shield's verified C instead (tests/unit/guidance/test_shield.py)."""
    cfg = GuidanceConfig(limits=PAPER_LIMITS,
                         tracker=TrackerConfig(stale_after_s=1.0, lost_after_s=3.0),
                         fallback=settings or FallbackSettings()
                         ).with_guidance(policy="hierarchical", shield=False)
    port = RecordingPort()
    return port, DecisionLoop(DecisionStep(cfg), port)


def test_the_step_keeps_the_point_near_the_target_and_clear_of_the_zone() -> None:
    port, loop = loop_for()
    zone = Zone(3, 0.0, 300.0, 80.0, 150.0)
    port.zones = (zone,)
    port.fixes.append(fix(0, (0.0, 300.0)))  # the target under the zone
    loop.cycle(StateSample(0, UAV, 120.0))
    (n, e, alt), = port.of("reposition")
    assert alt == 120.0
    assert clearance((n, e), zone) >= 60.0 + 15.0 - 1e-6
    assert port.of("bank")  # still commanding
    port.fixes.append(fix(1000, (0.0, 300.0)))
    loop.cycle(StateSample(1000, UAV, 120.0))
    assert len(port.of("reposition")) == 1  # not moved: not sent again


def test_no_reposition_without_authority_and_again_after_it() -> None:
    port, loop = loop_for()
    port.auth = Authority(False, "not GUIDED (LOITER)")
    loop.cycle(StateSample(0, UAV, 120.0))
    assert not port.of("reposition") and not port.of("bank")
    port.auth = Authority(True)
    loop.cycle(StateSample(1000, UAV, 120.0))
    assert port.of("reposition") == [(0.0, 0.0, 120.0)]  # before a track: where it is


def test_lost_target_releases_and_loiters_at_the_last_estimate() -> None:
    port, loop = loop_for()
    for t_ms in (0, 1000, 2000):
        port.fixes.append(fix(t_ms, (0.0, 100.0)))
        loop.cycle(StateSample(t_ms, UAV, 120.0))
    banks = len(port.of("bank"))
    rec = loop.cycle(StateSample(6000, UAV, 120.0))
    assert rec.mode == "IDLE" and not rec.commanded
    assert rec.notes == ("target lost: loitering",)
    assert len(port.of("bank")) == banks and port.calls[-1][0] in ("release", "reposition")
    assert port.of("status")[-1] == "IDLE: target lost, loitering"
    n, e, _ = port.of("reposition")[-1]
    assert math.hypot(n - 0.0, e - 100.0) < 30.0  # the last estimate's point


def test_lost_target_without_the_fallback_flies_wings_level() -> None:
    port, loop = loop_for(FallbackSettings(reposition=False))
    for t_ms in (0, 1000, 2000):
        port.fixes.append(fix(t_ms, (0.0, 100.0)))
        loop.cycle(StateSample(t_ms, UAV, 120.0))
    rec = loop.cycle(StateSample(6000, UAV, 120.0))
    assert rec.commanded and abs(port.banks()[-1]) < 1e-9
    assert not port.of("reposition")
