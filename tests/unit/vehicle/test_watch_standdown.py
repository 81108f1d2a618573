"""AutopilotWatch's stand-down: fence breach, failsafe (CRITICAL), a GUIDED the fence
entered; each held until a fresh hand-over into GUIDED."""

from __future__ import annotations

from companion.vehicle.watch import CRITICAL, FENCE_BREACH, FENCE_GUIDED, AutopilotWatch


def watch_in(guided: bool = True) -> AutopilotWatch:
    w = AutopilotWatch(3.0)
    w.on_heartbeat(armed=True, guided=guided, mode_name="GUIDED" if guided else "AUTO", now=0.0)
    return w


def beat(w: AutopilotWatch, guided: bool = True, critical: bool = False) -> None:
    w.on_heartbeat(armed=True, guided=guided, mode_name="GUIDED" if guided else "LOITER",
                   now=1.0, critical=critical)


def test_breach_holds_until_out_of_guided_and_back() -> None:
    w = watch_in()
    assert w.may_command
    w.on_fence(True)
    assert not w.may_command and w.why_not() == FENCE_BREACH
    w.on_fence(False)
    beat(w)
    assert not w.may_command and w.why_not() == FENCE_BREACH
    beat(w, guided=False)
    beat(w)
    assert w.may_command and w.why_not() == ""


def test_critical_holds_until_a_handover_with_it_gone() -> None:
    w = watch_in()
    beat(w, critical=True)
    assert not w.may_command and w.why_not() == CRITICAL
    beat(w, guided=False, critical=True)
    beat(w, critical=True)  # back in GUIDED, still failing
    assert not w.may_command
    beat(w, guided=False)
    beat(w)
    assert w.may_command


def test_guided_entered_during_a_breach_is_the_fences() -> None:
    w = watch_in(guided=False)
    w.on_fence(True)
    beat(w)  # FENCE_ACTION GUIDED
    assert not w.may_command and w.why_not() == FENCE_GUIDED
    w.on_fence(False)
    beat(w, guided=False)
    beat(w)
    assert w.may_command


def test_the_first_reason_is_kept() -> None:
    w = watch_in()
    w.on_fence(True)
    beat(w, critical=True)
    assert w.why_not() == FENCE_BREACH
