"""The sim autopilot's geofence: AC_Fence's checks and Plane::fence_check()'s actions."""

from __future__ import annotations

import math

import pytest

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.messages import do_reposition_fields
from sim_autopilot.autopilot.fence import ExclusionCircle, SimFence, fence_names
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.autopilot.navigation import NavState
from sim_autopilot.autopilot.params import autopilot_params

FRAME = LocalFrame(47.397742, 8.545594, 488.0)
PAPER = {"AIRSPEED_MIN": 12, "AIRSPEED_MAX": 30, "AIRSPEED_CRUISE": 20, "ROLL_LIMIT_DEG": 35,
         "STALL_PREVENTION": 0}
ALT = 120.0


def roll_target(bank: float) -> dict[str, object]:
    return {"time_boot_ms": 0, "type_mask": 0xC6,
            "q": [math.cos(bank / 2), math.sin(bank / 2), 0.0, 0.0]}


def machine(**overrides: float) -> GuidedModeMachine:
    return GuidedModeMachine(autopilot_params({**PAPER, **overrides}), frame=FRAME,
                             initial_airspeed=20.0)


def at(north: float = 0.0, east: float = 0.0, altitude: float = ALT) -> NavState:
    return NavState(north, east, 0.0, 20.0, altitude)


def reposition(m: GuidedModeMachine, north: float, east: float, alt_amsl: float) -> int:
    f = do_reposition_fields(FRAME, north, east, alt_amsl)
    params = [f["param1"], f["param2"], f["param3"], f["param4"], f["x"], f["y"], f["z"]]
    return m.command(mc.MAV_CMD_DO_REPOSITION, params, 0.0, f["frame"])


def test_fence_types_enabled_only_when_present() -> None:
    params = autopilot_params({"FENCE_ENABLE": 1, "FENCE_TYPE": 7})
    fence = SimFence(params)
    assert fence.present() == 3 and fence.enabled_present() == 3  # no polygon loaded
    fence.load([ExclusionCircle(0.0, 0.0, 50.0)])
    assert fence.present() == 7
    assert fence_names(5) == "Max Alt and Polygon fences" and fence_names(2) == "Circle fence"


def test_ceiling_and_circle_breach_once_then_again_past_the_backup() -> None:
    fence = SimFence(autopilot_params({"FENCE_ENABLE": 1, "FENCE_TYPE": 3}))
    assert fence.check(0.0, 0.0, 120.0, 1.0) == 1  # above FENCE_ALT_MAX 100
    assert fence.check(0.0, 0.0, 125.0, 1.1) == 0  # the same breach
    assert fence.check(0.0, 0.0, 141.0, 1.2) == 1  # 20 m above the backup fence
    assert fence.breach_count == 2 and fence.breach_time_ms == 1000
    assert fence.check(0.0, 310.0, 90.0, 2.0) == 2  # the circle, the ceiling cleared
    assert fence.breaches == 2 and fence.check(0.0, 390.0, 90.0, 2.1) == 0
    assert fence.check(0.0, 411.0, 90.0, 2.2) == 2  # 100 m beyond the first breach
    assert fence.check(0.0, 0.0, 90.0, 3.0) == 0 and fence.breaches == 0


def test_do_reposition_refused_outside_the_fence() -> None:
    m = machine(FENCE_ENABLE=1, FENCE_TYPE=6, FENCE_RADIUS=800)
    m.fence.load([ExclusionCircle(0.0, 1200.0, 80.0), ExclusionCircle(400.0, 0.0, 100.0)])
    m.update(0.0, at())
    alt = FRAME.alt_m + 120.0
    assert reposition(m, 0.0, 900.0, alt) == mc.MAV_RESULT_FAILED  # beyond FENCE_RADIUS
    assert reposition(m, 420.0, 10.0, alt) == mc.MAV_RESULT_FAILED  # inside an exclusion
    assert ("Destination outside fence" in {t for _, t in m.messages})
    assert reposition(m, 200.0, 200.0, alt) == mc.MAV_RESULT_ACCEPTED
    m.params.set("FENCE_ENABLE", 0)
    assert reposition(m, 420.0, 10.0, alt) == mc.MAV_RESULT_ACCEPTED  # fence off: no check


