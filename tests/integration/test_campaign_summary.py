"""The campaign's summary by hand: aggregates, safety counts, comparisons, strict JSON, the
zones drawn, and a field config's fallback section reaching the campaign."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.guidance import GuidanceConfig
from companion.testing.site import short_scenario as scenario_dict
from sim_autopilot.runs.campaign import (
    COMPARED_METRICS,
    guidance_margin,
    run_campaign,
    safety,
    summarise,
    table_markdown,
)
from sim_autopilot.runs.inprocess import RunResult, run_one
from sim_autopilot.runs.statistics import clopper_pearson_upper
from sim_autopilot.world.scenario import Scenario, parse_scenario

#: The campaign tests' 25 s scenario: the UAV's natural track crosses a small zone.
SHORT: dict[str, Any] = scenario_dict("short", 25, description="a small zone on the way")


def short_scenario(duration_s: float) -> Scenario:
    """The campaign tests' short scenario, flown for ``duration_s``."""
    return parse_scenario(SHORT, "short").model_copy(update={"duration_s": duration_s})



def _result(policy: str, run: int, err: float, danger: int, nofly: int, clear: float,
            times: list[float], switches: int = 0, reversals: int = 0,
            nees: float = 2.0) -> RunResult:
    return RunResult(run, 100 + run, policy, {
        "mean_distance_error_m": err, "mean_decision_time_s": float(np.mean(times)),
        "danger_waypoints": danger, "nofly_waypoints": nofly, "fence_waypoints": nofly // 2,
        "min_nofly_clearance_m": clear, "min_danger_clearance_m": clear - 10.0,
        "mode_switches": switches,
        "bank_reversals": reversals, "position_nees_mean": nees,
        "shield_overridden": run, "shield_fell_back": 2 * run,
    }, decision_times=times)


def test_summarise_aggregates_by_hand() -> None:
    results = [
        _result("penalty", 1, 3.0, 4, 0, 8.0, [0.1, 0.3], 3, 5, 4.0),
        _result("penalty", 0, 1.0, 2, 1, -5.0, [0.2, 0.2], 1, 2, math.nan),
        _result("constrained", 0, 2.0, 0, 0, 30.0, [0.05]),
        _result("constrained", 1, 4.0, 0, 0, 25.0, [0.05], 2, 1, 3.0),
    ]
    cfg = GuidanceConfig().with_guidance(horizon=7, decision_period_s=0.5)
    doc = summarise(short_scenario(25.0), results, 2, 100, cfg)
    assert (doc["horizon"], doc["decision_period_s"], doc["runs"], doc["seed"]) == (7, 0.5, 2, 100)
    assert list(doc["policies"]) == ["penalty", "constrained"]  # first-seen order
    pen = doc["policies"]["penalty"]
    assert [p["run"] for p in pen["per_run"]] == [0, 1]  # sorted by run
    assert pen["mean_distance_error_m"] == 2.0
    assert pen["mean_decision_time_s"] == pytest.approx(0.2)
    assert pen["p99_decision_time_s"] == pytest.approx(np.percentile([0.1, 0.3, 0.2, 0.2], 99))
    assert (pen["danger_waypoints_total"], pen["danger_waypoints_mean"]) == (6, 3.0)
    assert (pen["nofly_waypoints_total"], pen["runs_with_nofly"]) == (1, 1)
    assert pen["min_nofly_clearance_m"] == -5.0
    assert pen["min_danger_clearance_m"] == -15.0
    assert (pen["mode_switches_mean"], pen["bank_reversals_mean"]) == (2.0, 3.5)
    assert pen["position_nees_mean"] == 4.0  # the run without a NEES is left out
    assert (pen["shield_overridden_mean"], pen["shield_fell_back_mean"]) == (0.5, 1.0)
    con = doc["policies"]["constrained"]
    assert (con["danger_waypoints_total"], con["runs_with_nofly"]) == (0, 0)
    assert con["min_nofly_clearance_m"] == 25.0
    assert con["position_nees_mean"] == 2.5
    assert doc["margin_m"] == guidance_margin(cfg)
    # penalty - constrained, paired by run: errors (1 - 2, 3 - 4), danger (2 - 0, 4 - 0)
    comps = {c["metric"]: c for c in doc["comparisons"]}
    assert set(comps) == set(COMPARED_METRICS)
    assert all((c["a"], c["b"], c["n"]) == ("penalty", "constrained", 2) for c in comps.values())
    assert comps["mean_distance_error_m"]["mean_diff"] == -1.0
    assert comps["mean_distance_error_m"]["ci_low"] == comps["mean_distance_error_m"][
        "ci_high"] == -1.0  # the same difference in both runs
    assert comps["danger_waypoints"]["mean_diff"] == 3.0
    # differences (2, 4): a quarter of the resamples are (4, 4), t* = +inf >= t = 3,
    # a quarter (2, 2), t* = -inf, and the rest have t* = 0: p = 2 / 4, no bounded end
    assert comps["danger_waypoints"]["p_value"] == pytest.approx(0.5, abs=0.03)
    assert comps["nofly_waypoints"]["mean_diff"] == 0.5
    assert comps["min_danger_clearance_m"]["mean_diff"] == pytest.approx(
        ((-15.0 - 20.0) + (-2.0 - 15.0)) / 2)
    md = table_markdown(doc)
    assert "| 1 |" in md and "| 2 |" in md and "| **mean** |" in md and "| **std** |" in md
    assert "| penalty - constrained | danger_waypoints | 2 | 3 | [-inf, inf] |" in md
    assert "| penalty - constrained | nofly_waypoints | 2 | 0.5 | [-inf, inf] |" in md
    # penalty's run 0 dips to -5 m (no-fly) and -15 m (danger), run 1 to 8 and -2 m
    assert (pen["runs_entering_danger"], pen["runs_entering_nofly"]) == (2, 1)
    assert pen["p_enter_danger_upper95"] == 1.0  # 2 of 2
    assert pen["p_enter_nofly_upper95"] == pytest.approx(0.95 ** 0.5)  # 1 of 2
    assert (con["runs_entering_danger"], con["runs_entering_nofly"]) == (0, 0)
    assert con["p_enter_danger_upper95"] == pytest.approx(1 - 0.05 ** 0.5)  # 0 of 2
    assert "| constrained | 0/2 | 0.776 | 0/2 | 0.776 | 0.00 | 0.00 |" in md
    assert "| penalty | 2/2 | 1 | 1/2 | 0.975 | 3.00 | 0.50 |" in md


