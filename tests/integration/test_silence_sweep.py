"""The companion-silence sweep end to end: a silent run sends nothing after its instant,
flies the normal run's path up to it, is scored on the path after it, flies the fallback
past the end of the run; the campaign's silence block, silence.csv and the CLI flag."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from companion.testing.site import short_scenario
from sim_autopilot.cli import main
from sim_autopilot.runs.campaign import run_campaign
from sim_autopilot.runs.inprocess import run_one
from sim_autopilot.world.scenario import Scenario, parse_scenario

SEED = 11


def scenario(duration_s: float) -> Scenario:
    return parse_scenario(short_scenario("silence", duration_s), "silence")


@pytest.mark.parametrize("silence_at", [12.0, 12.5])
def test_a_silent_companion_sends_nothing_from_the_silence_on(silence_at: float) -> None:
    sc = scenario(25.0)
    normal = run_one(sc, "hierarchical", SEED)
    silent = run_one(sc, "hierarchical", SEED, silence_at=silence_at)
    assert any(t >= silence_at for t, _ in normal.commands)  # it would have commanded
    before = [c for c in normal.commands if c[0] < silence_at]
    assert silent.commands == before
    assert {kind for _, kind in before} >= {"SET_ATTITUDE_TARGET", "GUIDED_CHANGE_SPEED"}
    assert silent.silence is not None
    last_decision = math.ceil(silence_at) - 1.0  # T = 1 s: the last instant before it
    assert silent.silence.last_command_s == before[-1][0] == last_decision


def test_the_silent_run_flies_the_normal_run_up_to_the_silence() -> None:
    sc = scenario(25.0)
    normal = run_one(sc, "hierarchical", SEED)
    silent = run_one(sc, "hierarchical", SEED, silence_at=12.5)
    k = 13  # the decisions at 0 .. 12 s
    assert len(silent.waypoints) == k
    assert silent.waypoints == normal.waypoints[:k]
    assert silent.estimates == normal.estimates[:k]
    assert silent.distance_errors == normal.distance_errors[:k]
    np.testing.assert_array_equal(silent.banks, normal.banks[:k])
    assert silent.waypoints != run_one(sc, "hierarchical", SEED + 1,
                                       silence_at=12.5).waypoints


def test_the_clearance_is_that_of_the_path_after_the_silence() -> None:
    sc = scenario(40.0)
    normal = run_one(sc, "none", SEED)  # flies through the zone at about 20 s
    assert normal.metrics["min_danger_clearance_m"] < 0.0
    late = run_one(sc, "none", SEED, silence_at=30.0).silence
    assert late is not None
    assert late.pre_min_danger_clearance_m == normal.metrics["min_danger_clearance_m"]
    assert late.min_danger_clearance_m > 0.0 and not late.entered_danger
    assert late.min_nofly_clearance_m == pytest.approx(late.min_danger_clearance_m + 35.0)
    early = run_one(sc, "none", SEED, silence_at=8.0).silence
    assert early is not None
    assert early.pre_min_danger_clearance_m > 0.0  # still outside at the silence
    assert early.entered_danger  # the fallback carries it in


def test_the_fallback_is_flown_for_an_orbit_past_the_end_of_the_run() -> None:
    sc = scenario(25.0)
    out = run_one(sc, "hierarchical", SEED, silence_at=24.0).silence
    assert out is not None
    assert out.orbit_completed
    assert out.capture_s >= 24.0 + 3.0  # after the forced roll's lapse
    # one orbit of a 60 m circle at no more than AIRSPEED_MAX (30 m/s, calm air)
    assert out.end_s - out.capture_s >= 2.0 * math.pi * out.loiter_radius_m / 30.0
    assert out.end_s > sc.duration_s


def campaign(out: Path, workers: int, silence_at: tuple[float, ...] = (5.0, 10.0)
             ) -> dict[str, Any]:
    return run_campaign(scenario(15.0), ["hierarchical"], 2, SEED, out, workers=workers,
                        progress=False, plots=False, silence_at=silence_at)


def test_campaign_writes_the_silence_block_and_csv_alike_on_a_pool(tmp_path: Path) -> None:
    summary = campaign(tmp_path / "pool", workers=2)
    pol = summary["policies"]["hierarchical"]
    assert len(pol["per_run"]) == 2  # the silent runs are not normal runs
    s = pol["silence"]
    assert s["runs"] == 4 and s["seeds"] == 2 and s["instants_s"] == [5.0, 10.0]
    assert s["pre_silence_mismatches"] == 0
    with (tmp_path / "pool" / "silence.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["seed"], r["silence_at_s"]) for r in rows] == [
        ("11", "5.0"), ("11", "10.0"), ("12", "5.0"), ("12", "10.0")]
    assert s["runs_entering_danger"] == sum(float(r["min_danger_clearance_m"]) < 0
                                            for r in rows)
    assert s["min_danger_clearance_m"] == min(float(r["min_danger_clearance_m"])
                                              for r in rows)
    written = json.loads((tmp_path / "pool" / "summary.json").read_text())
    assert written["policies"]["hierarchical"]["silence"]["runs"] == 4
    campaign(tmp_path / "serial", workers=1)
    assert ((tmp_path / "serial" / "silence.csv").read_text()
            == (tmp_path / "pool" / "silence.csv").read_text())


def test_campaign_without_silence_writes_no_silence(tmp_path: Path) -> None:
    summary = campaign(tmp_path, workers=1, silence_at=())
    assert "silence" not in summary["policies"]["hierarchical"]
    assert not (tmp_path / "silence.csv").exists()


def test_cli_silence_at(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(short_scenario("cli_silence", 8), sort_keys=False))
    out = tmp_path / "out"
    base = ["campaign", "--scenario", str(path), "--runs", "1", "--policies", "none",
            "--no-plots", "--out", str(out)]
    assert main([*base, "--silence-at", "2:6:2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policies"]["none"]["silence"]["instants_s"] == [2.0, 4.0, 6.0]
    assert main([*base, "--silence-at", "2:8:2"]) == 2  # 8 s is the run's end
    assert "--silence-at" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main([*base, "--silence-at", "6:2:2"])
    assert exc.value.code == 2
