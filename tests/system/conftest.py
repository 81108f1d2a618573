"""Fixtures of the system tests (real processes over UDP on 127.0.0.1)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from sim_autopilot.testing.processes import ProcessLoop


@pytest.fixture
def loops() -> Iterator[list[ProcessLoop]]:
    """Append the process loops a test starts: they are killed when it ends."""
    made: list[ProcessLoop] = []
    yield made
    for loop in made:
        loop.close()
