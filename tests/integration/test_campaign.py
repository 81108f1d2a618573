"""In-process runs (run_one) and the Monte Carlo campaign: outputs, seeds, workers."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.guidance import GuidanceConfig, RadarModel
from companion.testing.site import short_scenario as scenario_dict
from sim_autopilot.runs.campaign import (
    COMPARED_METRICS,
    PER_RUN_KEYS,
    guidance_margin,
    run_campaign,
    run_tasks,
    table_markdown,
    tasks_for,
)
from sim_autopilot.runs.inprocess import RunResult, guidance_config_for, metrics_close, run_one
from sim_autopilot.runs.statistics import clopper_pearson_upper, holm
from sim_autopilot.world.nav_error import radar_model_for
from sim_autopilot.world.scenario import Scenario, load_scenario, parse_scenario
from sim_autopilot.world.scoring import bank_reversals

# A 25 s scenario in which the UAV's natural track crosses a small zone (the
# unconstrained policy enters it; the avoiding ones must not), with randomized starts.
SHORT: dict[str, Any] = scenario_dict(
    "short", 25, description="25 s, a small zone on the UAV's way"
)
POLICIES = ["none", "hierarchical"]
RUNS = 2
SEED = 11
COMPARED = ("mean_distance_error_m", "danger_waypoints", "nofly_waypoints",
            "min_nofly_clearance_m", "min_danger_clearance_m", "mode_switches",
            "bank_reversals", "position_nees_mean")


def short_scenario(duration_s: float | None = None) -> Scenario:
    sc = parse_scenario(SHORT, "short")
    return sc if duration_s is None else sc.model_copy(update={"duration_s": duration_s})


def same_value(x: Any, y: Any) -> bool:
    """Equal, with NaN (or JSON's null for it) equal to itself."""
    def norm(v: Any) -> Any:
        return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else v
    return bool(norm(x) == norm(y))


def same_run(a: RunResult, b: RunResult) -> None:
    """Identical flights (decision times aside)."""
    assert (a.policy, a.run, a.seed) == (b.policy, b.run, b.seed)
    for key in COMPARED:
        assert same_value(a.metrics[key], b.metrics[key]), key
    assert a.waypoints == b.waypoints
    assert a.estimates == b.estimates
    assert a.distance_errors == b.distance_errors
    assert a.modes == b.modes
    np.testing.assert_array_equal(a.banks, b.banks)


# -- run_one ------------------------------------------------------------------------

def test_run_one_is_deterministic_per_seed_and_seeds_differ() -> None:
    sc = short_scenario(15.0)
    a = run_one(sc, "hierarchical", 3)
    b = run_one(sc, "hierarchical", 3)
    same_run(a, b)
    assert metrics_close(a.metrics, b.metrics)
    c = run_one(sc, "hierarchical", 4)
    assert c.waypoints[0] != a.waypoints[0]
    assert c.metrics["mean_distance_error_m"] != a.metrics["mean_distance_error_m"]
    assert not metrics_close(a.metrics, c.metrics)


def test_run_one_result_shape() -> None:
    sc = short_scenario()
    r = run_one(sc, "none", 0, run=7)
    n = int(sc.duration_s)  # T = 1 s
    assert (r.run, r.seed, r.policy) == (7, 0, "none")
    assert set(r.metrics) == set(PER_RUN_KEYS)
    assert len(r.waypoints) == len(r.targets) == len(r.decision_times) == len(r.modes) == n
    assert len(r.banks) == n
    assert 0 < len(r.estimates) == len(r.distance_errors) == len(r.times) <= n
    assert all(t >= 0 for t in r.decision_times)
    assert r.metrics["mean_distance_error_m"] == pytest.approx(np.mean(r.distance_errors))
    assert r.metrics["mean_decision_time_s"] == pytest.approx(np.mean(r.decision_times))
    assert r.waypoints[0] != (SHORT["uav"]["north"], SHORT["uav"]["east"])  # randomized
    assert len(r.zones) == 1 and r.zones[0]["r_nofly"] == 25
    # on this short run the tracker has converged to metres, not hundreds of metres
    assert r.metrics["mean_distance_error_m"] < 20.0


def test_run_one_decision_metrics() -> None:
    sc = short_scenario()
    r = run_one(sc, "hierarchical", 2)
    m = r.metrics
    # one circle: the danger clearance is the no-fly clearance less the radii's difference
    zone = SHORT["obstacles"][0]
    assert m["min_danger_clearance_m"] == pytest.approx(
        m["min_nofly_clearance_m"] - (zone["r_danger"] - zone["r_nofly"]), abs=1e-9)
    if m["danger_waypoints"] > 0:  # a waypoint inside implies a negative continuous minimum
        assert m["min_danger_clearance_m"] < 0
    sent = [b for b in r.banks if not math.isnan(b)]
    assert m["bank_reversals"] == bank_reversals(sent)
    assert isinstance(m["mode_switches"], int) and m["mode_switches"] >= 0
    assert m["position_nees_mean"] > 0 and math.isfinite(m["position_nees_mean"])
    blind = run_one(sc, "none", 2).metrics
    assert blind["mode_switches"] == 0  # tracking only: TRACK throughout
    # a run shorter than the NEES start-up transient has no NEES
    assert math.isnan(run_one(short_scenario(10.0), "none", 2).metrics["position_nees_mean"])


def test_common_random_numbers_pair_the_policies() -> None:
    """Same seed, different policy: same start and same obstacle draw."""
    sc = short_scenario(3.0)
    a = run_one(sc, "none", 5)
    b = run_one(sc, "hierarchical", 5)
    assert a.waypoints[0] == b.waypoints[0]
    assert a.zones == b.zones
    assert a.targets[:3] == b.targets[:3]


def test_guidance_config_for_takes_scenario_limits_radar_and_policy() -> None:
    sc = short_scenario()
    cfg = guidance_config_for(sc, "penalty")
    assert cfg.guidance.policy == "penalty"
    assert cfg.limits == sc.uav.limits.to_limits()
    assert cfg.limits.bank_max == pytest.approx(math.radians(35))
    assert (cfg.radar.sigma_r, cfg.radar.sigma_phi) == (0.01, 0.0001)
    assert cfg.guidance.sensor_range_m == 500
    base = GuidanceConfig(radar=RadarModel(0.05, 0.001)).with_guidance(sensor_range_m=300.0,
                                                                       horizon=3)
    cfg2 = guidance_config_for(sc, "constrained", base)
    assert cfg2.guidance.policy == "constrained" and cfg2.guidance.horizon == 3
    # The radar is the sensor the sim plays (as a MAVLink run's scenario overrides):
    # a field config's radar section does not replace it; its guidance settings stay.
    assert cfg2.radar == radar_model_for(sc)
    assert cfg2.guidance.sensor_range_m == 300.0
    assert cfg2.limits == sc.uav.limits.to_limits()


# -- the reference scenario (the paper's Table I setting) ---------------------------

@pytest.fixture(scope="module")
def reference_runs() -> dict[str, RunResult]:
    # the zone is 1200 m east and the target drives east at 15 m/s: the UAV reaches
    # it at about t = 80 s, so 90 s covers the encounter
    sc = load_scenario("reference").model_copy(update={"duration_s": 90.0})
    return {p: run_one(sc, p, 0) for p in ("none", "constrained")}


def test_reference_policy_none_flies_into_the_nofly_zone(
    reference_runs: dict[str, RunResult],
) -> None:
    m = reference_runs["none"].metrics
    assert m["nofly_waypoints"] > 0
    assert m["danger_waypoints"] >= m["nofly_waypoints"]
    assert m["min_nofly_clearance_m"] < 0


def test_reference_constrained_keeps_out_of_the_danger_zone(
    reference_runs: dict[str, RunResult],
) -> None:
    none, con = reference_runs["none"], reference_runs["constrained"]
    assert con.waypoints[0] == none.waypoints[0]  # the same run (seed 0)
    assert con.metrics["danger_waypoints"] == 0
    assert con.metrics["nofly_waypoints"] == 0
    assert con.metrics["min_nofly_clearance_m"] > 0
    # it still tracks: the estimate error stays small
    assert con.metrics["mean_distance_error_m"] < 5.0


# -- the campaign --------------------------------------------------------------------

@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("campaign") / "out"
    summary = run_campaign(short_scenario(), POLICIES, RUNS, SEED, out, workers=2,
                           progress=False)
    return out, summary


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_float(x: Any) -> bool:
    return isinstance(x, float)


def _float_or_null(x: Any) -> bool:
    """An interval's end: null when unbounded (with 2 runs, always)."""
    return x is None or isinstance(x, float)


TOP = {"scenario": str, "runs": _is_int, "seed": _is_int, "horizon": _is_int,
       "decision_period_s": _is_float, "margin_m": _is_float, "policies": dict,
       "comparisons": list}
POLICY_KEYS = {"mean_distance_error_m": _is_float, "mean_decision_time_s": _is_float,
               "p99_decision_time_s": _is_float, "danger_waypoints_total": _is_int,
               "danger_waypoints_mean": _is_float, "nofly_waypoints_total": _is_int,
               "runs_with_nofly": _is_int, "fence_waypoints_total": _is_int,
               "min_nofly_clearance_m": _is_float,
               "min_danger_clearance_m": _is_float, "mode_switches_mean": _is_float,
               "bank_reversals_mean": _is_float, "position_nees_mean": _is_float,
               "runs_entering_danger": _is_int, "p_enter_danger_upper95": _is_float,
               "runs_entering_nofly": _is_int, "p_enter_nofly_upper95": _is_float,
               "shield_overridden_mean": _is_float,
               "shield_fell_back_mean": _is_float, "per_run": list}
PER_RUN = {"run": _is_int, "seed": _is_int, "mean_distance_error_m": _is_float,
           "mean_decision_time_s": _is_float, "danger_waypoints": _is_int,
           "nofly_waypoints": _is_int, "fence_waypoints": _is_int,
           "min_nofly_clearance_m": _is_float,
           "min_danger_clearance_m": _is_float, "mode_switches": _is_int,
           "bank_reversals": _is_int, "position_nees_mean": _is_float,
           "shield_overridden": _is_int, "shield_fell_back": _is_int}
COMPARISON = {"a": str, "b": str, "metric": str, "n": _is_int, "mean_diff": _is_float,
              "ci_low": _float_or_null, "ci_high": _float_or_null, "p_value": _is_float,
              "p_holm": _is_float}


def _check(obj: dict[str, Any], spec: dict[str, Any], where: str) -> None:
    assert set(obj) == set(spec), where
    for key, kind in spec.items():
        ok = isinstance(obj[key], kind) if isinstance(kind, type) else kind(obj[key])
        assert ok, f"{where}.{key} = {obj[key]!r}"


def test_summary_json_matches_the_documented_schema_exactly(
    campaign: tuple[Path, dict[str, Any]],
) -> None:
    out, returned = campaign
    doc = json.loads((out / "summary.json").read_text())
    assert doc == returned
    _check(doc, TOP, "summary")
    assert doc["scenario"] == "short" and doc["runs"] == RUNS and doc["seed"] == SEED
    assert doc["horizon"] == 5 and doc["decision_period_s"] == 1.0
    assert list(doc["policies"]) == POLICIES
    for name, pol in doc["policies"].items():
        _check(pol, POLICY_KEYS, name)
        assert len(pol["per_run"]) == RUNS
        for i, entry in enumerate(pol["per_run"]):
            _check(entry, PER_RUN, f"{name}.per_run.{i}")
            assert entry["run"] == i and entry["seed"] == SEED + i
    assert doc["margin_m"] == guidance_margin(guidance_config_for(short_scenario(), POLICIES[0]))
    assert [(c["a"], c["b"], c["metric"]) for c in doc["comparisons"]] == [
        ("none", "hierarchical", m) for m in COMPARED_METRICS]
    for i, c in enumerate(doc["comparisons"]):
        _check(c, COMPARISON, f"comparisons.{i}")


def test_the_documented_schema_names_every_key() -> None:
    """docs/conventions.md's summary.json block lists the keys the schema test checks."""
    text = (Path(__file__).resolve().parents[2] / "docs" / "conventions.md").read_text()
    block = text.split("**Campaign `summary.json`:**", 1)[1].split("```")[1]
    documented = set(re.findall(r'"(\w+)"', block))
    assert documented == set(TOP) | set(POLICY_KEYS) | set(PER_RUN) | set(COMPARISON)


def test_comparisons_are_paired_by_run(campaign: tuple[Path, dict[str, Any]]) -> None:
    _, doc = campaign
    for c in doc["comparisons"]:
        a = doc["policies"][c["a"]]["per_run"]
        b = doc["policies"][c["b"]]["per_run"]
        d = [x[c["metric"]] - y[c["metric"]] for x, y in zip(a, b, strict=True)]
        assert c["n"] == RUNS
        assert c["mean_diff"] == pytest.approx(np.mean(d))
        low = -math.inf if c["ci_low"] is None else c["ci_low"]
        high = math.inf if c["ci_high"] is None else c["ci_high"]
        assert low <= c["mean_diff"] <= high
        assert 0.0 <= c["p_value"] <= c["p_holm"] <= 1.0
    assert [c["p_holm"] for c in doc["comparisons"]] == pytest.approx(
        holm([c["p_value"] for c in doc["comparisons"]]))


def test_summary_aggregates_agree_with_the_per_run_entries(
    campaign: tuple[Path, dict[str, Any]],
) -> None:
    _, doc = campaign
    for pol in doc["policies"].values():
        per = pol["per_run"]
        assert pol["mean_distance_error_m"] == pytest.approx(
            np.mean([p["mean_distance_error_m"] for p in per]))
        assert pol["danger_waypoints_total"] == sum(p["danger_waypoints"] for p in per)
        assert pol["danger_waypoints_mean"] == pytest.approx(pol["danger_waypoints_total"] / RUNS)
        assert pol["nofly_waypoints_total"] == sum(p["nofly_waypoints"] for p in per)
        assert pol["fence_waypoints_total"] == sum(p["fence_waypoints"] for p in per)
        assert pol["runs_with_nofly"] == sum(p["nofly_waypoints"] > 0 for p in per)
        assert pol["min_nofly_clearance_m"] == min(p["min_nofly_clearance_m"] for p in per)
        assert pol["min_danger_clearance_m"] == min(p["min_danger_clearance_m"] for p in per)
        entering = sum(p["min_danger_clearance_m"] < 0 for p in per)
        assert pol["runs_entering_danger"] == entering
        assert pol["p_enter_danger_upper95"] == clopper_pearson_upper(entering, RUNS)
        entering = sum(p["min_nofly_clearance_m"] < 0 for p in per)
        assert pol["runs_entering_nofly"] == entering
        assert pol["p_enter_nofly_upper95"] == clopper_pearson_upper(entering, RUNS)
        assert pol["mode_switches_mean"] == pytest.approx(
            np.mean([p["mode_switches"] for p in per]))
        assert pol["bank_reversals_mean"] == pytest.approx(
            np.mean([p["bank_reversals"] for p in per]))
        assert pol["position_nees_mean"] == pytest.approx(
            np.mean([p["position_nees_mean"] for p in per]))
        assert pol["p99_decision_time_s"] >= min(p["mean_decision_time_s"] for p in per)
    assert doc["policies"]["none"]["danger_waypoints_total"] > 0
    assert doc["policies"]["none"]["runs_with_nofly"] >= 1
    assert doc["policies"]["none"]["runs_entering_danger"] >= 1


def test_run_i_uses_seed_s_plus_i_for_every_policy(
    campaign: tuple[Path, dict[str, Any]],
) -> None:
    _, doc = campaign
    for pol in doc["policies"].values():
        assert [p["seed"] for p in pol["per_run"]] == [SEED + i for i in range(RUNS)]
    # and the seed is really the one flown: re-fly run 1 of one policy directly
    direct = run_one(short_scenario(), "hierarchical", SEED + 1)
    entry = doc["policies"]["hierarchical"]["per_run"][1]
    for key in COMPARED:
        assert same_value(entry[key], direct.metrics[key]), key


def test_tasks_for_pairs_every_policy_with_seed_s_plus_i() -> None:
    tasks = tasks_for(short_scenario(), ["a", "b", "c"], 3, 100, None)
    assert [(t.policy, t.run, t.seed) for t in tasks] == [
        (p, i, 100 + i) for i in range(3) for p in ("a", "b", "c")]


def test_table_md_has_a_row_per_run_plus_mean_and_std(
    campaign: tuple[Path, dict[str, Any]],
) -> None:
    out, doc = campaign
    text = (out / "table.md").read_text()
    assert text == table_markdown(doc)
    rows = [ln for ln in text.splitlines() if ln.startswith("|")]
    # the safety table leads: k/n runs entering and the bound, per policy
    assert rows[0].startswith("| policy | runs entering danger | P(enter danger) <= |")
    for p in POLICIES:
        s = doc["policies"][p]
        assert (f"| {p} | {s['runs_entering_danger']}/{RUNS} "
                f"| {s['p_enter_danger_upper95']:.3g} | {s['runs_entering_nofly']}/{RUNS} "
                f"| {s['p_enter_nofly_upper95']:.3g} |") in rows[2 + POLICIES.index(p)]
    rows = rows[2 + len(POLICIES):]
    header = [c.strip() for c in rows[0].strip("|").split("|")]
    n_cols = 1 + 4 * len(POLICIES)
    assert len(header) == n_cols
    body = {r.strip("|").split("|")[0].strip(): [c.strip() for c in r.strip("|").split("|")]
            for r in rows[2:]}
    for label in [*(str(i + 1) for i in range(RUNS)), "**mean**", "**std**"]:
        assert label in body, label
        assert len(body[label]) == n_cols
    for p in POLICIES:
        col = header.index(f"Waypoints in Danger Zone {p}")
        per = doc["policies"][p]["per_run"]
        for i in range(RUNS):
            assert int(body[str(i + 1)][col]) == per[i]["danger_waypoints"]
        assert float(body["**mean**"][col]) == pytest.approx(
            np.mean([r["danger_waypoints"] for r in per]), abs=1e-4)
        assert float(body["**std**"][col]) == pytest.approx(
            np.std([r["danger_waypoints"] for r in per]), abs=1e-4)
        col = header.index(f"Distance Error (m) {p}")
        assert float(body["1"][col]) == pytest.approx(per[0]["mean_distance_error_m"], abs=1e-4)
    for p in POLICIES:  # the per-policy footer
        assert any(ln.startswith(f"| {p} |") for ln in rows)
    assert "min danger clearance, smallest run (m)" in text and "bank reversals / run" in text
    assert f"Safety margin of the avoidance policies: {doc['margin_m']:.1f} m." in text
    paired = [r for r in rows if r.startswith("| none - hierarchical |")]
    assert len(paired) == len(COMPARED_METRICS)
    for row, c in zip(paired, doc["comparisons"], strict=True):
        cells = [x.strip() for x in row.strip("|").split("|")]
        assert cells[1] == c["metric"] and int(cells[2]) == c["n"]
        assert float(cells[3]) == pytest.approx(c["mean_diff"], rel=1e-3, abs=1e-9)


def test_runs_csv_has_a_header_and_a_row_per_policy_and_run(
    campaign: tuple[Path, dict[str, Any]],
) -> None:
    out, doc = campaign
    with (out / "runs.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["policy", "run", "seed", *PER_RUN_KEYS]
    assert len(rows) == 1 + RUNS * len(POLICIES)
    seen = set()
    for row in rows[1:]:
        rec = dict(zip(rows[0], row, strict=True))
        run, seed = int(rec["run"]), int(rec["seed"])
        assert seed == SEED + run
        entry = doc["policies"][rec["policy"]]["per_run"][run]
        assert int(rec["danger_waypoints"]) == entry["danger_waypoints"]
        assert float(rec["mean_distance_error_m"]) == pytest.approx(
            entry["mean_distance_error_m"], rel=1e-12)
        seen.add((rec["policy"], run))
    assert seen == {(p, i) for p in POLICIES for i in range(RUNS)}


@pytest.mark.parametrize("name", ["trajectories.png", "trajectories_worst.png",
                                  "distance_error.png", "decision_time.png", "bank.png"])
def test_campaign_writes_the_figures(campaign: tuple[Path, dict[str, Any]], name: str) -> None:
    out, _ = campaign
    data = (out / name).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 5_000


def test_results_identical_with_one_and_two_workers(
    campaign: tuple[Path, dict[str, Any]],
) -> None:
    _, doc = campaign  # the campaign ran with workers=2
    tasks = tasks_for(short_scenario(), POLICIES, RUNS, SEED, None)
    calls: list[tuple[int, int]] = []
    serial = run_tasks(tasks, workers=1, progress=lambda d, n: calls.append((d, n)))
    assert calls == [(i + 1, len(tasks)) for i in range(len(tasks))]
    assert [(r.policy, r.run, r.seed) for r in serial] == [(t.policy, t.run, t.seed)
                                                            for t in tasks]
    for r in serial:
        entry = doc["policies"][r.policy]["per_run"][r.run]
        for key in COMPARED:
            assert same_value(entry[key], r.metrics[key]), (r.policy, r.run, key)