def fenced(action: int, **kw: float) -> GuidedModeMachine:
    return machine(FENCE_ENABLE=1, FENCE_TYPE=2, FENCE_RADIUS=300, FENCE_ACTION=action, **kw)


def test_fence_breach_with_action_guided_switches_to_guided_towards_the_return_point() -> None:
    m = fenced(6)
    m.update(0.0, at(0.0, 0.0))
    m.set_mode(1, mc.PLANE_MODE_FBWA, 0.0)
    m.update(10.0, at(290.0, 0.0))
    assert m.mode == mc.PLANE_MODE_FBWA and not m.fence.breaches
    m.update(20.0, at(310.0, 0.0))
    assert m.mode == mc.PLANE_MODE_GUIDED and m.mode_reason == "FENCE_BREACHED"
    assert m.fence.breaches == 2 and m.fence.breach_count == 1
    assert m.next_event() == pytest.approx(20.1)  # navigating (and fencing) at 10 Hz
    wp = m.waypoint
    # no inclusion polygon, no return point: home, half way between the safe altitudes
    assert wp is not None and (wp.north, wp.east) == (0.0, 0.0) and wp.altitude == 45.0
    assert (mc.MAV_SEVERITY_NOTICE, "Circle fence breached") in m.messages
    assert m.system_status() == mc.MAV_STATE_ACTIVE  # a breach is not a failsafe
    m.update(20.1, at(100.0, 0.0))
    assert not m.fence.breaches and m.mode == mc.PLANE_MODE_GUIDED


def test_fence_guided_action_while_the_companion_flies_moves_the_waypoint_only() -> None:
    """Already in GUIDED: set_mode() is a no-op, the forced roll keeps acting, and the
    guided waypoint is now home: the fallback flies there."""
    m = fenced(6, FENCE_RET_ALT=80)
    m.update(0.0, at(0.0, 0.0))
    m.set_attitude_target(roll_target(0.2), now=19.9)
    sp = m.update(20.0, at(310.0, 0.0))
    assert m.mode == mc.PLANE_MODE_GUIDED and m.mode_reason != "FENCE_BREACHED"
    assert m.waypoint is not None and m.waypoint.altitude == 80.0
    assert sp.bank == pytest.approx(0.2)


@pytest.mark.parametrize(("action", "mode"), [(0, mc.PLANE_MODE_FBWA),
                                              (1, mc.PLANE_MODE_RTL),
                                              (4, mc.PLANE_MODE_FBWA),  # BRAKE: Copter's
                                              (7, mc.PLANE_MODE_GUIDED),
                                              (8, mc.PLANE_MODE_RTL)])
def test_fence_actions(action: int, mode: int) -> None:
    m = fenced(0)
    m.params.set("FENCE_ACTION", action)
    m.update(0.0, at(0.0, 0.0))
    m.set_mode(1, mc.PLANE_MODE_FBWA, 0.0)
    m.update(20.0, at(310.0, 0.0))
    assert m.mode == mode and m.fence.breaches
    assert m.throttle_passthru == (action == 7)
    m.update(20.1, at(200.0, 0.0))
    cleared = (mc.MAV_SEVERITY_NOTICE, "Fence breach cleared") in m.messages
    assert cleared == (mode == mc.PLANE_MODE_FBWA)  # not reported during a fence recovery


def test_fence_disabled_in_fence_guided_returns_to_the_previous_mode() -> None:
    m = fenced(6)
    m.update(0.0, at(0.0, 0.0))
    m.set_mode(1, mc.PLANE_MODE_LOITER, 0.0)
    m.update(20.0, at(310.0, 0.0))
    assert m.mode == mc.PLANE_MODE_GUIDED
    m.params.set("FENCE_ENABLE", 0)
    m.update(20.2, at(305.0, 0.0))
    assert m.mode == mc.PLANE_MODE_LOITER


def test_failsafe_makes_the_heartbeat_critical() -> None:
    m = machine()
    assert m.system_status() == mc.MAV_STATE_ACTIVE
    m.failsafe = "gcs"
    assert m.system_status() == mc.MAV_STATE_CRITICAL
