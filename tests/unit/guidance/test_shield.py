"""The shield: a bank goes out only with a verified backup (companion/guidance/shield.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.guidance import GuidanceConfig
from companion.guidance.backup import FORCED_ROLL_HOLD_S, simulate_backup
from companion.guidance.shield import (
    FELL_BACK,
    OVERRIDDEN,
    VERIFIED,
    Shield,
    backup_clearance,
    stall_bank_cap,
)
from companion.step import DecisionStep
from companion.testing.site import PAPER_LIMITS
from companion.types import Control, Decision, Mode, UAVState, Zone
from companion.vehicle import Snapshot
from tests.unit.test_step import GRANTED, FixedDecisionStep, sample

EAST = UAVState(0.0, 0.0, 20.0, math.pi / 2)  # flying east at 20 m/s
MARGIN = 15.0


def shield() -> Shield:
    return Shield(PAPER_LIMITS, 80.0, MARGIN, 1.0)


def verified_clear(s: Shield, uav: UAVState, bank: float, zones: tuple[Zone, ...],
                   bank0: float) -> bool:
    """Re-simulate what the shield let out, both lapse times, and check it is clear."""
    assert s.centre is not None
    cap = stall_bank_cap(20.0, PAPER_LIMITS)
    for hold in (1.0 + FORCED_ROLL_HOLD_S, FORCED_ROLL_HOLD_S):
        b = simulate_backup(uav, bank0, 20.0, (0.0, 0.0), bank, hold, s.centre, 80.0, cap,
                            s.model)
        if not b.complete or backup_clearance(b, zones, 0.0, MARGIN) < 0.0:
            return False
    return True


def test_a_bank_with_a_clear_backup_goes_out_unchanged_with_its_loiter_point() -> None:
    s = shield()
    out = s.check(0.0, EAST, (0.0, 0.0), (), 0.2, 20.0, (0.0, 200.0))
    assert out.status == VERIFIED and out.bank == 0.2 and out.moved
    assert out.centre == (0.0, 200.0)  # the target's own point: no zone to avoid
    again = s.check(1.0, EAST, (0.0, 0.0), (), 0.1, 20.0, (0.0, 210.0))
    assert again.status == VERIFIED and not again.moved  # C kept: no DO_REPOSITION


@pytest.mark.parametrize("bank", [0.0, 0.3, -0.3])
def test_a_bank_whose_backup_enters_a_zone_is_never_sent(bank: float) -> None:
    """A zone dead ahead, 150 m away: any bank the shield lets out has a clear backup,
    re-simulated here (fails if ``check`` returns the policy's bank when no backup
    verifies, e.g. ``if backup is not None`` mutated to ``if True``)."""
    zones = (Zone(1, 0.0, 300.0, 60.0, 120.0),)
    s = shield()
    bank0 = s.bank_now(0.0)
    out = s.check(0.0, EAST, (0.0, 0.0), zones, bank, 20.0, (0.0, 600.0))
    if out.bank is None:
        assert out.status == FELL_BACK
    else:
        assert out.status in (VERIFIED, OVERRIDDEN)
        assert verified_clear(s, EAST, out.bank, zones, bank0)


def test_straight_into_a_near_zone_is_overridden() -> None:
    """Level flight 95 m from the grown boundary cannot be followed by 3 s more of it
    and still turn away: the shield substitutes a bank (fails if the override is
    removed: the policy's 0 would be returned as verified, or nothing)."""
    zones = (Zone(1, 0.0, 230.0, 60.0, 120.0),)
    s = shield()
    first = s.check(0.0, EAST, (0.0, 0.0), (), 0.0, 20.0, (0.0, 0.0))
    assert first.status == VERIFIED
    out = s.check(1.0, EAST, (0.0, 0.0), zones, 0.0, 20.0, (0.0, 600.0))
    assert out.status == OVERRIDDEN and out.bank is not None and abs(out.bank) > 0.3


def test_the_step_records_the_verdict_and_sends_the_shields_bank() -> None:
    """The step's command carries the shield's bank and the record its verdict; with
    ``guidance.shield: false`` the policy's bank goes out unchecked (fails if the step
    sends ``decision.control`` instead of the shield's answer)."""
    decision = Decision(Control(0.0, 0.0), Mode.AVOID, 0.0, np.zeros((2, 5)))
    zones = (Zone(1, 0.0, 230.0, 60.0, 120.0),)
    step = FixedDecisionStep(decision)
    snap = _snapshot(zones)
    res = step.conclude(step.decide(snap), GRANTED)
    assert res.record.shield in (OVERRIDDEN, FELL_BACK)
    assert res.command is None or res.command.bank != 0.0
    off = FixedDecisionStep(decision)
    off.reconfigure(off.config.with_guidance(shield=False))
    res_off = off.conclude(off.decide(snap), GRANTED)
    assert res_off.record.shield == "" and res_off.command is not None
    assert res_off.command.bank == 0.0


def _snapshot(zones: tuple[Zone, ...]) -> Snapshot:
    return Snapshot(sample(1000, EAST), zones, (0.0, 0.0), GRANTED)


def test_a_plain_step_has_the_shield_on_by_default() -> None:
    assert DecisionStep(GuidanceConfig()).shield is not None
    off = GuidanceConfig().with_guidance(shield=False)
    assert DecisionStep(off).shield is None


def test_the_verified_loiter_point_goes_out_with_the_first_command() -> None:
    """DO_REPOSITION(C) accompanies the first verified bank, C being the shield's
    verified point, and is not repeated while C stays (fails if the step sends the
    fallback's own point instead of the shield's)."""
    decision = Decision(Control(0.0, 0.1), Mode.TRACK, 0.0, np.zeros((2, 5)))
    step = FixedDecisionStep(decision)
    first = step(_snapshot(()), ())
    assert step.shield is not None and first.record.shield == VERIFIED
    assert first.reposition is not None and first.reposition[:2] == step.shield.centre
    second = step(Snapshot(sample(2000, EAST), (), (0.0, 0.0), GRANTED), ())
    assert second.reposition is None
