"""The mode announcer (``companion.loop.ModeAnnouncer``): STATUSTEXT (and so the info
log) reports a mode change once it is settled; ``changes`` counts every change."""

from __future__ import annotations

from typing import Any

from companion.loop import ModeAnnouncer
from companion.types import Mode
from companion.vehicle.port import Severity

TRACK, AVOID, COAST, IDLE = Mode.TRACK, Mode.AVOID, Mode.COAST, Mode.IDLE


class Port:
    """Just the status lines of a vehicle port."""

    def __init__(self) -> None:
        self.status: list[tuple[str, Severity]] = []

    def report_status(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.status.append((text, severity))


def announcer(settle: int = 3) -> tuple[ModeAnnouncer, Port]:
    port = Port()
    port_any: Any = port
    return ModeAnnouncer(port_any, settle=settle), port


def texts(port: Port) -> list[str]:
    return [t for t, _ in port.status]


def test_chatter_is_announced_once_and_its_end_once_settled() -> None:
    ann, port = announcer(settle=3)
    modes = [TRACK] * 3 + [AVOID, TRACK] * 10 + [TRACK] * 3
    for m in modes:
        ann.update(m)
    assert texts(port) == ["TRACK", "AVOID", "TRACK"]
    assert ann.changes == 1 + 20  # every change of the given mode, settled or not
    assert ann.mode == TRACK and ann.announced == (TRACK, "")


def test_leaving_avoid_waits_for_settle_updates() -> None:
    ann, port = announcer(settle=3)
    ann.update(TRACK)
    ann.update(AVOID)
    assert not ann.update(TRACK)
    assert not ann.update(TRACK)
    assert ann.mode == TRACK and ann.announced == (AVOID, "")
    assert ann.update(TRACK)
    assert texts(port) == ["TRACK", "AVOID", "TRACK"]


def test_entering_avoid_idle_and_other_changes_are_announced_at_once() -> None:
    ann, port = announcer(settle=5)
    assert ann.update(COAST, "no track yet")
    assert ann.update(TRACK)
    assert ann.update(AVOID)
    assert ann.update(IDLE, "not GUIDED")  # out of AVOID, but IDLE: at once
    assert ann.update(TRACK)
    assert ann.update(COAST, "radar stale")
    assert ann.update(COAST, "no track yet")  # a new reason: INFO
    assert texts(port) == ["COAST: no track yet", "TRACK", "AVOID", "IDLE: not GUIDED",
                           "TRACK", "COAST: radar stale", "COAST: no track yet"]
    severities = [s for _, s in port.status]
    assert severities == [Severity.NOTICE] * 6 + [Severity.INFO]


def test_settle_one_announces_every_change() -> None:
    ann, port = announcer(settle=1)
    for m in [TRACK, AVOID, TRACK, AVOID, TRACK]:
        ann.update(m)
    assert texts(port) == ["TRACK", "AVOID", "TRACK", "AVOID", "TRACK"]


def test_repeated_mode_is_not_announced_again() -> None:
    ann, port = announcer()
    for _ in range(5):
        ann.update(TRACK)
    assert texts(port) == ["TRACK"] and ann.changes == 1
