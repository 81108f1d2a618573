"""The GPS beacon's clock, queue and settings (companion/vehicle/beacon.py): stamps on the
autopilot clock from arrival times, the order of fused fixes, ``target.source``."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from companion.config import FieldConfig
from companion.errors import ConfigError
from companion.types import RadarMeasurement, UAVState
from companion.vehicle.beacon import (
    CLOCK_JUMP_S,
    BeaconClock,
    BeaconQueue,
    BeaconReport,
    ClockOffset,
    TargetSection,
    fix_covariance,
)
from companion.vehicle.fixes import PositionFix, merge_fixes
from companion.vehicle.radar import RadarFix

OFFSET_S = 3600.25  # the beacon booted this long before the autopilot


def fix(t_us: int) -> PositionFix:
    return PositionFix(t_us, np.zeros(2), np.eye(2))


def radar(t_us: int) -> RadarFix:
    return RadarFix(t_us, RadarMeasurement(t_us * 1e-6, 100.0, 0.0), UAVState(0, 0, 20, 0))


def test_clock_offset_is_the_smallest_over_the_window() -> None:
    off = ClockOffset(window_s=10.0)
    assert off.value is None
    assert off.add(0.0, 5.3) == pytest.approx(5.3)
    assert off.add(1.0, 6.1) == pytest.approx(5.1)   # smaller: kept
    assert off.add(2.0, 7.4) == pytest.approx(5.1)   # larger: the smaller one stays
    assert off.add(20.0, 25.4) == pytest.approx(5.4)  # the old minimum left the window


def test_a_fix_is_stamped_when_it_was_taken_not_when_it_arrived() -> None:
    """Jittery links: the stamp's error is the difference of the two smallest delays
    (beacon 40 ms, autopilot 10 ms here), not the jitter (up to 200 ms)."""
    rng = np.random.default_rng(3)
    clock = BeaconClock()
    errors = []
    for k in range(400):
        t = k * 0.1  # true time on the autopilot clock (s); the receiver's clock is t + 50
        clock.on_autopilot(round(t * 1000), 50.0 + t + 0.010 + rng.uniform(0, 0.2))
        if k % 4 == 0:
            arrival = 50.0 + t + 0.040 + rng.uniform(0, 0.2)
            t_us = clock.stamp(round((t + OFFSET_S) * 1000), arrival)
            assert t_us is not None
            errors.append(t_us * 1e-6 - t)
    late = np.array(errors[50:])  # once the window holds near-minimal delays
    assert np.all(np.abs(late - 0.030) < 0.01)  # arrival time: 40-240 ms late


def test_no_stamp_before_the_autopilot_clock_is_known() -> None:
    clock = BeaconClock()
    assert clock.stamp(1000, 10.0) is None
    clock.on_autopilot(0, 10.0)
    assert clock.stamp(2000, 11.0) == 1_000_000


def test_a_restarted_beacon_clock_starts_the_estimate_again() -> None:
    clock = BeaconClock()
    clock.on_autopilot(10_000, 100.0)
    assert clock.stamp(500_000, 100.0) == 10_000_000
    # The beacon rebooted: its clock reads 2 s at autopilot time 11 s.
    assert clock.stamp(2_000, 101.0) == 11_000_000
    assert clock.restarts == 1
    assert CLOCK_JUMP_S < 489.0


def test_stamps_lie_on_the_millisecond_grid() -> None:
    clock = BeaconClock()
    clock.on_autopilot(1000, 7.0000004)
    t_us = clock.stamp(5000, 7.0000001)
    assert t_us is not None and t_us % 1000 == 0 and t_us == 1_000_000


def test_queue_places_reports_when_taken_in_time_order() -> None:
    """A report is placed with the autopilot offset known when it is taken: one that
    arrived before the autopilot position of its instant (a lockstep sim's order, its
    clock faster than the receiver's) still lands on that instant."""
    q, clock = BeaconQueue(), BeaconClock()
    for t_ms, arrival in ((3_000, 10.3), (1_000, 10.1), (2_000, 10.2)):
        q.add(BeaconReport(clock.receiver_time(t_ms + 500_000, arrival), arrival,
                           np.zeros(2), np.eye(2)))
    assert q.take(10_000_000, clock) == []  # no autopilot clock yet: they wait
    clock.on_autopilot(3_000, 10.3001)  # the position of the last instant, just after
    assert [f.t_us for f in q.take(2_000_000, clock)] == [1_000_000, 2_000_000]
    assert [f.t_us for f in q.take(10_000_000, clock)] == [3_000_000]


def test_radar_and_beacon_fixes_merge_in_time_order_radar_first_on_ties() -> None:
    merged = merge_fixes([radar(1_000), radar(3_000)], [fix(3_000), fix(2_000)])
    assert [(f.t_us, type(f).__name__) for f in merged] == [
        (1_000, "RadarFix"), (2_000, "PositionFix"), (3_000, "RadarFix"),
        (3_000, "PositionFix")]


def test_covariance_declared_or_configured() -> None:
    assert np.allclose(fix_covariance(4.0), np.eye(2) * 16.0)
    assert np.allclose(fix_covariance(4.0, (9.0, 1.0)), np.diag([9.0, 1.0]))
    assert np.allclose(fix_covariance(4.0, (0.0, 1.0)), np.eye(2) * 16.0)  # 0: none given


def test_target_section_validation() -> None:
    assert TargetSection().source == "radar" and not TargetSection().beacon
    assert TargetSection(source="beacon", beacon_system_id=42).beacon
    with pytest.raises(ValidationError, match="needs beacon_system_id"):
        TargetSection(source="beacon")
    with pytest.raises(ValidationError, match="unknown source"):
        TargetSection(source="lidar")


def test_field_config_refuses_a_beacon_with_the_vehicles_system_id() -> None:
    with pytest.raises((ValidationError, ConfigError), match="system_id"):
        FieldConfig.model_validate({"mavlink": {"system_id": 7},
                                    "target": {"source": "beacon", "beacon_system_id": 7}})
    cfg = FieldConfig.model_validate({"mavlink": {"system_id": 1},
                                      "target": {"source": "beacon", "beacon_system_id": 7}})
    assert cfg.target.beacon_system_id == 7


def test_a_report_is_placed_by_the_autopilot_position_nearest_its_arrival() -> None:
    """A sim running 10x faster than the receiver's clock: the autopilot offsets drift
    by 0.9 s per second of its time, so only the position that arrived next to the
    report (here 5 ms after it) places it right, not the latest one."""
    clock = BeaconClock()
    for k in range(20):  # autopilot positions at 4 Hz of sim time, 10x fast
        clock.on_autopilot(250 * k, 100.0 + 0.025 * k)
    receiver_s = clock.receiver_time(1_000 + 500_000, 100.0 + 0.025 * 4 - 0.005)
    t_us = clock.autopilot_us(receiver_s, 100.0 + 0.025 * 4 - 0.005)
    assert t_us is not None and abs(t_us - 1_000_000) <= 5_000
