"""Fixtures of the report's tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from report_logs import field_records, write_decisions, write_field_tlog


@pytest.fixture
def field_run(tmp_path: Path) -> Path:
    run = tmp_path / "logs" / "20260101T000000Z"
    write_decisions(run, field_records())
    write_field_tlog(run)
    return run
