"""The sim's forced roll does not survive a mode change (ArduPlane: entering a mode
clears ``guided_state.forced_rpy_cd``'s timestamp, ``Mode::enter()`` ->
``ModeGuided::_enter()``), so a roll commanded before the pilot took over never acts
again once GUIDED is re-entered."""

from __future__ import annotations

import math

import pytest

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.autopilot.navigation import NavState
from sim_autopilot.autopilot.params import autopilot_params

FRAME = LocalFrame(47.397742, 8.545594, 488.0)
PAPER = {"AIRSPEED_MIN": 12, "AIRSPEED_MAX": 30, "AIRSPEED_CRUISE": 20, "ROLL_LIMIT_DEG": 35,
         "STALL_PREVENTION": 0}
HERE = NavState(0.0, 0.0, 0.0, 20.0, 120.0)


def roll(bank: float) -> dict[str, object]:
    return {"time_boot_ms": 0, "type_mask": 0xC6,
            "q": [math.cos(bank / 2), math.sin(bank / 2), 0.0, 0.0]}


def test_a_forced_roll_is_dropped_by_a_mode_change_and_not_revived_in_guided() -> None:
    m = GuidedModeMachine(autopilot_params(PAPER), frame=FRAME, initial_airspeed=20.0)
    m.update(0.0, HERE)
    assert m.set_attitude_target(roll(0.5), now=1.0)
    assert m.update(1.0, HERE).bank == pytest.approx(0.5)
    m.set_mode(1, mc.PLANE_MODE_FBWA, 1.5)  # the pilot takes over...
    m.set_mode(1, mc.PLANE_MODE_GUIDED, 2.0)  # ...and hands back within the 3 s
    assert not m.forced_roll_active
    sp = m.update(2.0, HERE)
    assert sp.bank != pytest.approx(0.5)  # its own navigation, not the old setpoint
