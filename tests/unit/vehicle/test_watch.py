"""The autopilot watch: heard, armed and GUIDED, or why not."""

from __future__ import annotations

from companion.vehicle.watch import AutopilotWatch


def test_commanding_needs_heard_armed_and_guided() -> None:
    w = AutopilotWatch(2.0)
    assert not w.may_command and w.why_not() == "no autopilot yet"
    assert w.on_heartbeat(armed=False, guided=True, mode_name="GUIDED", now=0.0)
    assert not w.may_command and w.why_not() == "not armed"
    assert not w.on_heartbeat(armed=True, guided=False, mode_name="FBWA", now=0.5)
    assert not w.may_command and not w.guided_armed and w.why_not() == "not GUIDED (FBWA)"
    w.on_heartbeat(armed=True, guided=True, mode_name="GUIDED", now=1.0)
    assert w.may_command and w.guided_armed and w.mode_name == "GUIDED"


def test_a_missing_heartbeat_stops_commanding_once() -> None:
    w = AutopilotWatch(2.0)
    w.on_heartbeat(armed=True, guided=True, mode_name="GUIDED", now=10.0)
    assert not w.check(12.0)  # exactly the timeout: still up
    assert w.check(12.1)
    assert not w.up and not w.may_command and w.why_not() == "autopilot link lost"
    assert not w.check(20.0)  # once
    assert w.on_heartbeat(armed=True, guided=True, mode_name="GUIDED", now=21.0)
    assert w.may_command and w.ever_seen
