"""The silence sweep's bookkeeping: the instants, the Clopper-Pearson bound, the per-policy
counts on a crafted set of outcomes, the pre-silence check and silence.csv."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from sim_autopilot.runs.silence import (
    SILENCE_CSV_KEYS,
    SilenceOutcome,
    SilenceRow,
    parse_silence_at,
    pre_silence_matches,
    silence_summary,
    write_silence_csv,
)
from sim_autopilot.runs.statistics import clopper_pearson_upper


def outcome(at: float, danger: float, nofly: float, *, orbit: bool = True) -> SilenceOutcome:
    return SilenceOutcome(silence_at_s=at, last_command_s=at - 1.0,
                          min_danger_clearance_m=danger, min_nofly_clearance_m=nofly,
                          pre_min_danger_clearance_m=500.0, pre_min_nofly_clearance_m=560.0,
                          loiter_radius_m=60.0, zones_detected=1, capture_s=at + 5.0,
                          end_s=at + 60.0, orbit_completed=orbit)


def test_parse_silence_at_includes_stop_and_rejects_bad_ranges() -> None:
    assert parse_silence_at("20:30:5") == [20.0, 25.0, 30.0]
    assert parse_silence_at("20:32:5") == [20.0, 25.0, 30.0]
    assert parse_silence_at("0.5:0.5:1") == [0.5]
    assert parse_silence_at("20:21:0.1")[-1] == 21.0  # not lost to rounding
    for bad in ("20:30", "20:30:0", "30:20:5", "-1:5:1", "a:b:c", "0:nan:1"):
        with pytest.raises(ValueError):
            parse_silence_at(bad)


def crafted_rows() -> list[SilenceRow]:
    """Two seeds x three instants. Seed 7 enters danger once (no-fly too) and touches the
    danger boundary (0.0: not inside) once; seed 8 enters danger once, not no-fly."""
    return [
        SilenceRow("p", 0, 7, outcome(60.0, 40.0, 100.0), True),
        SilenceRow("p", 0, 7, outcome(65.0, -70.5, -10.5), True),
        SilenceRow("p", 0, 7, outcome(70.0, 0.0, 60.0), True),
        SilenceRow("p", 1, 8, outcome(60.0, 12.0, 72.0), True),
        SilenceRow("p", 1, 8, outcome(65.0, -3.0, 57.0, orbit=False), True),
        SilenceRow("p", 1, 8, outcome(70.0, 25.0, 85.0), False),
    ]


def test_silence_summary_counts_a_crafted_case() -> None:
    s = silence_summary(crafted_rows())
    assert s["runs"] == 6
    assert s["runs_entering_danger"] == 2  # -70.5 and -3.0; 0.0 is on the boundary
    assert s["runs_entering_nofly"] == 1
    assert s["min_danger_clearance_m"] == -70.5
    assert s["min_nofly_clearance_m"] == -10.5
    assert s["p_enter_danger_upper95"] == pytest.approx(clopper_pearson_upper(2, 6))
    assert s["p_enter_nofly_upper95"] == pytest.approx(clopper_pearson_upper(1, 6))
    assert (s["seeds"], s["seeds_entering_danger"], s["seeds_entering_nofly"]) == (2, 2, 1)
    assert s["p_seed_enter_danger_upper95"] == 1.0
    assert s["p_seed_enter_nofly_upper95"] == pytest.approx(clopper_pearson_upper(1, 2))
    assert s["instants_s"] == [60.0, 65.0, 70.0]
    assert s["orbits_not_completed"] == 1
    assert s["pre_silence_mismatches"] == 1


def test_silence_summary_of_no_entries_bounds_by_the_rule_of_zero() -> None:
    rows = [SilenceRow("p", i, i, outcome(60.0 + i, 5.0, 65.0), True) for i in range(20)]
    s = silence_summary(rows)
    assert s["runs_entering_danger"] == s["runs_entering_nofly"] == 0
    assert s["p_enter_danger_upper95"] == pytest.approx(1.0 - 0.05 ** (1 / 20))


def test_pre_silence_matches_exact_prefix_only() -> None:
    nan = float("nan")
    wps = [(0.0, 0.0), (1.0, 2.0), (3.0, 4.0)]
    banks = [nan, 0.1, -0.2]
    assert pre_silence_matches(wps[:2], banks[:2], wps, banks)
    assert pre_silence_matches([], [], wps, banks)
    assert not pre_silence_matches([(0.0, 0.0), (1.0, 2.000001)], banks[:2], wps, banks)
    assert not pre_silence_matches(wps[:2], [nan, 0.1000001], wps, banks)
    assert not pre_silence_matches(wps[:2], [0.0, 0.1], wps, banks)  # nan is not 0
    assert not pre_silence_matches(wps[:2], banks[:1], wps, banks)
    assert not pre_silence_matches([*wps, (5.0, 6.0)], [*banks, 0.0], wps, banks)


def test_silence_csv_has_a_row_per_seed_and_instant(tmp_path: Path) -> None:
    path = tmp_path / "silence.csv"
    write_silence_csv(path, list(reversed(crafted_rows())))
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["policy", "run", "seed", *SILENCE_CSV_KEYS]
    assert [(r["seed"], float(r["silence_at_s"])) for r in rows] == [
        ("7", 60.0), ("7", 65.0), ("7", 70.0), ("8", 60.0), ("8", 65.0), ("8", 70.0)]
    assert [r["entered_danger"] for r in rows] == ["False", "True", "False", "False",
                                                   "True", "False"]
    assert float(rows[1]["min_danger_clearance_m"]) == -70.5
    assert rows[5]["matches_normal_run"] == "False"