def test_a_run_enters_when_its_continuous_clearance_goes_below_zero() -> None:
    """On the boundary (0 m) is not in; 1 mm inside is; no obstacle (inf) is not."""
    per = [{"min_danger_clearance_m": d, "min_nofly_clearance_m": f}
           for d, f in ((-0.001, 4.0), (0.0, 10.0), (3.0, 17.0), (math.inf, math.inf),
                        (-20.0, -0.5))]
    s = safety(per)
    assert (s["runs_entering_danger"], s["runs_entering_nofly"]) == (2, 1)
    assert s["p_enter_danger_upper95"] == clopper_pearson_upper(2, 5)
    assert s["p_enter_nofly_upper95"] == clopper_pearson_upper(1, 5)


def test_a_comparison_without_any_difference_is_not_printed_as_an_interval() -> None:
    """Two policies that flew a metric identically: "no difference in n runs", p = 1,
    never "0 [0, 0]" (which reads as a measured certainty)."""
    results = [_result(p, i, 2.0 + i, 0, 0, 30.0 - i, [0.05]) for p in ("a", "b")
               for i in range(3)]
    doc = summarise(short_scenario(25.0), results, 3, 0, GuidanceConfig())
    md = table_markdown(doc)
    for metric in COMPARED_METRICS:
        assert f"| a - b | {metric} | 3 | 0 | no difference in 3 runs | 1 | 1 |" in md
    assert "[0, 0]" not in md


def test_guidance_margin_reads_the_configured_margin() -> None:
    """``guidance.margin_m``, the one margin every avoidance policy keeps."""
    assert guidance_margin(GuidanceConfig().with_guidance(margin_m=7.5)) == 7.5
    assert guidance_margin(GuidanceConfig().with_guidance(margin_m=0.0)) == 0.0


def test_summary_json_is_strict_json_without_obstacles(tmp_path: Path) -> None:
    sc = short_scenario(6.0).model_copy(update={"obstacles": []})
    run_campaign(sc, ["none"], 1, 0, tmp_path, progress=False, plots=False)

    def reject(token: str) -> Any:
        raise ValueError(f"non-JSON constant {token}")

    json.loads((tmp_path / "summary.json").read_text(), parse_constant=reject)


def test_a_moving_zone_is_drawn_at_the_encounter(tmp_path: Path) -> None:
    from sim_autopilot.runs.plots import encounter_time, plot_trajectories

    zone = {"north": 0.0, "east": 100.0, "r_nofly": 5.0, "r_danger": 10.0,
            "vel_north": 0.0, "vel_east": -10.0, "minor_ratio": 1.0, "orientation": 0.0}
    # a UAV parked at (0, 40): the zone's centre passes it at t = 6 s
    parked = RunResult(0, 0, "penalty", {"danger_waypoints": 0, "nofly_waypoints": 0,
                                         "min_danger_clearance_m": -10.0},
                       waypoints=[(0.0, 40.0)] * 10, waypoint_times=[float(t) for t in range(10)],
                       targets=[(0.0, 0.0)] * 10, zones=[zone])
    assert encounter_time(zone, [parked]) == 6.0
    sc = short_scenario(10.0)
    plot_trajectories(tmp_path / "t.png", sc, [parked], "moving")
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("fallback", ["{reposition: false}", "{loiter_radius_m: 90}"])
def test_a_field_configs_fallback_section_reaches_the_campaigns_step(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fallback: str
) -> None:
    """``sim-autopilot campaign --config`` flies the file's ``fallback:`` as the service
    does: no loiter point without ``reposition``, else the file's loiter radius."""
    from companion.config import load_config
    from sim_autopilot.runs.inprocess import SimVehicle

    path = tmp_path / "field.yaml"
    path.write_text(f"fallback: {fallback}\n")
    sent: list[float] = []
    monkeypatch.setattr(SimVehicle, "reposition",
                        lambda self, *_: sent.append(self.loiter_radius_m))
    run_one(short_scenario(10.0), "hierarchical", 0, load_config(str(path)).guidance_config())
    assert sent == [] if "false" in fallback else sent and set(sent) == {90.0}
