"""The backup simulator: ArduPlane's fallback (the roll response, the 3 s hold of the
forced roll, the L1 loiter) as companion/guidance/backup.py flies it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.guidance.backup import (
    BackupModel,
    RollModel,
    effective_radius,
    roll_step,
    simulate_backup,
)
from companion.maths.exact_step import G
from companion.types import UAVState

CAP = math.radians(45.0)
NORTH = UAVState(0.0, 0.0, 20.0, 0.0)  # flying north at 20 m/s


def orbit_radii(wind: tuple[float, float], radius: float = 80.0) -> np.ndarray:
    """Distances from the centre over the last 10 s of a backup that circles (0, 300)."""
    b = simulate_backup(NORTH, 0.0, 20.0, wind, 0.0, 4.0, (0.0, 300.0), radius, CAP,
                        BackupModel())
    assert b.complete
    last = b.xy[b.t >= b.t[-1] - 10.0]
    return np.hypot(last[:, 0], last[:, 1] - 300.0)


@pytest.mark.parametrize("wind", [(0.0, 0.0), (0.0, 4.0)])
def test_the_loiter_settles_on_a_ground_circle_of_wp_loiter_rad(wind: tuple[float, float]) -> None:
    """L1 steers the ground track: in calm air and in wind the orbit settles within
    5 % of WP_LOITER_RAD (fails if the circle law's radial error ``dist - radius`` is
    mutated to ``dist - 0.5 * radius``, or the wind drift is dropped from the course)."""
    r = orbit_radii(wind)
    assert r.min() > 0.95 * 80.0
    assert r.max() < 1.05 * 80.0


def test_the_forced_bank_is_held_for_the_hold_then_the_loiter_steers() -> None:
    """The commanded bank holds until ``hold_s`` (the period plus ArduPlane's 3 s), then
    the L1 loiter takes over: here the point lies ahead to the left, so the bank reverses
    (fails if the hold is cut, e.g. ``t <= hold_s`` mutated to ``t <= hold_s - 1``)."""
    b = simulate_backup(NORTH, 0.0, 20.0, (0.0, 0.0), math.radians(30.0), 4.0,
                        (500.0, -300.0), 80.0, CAP, BackupModel())
    held = b.bank[(b.t > 2.0) & (b.t <= 4.0 + 1e-9)]
    assert np.allclose(held, math.radians(30.0), atol=math.radians(1.0))
    assert b.bank_at(5.5) < 0.0  # the loiter turns left towards the point


def test_roll_follows_the_first_order_response_and_its_rate_limit() -> None:
    """One time constant reaches 1 - 1/e of the step; RLL2SRV_RMAX caps the rate
    (fails if the exact step is replaced by ``dt / tau`` or the cap is dropped)."""
    bank = 0.0
    for _ in range(50):
        bank = roll_step(bank, 1.0, 0.01, RollModel(tau_s=0.5))
    assert bank == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)
    limited = roll_step(0.0, 1.0, 0.1, RollModel(tau_s=0.5, rate_max=math.radians(45.0)))
    assert limited == pytest.approx(math.radians(4.5))


def test_the_effective_radius_is_the_downwind_turn_radius_when_larger() -> None:
    """(V + W)^2 / (g tan phi_cap): 20 m/s, 5 m/s wind, 25 deg is 137 m, above 80 m."""
    cap = math.radians(25.0)
    assert effective_radius(80.0, 20.0, (3.0, 4.0), cap) == pytest.approx(
        25.0 ** 2 / (G * math.tan(cap)))
    assert effective_radius(200.0, 20.0, (3.0, 4.0), cap) == 200.0
