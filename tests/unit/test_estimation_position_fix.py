"""RadarTargetTracker.update_position (companion/estimation.py): a linear position-fix
update of the same belief, consistent (NEES) on the model it assumes, and fused with
radar measurements in the one filter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import RadarTargetTracker, TrackerConfig
from companion.guidance import GuidanceConfig
from companion.maths.models import cv_process_noise, cv_transition
from companion.step import DecisionStep
from companion.types import RadarMeasurement, UAVState
from companion.vehicle.fixes import PositionFix
from companion.vehicle.radar import RadarFix

Q = 0.5  # m/s^2, the tracker's default accel_noise
STD = 4.0  # m per axis


def test_position_fixes_are_nees_consistent_on_the_cv_model() -> None:
    """Truth drawn from the model (2)-(3) itself, fixes with the declared noise: the
    average NEES of the 4-state estimate is 4 (chi-square, 4 dof) within its spread."""
    rng = np.random.default_rng(11)
    cfg = TrackerConfig(accel_noise=Q, init_speed_std=20.0)
    cov = np.eye(2) * STD**2
    nees = []
    for _ in range(150):
        x = np.array([0.0, 0.0, *rng.normal(0.0, 20.0, 2)])
        tracker = RadarTargetTracker(cfg)
        for k in range(40):
            t = float(k)
            if k:
                x = cv_transition(1.0) @ x + rng.multivariate_normal(
                    np.zeros(4), cv_process_noise(1.0, Q))
            z = x[:2] + rng.normal(0.0, STD, 2)
            assert tracker.update_position(t, z, cov)
            if k >= 10:
                est = tracker.estimate(t)
                e = x - est.mean
                nees.append(float(e @ np.linalg.solve(est.cov, e)))
    mean = float(np.mean(nees))
    assert 3.7 < mean < 4.3, mean


def test_the_update_shrinks_the_position_to_about_the_fix_noise() -> None:
    tracker = RadarTargetTracker()
    for k in range(30):
        tracker.update_position(float(k), np.array([15.0 * k, 0.0]), np.eye(2) * STD**2)
    est = tracker.estimate(29.0)
    assert est.mean[:2] == pytest.approx([15.0 * 29, 0.0], abs=0.5)
    assert est.mean[2:] == pytest.approx([15.0, 0.0], abs=0.2)
    assert math.sqrt(est.cov[0, 0]) < STD  # better than one fix: the motion model helps
    assert tracker.last_measurement_time == 29.0


def test_the_first_fix_starts_the_track_and_old_or_bad_fixes_are_rejected() -> None:
    tracker = RadarTargetTracker()
    assert not tracker.initialised
    assert tracker.update_position(5.0, np.array([1.0, 2.0]), np.eye(2))
    assert tracker.initialised
    assert tracker.estimate(5.0).mean[:2] == pytest.approx([1.0, 2.0])
    assert not tracker.update_position(4.0, np.array([1.0, 2.0]), np.eye(2))  # older
    assert not tracker.update_position(6.0, np.array([math.nan, 2.0]), np.eye(2))
    assert tracker.rejected == 2 and tracker.updates == 1


def test_the_step_fuses_radar_and_beacon_into_one_belief() -> None:
    step = DecisionStep(GuidanceConfig())
    uav = UAVState(0.0, 0.0, 20.0, 0.0)
    step.fuse([RadarFix(0, RadarMeasurement(0.0, 100.0, 0.0), uav),
               PositionFix(1_000_000, np.array([101.0, 0.0]), np.eye(2) * 25.0)])
    tracker = step.core.tracker
    assert tracker.updates == 2 and tracker.last_measurement_time == 1.0
    assert step.stats.radar_fused == 1
    # A fix older than the belief is refused, and counted.
    step.fuse([PositionFix(500_000, np.array([101.0, 0.0]), np.eye(2) * 25.0)])
    assert step.stats.rejected["beacon_rejected_by_filter"] == 1
