"""An expired zone is forgotten with a line in the info log naming it (source and id),
so an operator can tell why the companion stopped avoiding it."""

from __future__ import annotations

import logging

import pytest

from companion.types import Zone
from companion.vehicle.zones import ZoneBook


def test_an_expired_zone_is_logged_by_source_and_id(caplog: pytest.LogCaptureFixture) -> None:
    book = ZoneBook(timeout_s=5.0)
    book.put("sensor", 7, Zone(7, 0.0, 300.0, 30.0, 60.0), seen=0.0)
    caplog.set_level(logging.INFO, "companion.vehicle.zones")
    assert book.in_view(5.0) != ()  # exactly the timeout: still avoided
    assert caplog.records == []
    assert book.in_view(5.1) == ()
    assert [(r.levelno, r.getMessage()) for r in caplog.records] == [
        (logging.INFO, "zone sensor 7 expired")]
