"""Reading a run's logs for the report: bad lines, a torn last line, the run directory,
and the tlog's series on the autopilot clock."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from report_logs import record, write_decisions, write_field_tlog

from companion.report.load import find_run_dir, load_flight, read_decision_lines


def test_a_corrupt_line_is_skipped_and_named_as_bad_input(tmp_path: Path) -> None:
    path = write_decisions(tmp_path, [record(0.0), record(1.0)])
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "{not json", "[1, 2]", '{"time": "x"}', lines[1]])
                    + "\n")
    records, problems = read_decision_lines(path)
    assert [r["time"] for r in records] == [0.0, 1.0]
    assert len(problems) == 1 and problems[0].bad_input
    assert "3 corrupt line(s)" in problems[0].text and "line 2, 3, 4" in problems[0].text
    assert str(path) in problems[0].line()


def test_a_torn_last_line_is_noted_but_not_bad_input(tmp_path: Path) -> None:
    path = write_decisions(tmp_path, [record(0.0), record(1.0)])
    path.write_text(path.read_text() + json.dumps(record(2.0))[:40])  # no newline: torn
    records, problems = read_decision_lines(path)
    assert len(records) == 2
    assert [p.bad_input for p in problems] == [False]
    assert "cut short" in problems[0].text


def test_an_empty_decision_log_is_bad_input(tmp_path: Path) -> None:
    path = tmp_path / "decisions.jsonl"
    path.write_text("")
    records, problems = read_decision_lines(path)
    assert records == [] and [p.bad_input for p in problems] == [True]
    assert "no decision records" in problems[0].text


def test_the_run_directory_is_found_below_a_log_root(tmp_path: Path) -> None:
    older = tmp_path / "out" / "logs" / "20260101T000000Z"
    newer = tmp_path / "out" / "logs" / "20260102T000000Z"
    write_decisions(older, [record(0.0)])
    write_decisions(newer, [record(0.0)])
    assert find_run_dir(newer) == newer
    assert find_run_dir(tmp_path / "out" / "logs") == newer
    assert find_run_dir(tmp_path / "out") == newer  # a demo's --out
    with pytest.raises(FileNotFoundError, match="no such directory"):
        find_run_dir(tmp_path / "missing")


def test_a_directory_without_logs_is_refused(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"no decisions\.jsonl or mavlink\.tlog"):
        find_run_dir(tmp_path / "empty")


def test_tlog_series_are_on_the_autopilot_clock(field_run: Path) -> None:
    flight = load_flight(field_run)
    tl = flight.tlog
    assert tl is not None
    assert tl.policies == [(0.0, "constrained")] and flight.policy == "constrained"
    assert len(tl.positions) == 300 and tl.positions[-1] == pytest.approx(29.9)
    assert len(tl.heartbeat_wall) == 30 - 6  # silent from 10 s to 16 s
    assert len(tl.attitude) == 300 and math.degrees(tl.attitude[0][1]) == pytest.approx(8.0)
    assert tl.bank_targets and math.degrees(tl.bank_targets[0][1]) == pytest.approx(10.0)
    assert tl.speed_commands[0] == (0.0, 20.0)
    assert [(t, text) for t, _, text in tl.statustexts] == [
        (pytest.approx(0.1), "TRACK"), (pytest.approx(20.0), "IDLE: not GUIDED (FBWA)")]
    assert dict(tl.refusals) == {
        "MAV_CMD_GUIDED_CHANGE_SPEED (43000): MAV_RESULT_DENIED": 1}
    assert flight.problems == [] and flight.decision_period == 1.0


def test_missing_logs_are_problems_not_errors(tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_field_tlog(run, seconds=3)
    flight = load_flight(run)
    assert flight.decisions == [] and flight.tlog is not None
    assert [p.bad_input for p in flight.problems] == [True]
    assert "no decision log" in flight.problems[0].text
    run2 = tmp_path / "run2"
    write_decisions(run2, [record(0.0)])
    flight2 = load_flight(run2)
    assert flight2.tlog is None and not flight2.bad_input
    assert "no tlog" in flight2.problems[0].text
