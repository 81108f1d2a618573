"""The Monte Carlo campaign (docs/conventions.md, Command lines): Table I and Figures 2-5,
in-process.

Run ``i`` uses seed ``S + i`` for every policy (common random numbers), so policies
are compared run by run (:mod:`sim_autopilot.runs.statistics`: paired differences, their
bootstrap-t interval and p-value, Holm-adjusted over the campaign). Safety leads with
the runs whose flown path entered a zone (continuous clearance below 0) and the
Clopper-Pearson bound on that per-run probability. Runs are independent, so they
spread over K local processes (``--workers``) or a dask.distributed cluster
(``--executor dask --scheduler ADDRESS``); results are keyed by (policy, run) and do
not depend on where they ran. With ``silence_at`` every run is also flown silent from each
instant (:mod:`sim_autopilot.runs.silence`), as tasks of the same pool.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion import limit_blas_threads
from companion.guidance import GuidanceConfig
from sim_autopilot.runs.inprocess import RunResult, guidance_config_for, run_one
from sim_autopilot.runs.silence import (
    SilenceRow,
    pre_silence_matches,
    silence_summary,
    write_silence_csv,
)
from sim_autopilot.runs.statistics import clopper_pearson_upper, compare_policies
from sim_autopilot.world.scenario import Scenario

log = logging.getLogger(__name__)

PER_RUN_KEYS = ("mean_distance_error_m", "mean_decision_time_s", "danger_waypoints",
                "nofly_waypoints", "fence_waypoints", "min_nofly_clearance_m",
                "min_danger_clearance_m", "mode_switches", "bank_reversals",
                "position_nees_mean", "shield_overridden", "shield_fell_back")
#: The per-run metrics every pair of policies is compared on (``comparisons``): the
#: danger clearance run by run, paired, never as the smallest of the runs. (The no-fly
#: clearance of a circle differs from it by a constant, so its paired difference is the
#: same test; whether a run entered the no-fly core is ``runs_entering_nofly``.)
COMPARED_METRICS = ("mean_distance_error_m", "danger_waypoints", "nofly_waypoints",
                    "min_danger_clearance_m")


@dataclass(frozen=True, slots=True)
class Task:
    scenario: Scenario
    policy: str
    run: int
    seed: int
    config: GuidanceConfig | None
    silence_at: float | None = None  # the companion falls silent here (s; None: never)


def _execute(task: Task) -> RunResult:
    limit_blas_threads()  # a worker may have loaded numpy before the package's cap
    return run_one(task.scenario, task.policy, task.seed, task.config, run=task.run,
                   silence_at=task.silence_at)


def tasks_for(scenario: Scenario, policies: Sequence[str], runs: int, seed: int,
              config: GuidanceConfig | None,
              silence_at: Sequence[float] = ()) -> list[Task]:
    """The normal runs, then (with ``silence_at``) each repeated silent at each instant,
    from the same seed."""
    normal = [Task(scenario, p, i, seed + i, config) for i in range(runs) for p in policies]
    silent = [Task(scenario, p, i, seed + i, config, s) for i in range(runs)
              for p in policies for s in silence_at]
    return normal + silent


def silence_rows(results: Sequence[RunResult]) -> list[SilenceRow]:
    """The silent runs among ``results``, each checked against the normal run of its
    policy and seed (:func:`~sim_autopilot.runs.silence.pre_silence_matches`)."""
    normal = {(r.policy, r.run): r for r in results if r.silence is None}
    rows = []
    for r in results:
        if r.silence is None:
            continue
        ref = normal.get((r.policy, r.run))
        same = ref is not None and pre_silence_matches(r.waypoints, r.banks, ref.waypoints,
                                                       ref.banks)
        if not same:
            log.warning("silent run %s seed %d at %.1f s differs from its normal run "
                        "before the silence", r.policy, r.seed, r.silence.silence_at_s)
        rows.append(SilenceRow(r.policy, r.run, r.seed, r.silence, same))
    return rows


def run_tasks(
    tasks: Sequence[Task],
    *,
    workers: int = 1,
    executor: str = "process",
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[RunResult]:
    """Run every task; results in task order whatever the executor."""
    results: dict[int, RunResult] = {}
    done = 0

    def finished(i: int, r: RunResult) -> None:
        nonlocal done
        results[i] = r
        done += 1
        if progress is not None:
            progress(done, len(tasks))

    if executor == "dask":
        from distributed import Client
        from distributed import as_completed as dask_completed

        with Client(scheduler) as client:
            futs = {client.submit(_execute, t, pure=False): i for i, t in enumerate(tasks)}
            for fut in dask_completed(list(futs)):
                finished(futs[fut], fut.result())
    elif workers <= 1:
        for i, t in enumerate(tasks):
            finished(i, _execute(t))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            pfuts = {pool.submit(_execute, t): i for i, t in enumerate(tasks)}
            for pf in as_completed(pfuts):
                finished(pfuts[pf], pf.result())
    return [results[i] for i in range(len(tasks))]


def _p99(values: Iterable[float]) -> float:
    arr = np.asarray(list(values), dtype=float)
    return float(np.percentile(arr, 99)) if arr.size else math.nan


def _finite_mean(values: Iterable[float]) -> float:
    """The mean of the finite values (NaN if there are none)."""
    arr = np.asarray(list(values), dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(np.mean(arr)) if arr.size else math.nan


def safety(per_run: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The runs whose flown path entered a danger (no-fly) zone, i.e. whose continuous
    clearance, sampled at every physics step
    (:meth:`sim_autopilot.world.world.World.advance`), went below 0, and the one-sided
    95 % Clopper-Pearson upper bound on the per-run probability of that
    (:func:`~sim_autopilot.runs.statistics.clopper_pearson_upper`)."""
    n = len(per_run)
    danger = sum(1 for p in per_run if p["min_danger_clearance_m"] < 0.0)
    nofly = sum(1 for p in per_run if p["min_nofly_clearance_m"] < 0.0)
    return {"runs_entering_danger": danger,
            "p_enter_danger_upper95": clopper_pearson_upper(danger, n),
            "runs_entering_nofly": nofly,
            "p_enter_nofly_upper95": clopper_pearson_upper(nofly, n)}


def guidance_margin(config: GuidanceConfig) -> float:
    """The safety margin (m) every avoidance policy plans with (``guidance.margin_m``)."""
    return float(config.guidance.margin_m)


def summarise(scenario: Scenario, results: Sequence[RunResult], runs: int, seed: int,
              config: GuidanceConfig) -> dict[str, Any]:
    """The ``summary.json`` document (docs/conventions.md, Output schemas)."""
    policies: dict[str, Any] = {}
    for name in dict.fromkeys(r.policy for r in results):
        rs = sorted((r for r in results if r.policy == name), key=lambda r: r.run)
        per_run = [{"run": r.run, "seed": r.seed, **{k: r.metrics[k] for k in PER_RUN_KEYS}}
                   for r in rs]
        all_times = [t for r in rs for t in r.decision_times]
        policies[name] = {
            **safety(per_run),
            "mean_distance_error_m": float(np.mean([p["mean_distance_error_m"] for p in per_run])),
            "mean_decision_time_s": float(np.mean([p["mean_decision_time_s"] for p in per_run])),
            "p99_decision_time_s": _p99(all_times),
            "danger_waypoints_total": int(sum(p["danger_waypoints"] for p in per_run)),
            "danger_waypoints_mean": float(np.mean([p["danger_waypoints"] for p in per_run])),
            "nofly_waypoints_total": int(sum(p["nofly_waypoints"] for p in per_run)),
            "runs_with_nofly": int(sum(1 for p in per_run if p["nofly_waypoints"] > 0)),
            # waypoints outside the inclusion fence (counted among the no-fly ones too)
            "fence_waypoints_total": int(sum(p["fence_waypoints"] for p in per_run)),
            "min_nofly_clearance_m": float(min(p["min_nofly_clearance_m"] for p in per_run)),
            "min_danger_clearance_m": float(min(p["min_danger_clearance_m"] for p in per_run)),
            # decisions whose bank the shield replaced / released (guidance.shield)
            "shield_overridden_mean": float(np.mean([p["shield_overridden"] for p in per_run])),
            "shield_fell_back_mean": float(np.mean([p["shield_fell_back"] for p in per_run])),
            "mode_switches_mean": float(np.mean([p["mode_switches"] for p in per_run])),
            "bank_reversals_mean": float(np.mean([p["bank_reversals"] for p in per_run])),
            "position_nees_mean": _finite_mean(p["position_nees_mean"] for p in per_run),
            "per_run": per_run,
        }
    comparisons = compare_policies({name: pol["per_run"] for name, pol in policies.items()},
                                   COMPARED_METRICS, seed=seed)
    beacon = beacon_noise(scenario, policies)
    return {
        **beacon,
        "scenario": scenario.name,
        "runs": runs,
        "seed": seed,
        "horizon": config.guidance.horizon,
        "decision_period_s": config.guidance.decision_period_s,
        "margin_m": guidance_margin(config),
        "policies": policies,
        "comparisons": [c.as_dict() for c in comparisons],
    }


def beacon_noise(scenario: Scenario, policies: dict[str, Any]) -> dict[str, Any]:
    """With a target beacon: its noise std (per axis), the mean distance error of its raw
    fixes (Rayleigh: std * sqrt(pi / 2)), and per policy ``error_over_beacon_std``, the
    mean distance error in units of that std (added to ``policies``)."""
    spec = scenario.target.beacon
    if spec is None:
        return {}
    for pol in policies.values():
        pol["error_over_beacon_std"] = pol["mean_distance_error_m"] / spec.std_m
    return {"beacon_std_m": spec.std_m,
            "beacon_fix_error_m": spec.std_m * math.sqrt(math.pi / 2.0)}


def table_markdown(summary: dict[str, Any]) -> str:
    """Table I's layout: one row per run; metric groups with a column per policy."""
    pols = list(summary["policies"])
    groups = [("Distance Error (m)", "mean_distance_error_m", "{:.4f}"),
              ("Computation Time (s)", "mean_decision_time_s", "{:.4f}"),
              ("Waypoints in Danger Zone", "danger_waypoints", "{:d}"),
              ("Waypoints in No-fly Zone", "nofly_waypoints", "{:d}")]
    head1 = "| No. | " + " | ".join(f"{g} {p}" for g, _, _ in groups for p in pols) + " |"
    sep = "|---|" + "---|" * (len(groups) * len(pols))
    lines = [f"Scenario `{summary['scenario']}`: {summary['runs']} runs from seed "
             f"{summary['seed']}, H = {summary['horizon']}, T = "
             f"{summary['decision_period_s']} s.", "", *safety_markdown(summary), "",
             head1, sep]
    per = {p: summary["policies"][p]["per_run"] for p in pols}
    for i in range(summary["runs"]):
        cells = []
        for _, key, fmt in groups:
            for p in pols:
                v = per[p][i][key]
                cells.append(fmt.format(int(v)) if fmt == "{:d}" else fmt.format(v))
        lines.append(f"| {i + 1} | " + " | ".join(cells) + " |")
    for label, fn in (("mean", np.mean), ("std", np.std)):
        cells = []
        for _, key, _ in groups:
            for p in pols:
                cells.append(f"{fn([r[key] for r in per[p]]):.4f}")
        lines.append(f"| **{label}** | " + " | ".join(cells) + " |")
    lines.append("")
    margin = _num(summary.get("margin_m"), ".1f")
    lines.append(f"Safety margin of the avoidance policies: {margin} m.")
    if "beacon_std_m" in summary:
        ratios = ", ".join(f"{p} {summary['policies'][p]['error_over_beacon_std']:.3f}"
                           for p in pols)
        lines += ["", f"Target beacon: std {summary['beacon_std_m']:g} m per axis (its raw "
                  f"fixes' mean error {summary['beacon_fix_error_m']:.2f} m). Mean distance "
                  f"error / beacon std: {ratios}."]
    lines.append("")
    lines.append("| policy | runs with no-fly waypoints | min no-fly clearance, smallest run "
                 "(m) | min danger clearance, smallest run (m) | mode switches / run | bank "
                 "reversals / run | position NEES | p99 decision time (s) |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for p in pols:
        s = summary["policies"][p]
        lines.append(f"| {p} | {s['runs_with_nofly']} "
                     f"| {_num(s['min_nofly_clearance_m'], '.1f')} "
                     f"| {_num(s['min_danger_clearance_m'], '.1f')} "
                     f"| {_num(s['mode_switches_mean'], '.2f')} "
                     f"| {_num(s['bank_reversals_mean'], '.2f')} "
                     f"| {_num(s['position_nees_mean'], '.2f')} "
                     f"| {_num(s['p99_decision_time_s'], '.4f')} |")
    comps = summary.get("comparisons") or []
    if comps:
        lines.append("")
        lines.append(f"Paired by run (a - b): the mean difference, its 95 % bootstrap-t "
                     f"interval and the p-value of the same test (mean 0), and p Holm-adjusted "
                     f"over these {len(comps)} comparisons. Clearances are compared run by "
                     f"run, not as the smallest of the runs.")
        lines.append("")
        lines.append("| a - b | metric | n | mean difference | 95 % CI | p | p (Holm) |")
        lines.append("|---|---|---|---|---|---|---|")
        for c in comps:
            lines.append(f"| {c['a']} - {c['b']} | {c['metric']} | {c['n']} "
                         f"| {_num(c['mean_diff'], '.4g')} | {_interval(c)} "
                         f"| {_num(c['p_value'], '.3g')} | {_num(c['p_holm'], '.3g')} |")
    return "\n".join(lines) + "\n"


def safety_markdown(summary: dict[str, Any]) -> list[str]:
    """The table that leads table.md: per policy, the runs whose flown path entered a
    zone (k/n) and the 95 % upper bound on the per-run probability, then the paper's
    waypoint counts."""
    n = summary["runs"]
    lines = ["Safety from the flown path (clearance sampled at every physics step): a run "
             "enters a zone when its clearance goes below 0. k/n runs, and the one-sided "
             "95 % Clopper-Pearson upper bound on the per-run probability of entering.",
             "",
             "| policy | runs entering danger | P(enter danger) <= | runs entering no-fly "
             "| P(enter no-fly) <= | danger waypoints / run | no-fly waypoints / run |",
             "|---|---|---|---|---|---|---|"]
    for p, s in summary["policies"].items():
        lines.append(f"| {p} | {s['runs_entering_danger']}/{n} "
                     f"| {_num(s['p_enter_danger_upper95'], '.3g')} "
                     f"| {s['runs_entering_nofly']}/{n} "
                     f"| {_num(s['p_enter_nofly_upper95'], '.3g')} "
                     f"| {_num(s['danger_waypoints_mean'], '.2f')} "
                     f"| {_num(s['nofly_waypoints_total'] / n if n else math.nan, '.2f')} |")
    return lines


def _interval(c: dict[str, Any]) -> str:
    """A comparison's interval. One with no difference in any run says so (not
    "[0, 0]", which reads as a measured certainty); an unbounded end (infinite, or
    null in summary.json, with n >= 2) is -inf / inf; fewer than 2 runs have none."""
    if c["n"] < 2 and c["mean_diff"] != 0.0:
        return "-"
    if c["mean_diff"] == 0.0 and c["ci_low"] == 0.0 and c["ci_high"] == 0.0:
        return f"no difference in {c['n']} runs"
    low, high = (_num(v, ".4g") if v is not None and math.isfinite(float(v)) else inf
                 for v, inf in ((c["ci_low"], "-inf"), (c["ci_high"], "inf")))
    return f"[{low}, {high}]"


def _num(value: Any, fmt: str) -> str:
    """A number for the tables; none (null, NaN, infinite) as a dash."""
    if value is None or not math.isfinite(float(value)):
        return "-"
    return format(float(value), fmt)


def _finite_or_null(obj: Any) -> Any:
    """JSON has no NaN or infinity: such values (no estimate, no obstacle) become null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite_or_null(v) for v in obj]
    return obj


def write_runs_csv(path: Path, results: Sequence[RunResult]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "run", "seed", *PER_RUN_KEYS])
        for r in sorted(results, key=lambda r: (r.policy, r.run)):
            w.writerow([r.policy, r.run, r.seed, *(r.metrics[k] for k in PER_RUN_KEYS)])


def run_campaign(
    scenario: Scenario,
    policies: Sequence[str],
    runs: int,
    seed: int,
    out: Path,
    *,
    config: GuidanceConfig | None = None,
    workers: int = 1,
    executor: str = "process",
    scheduler: str | None = None,
    progress: bool = True,
    plots: bool = True,
    silence_at: Sequence[float] = (),
) -> dict[str, Any]:
    """Run the campaign and write summary.json, table.md, runs.csv and the plots to ``out``;
    with ``silence_at``, also the silence sweep (each run repeated silent at each
    instant): a ``silence`` block per policy in summary.json, and silence.csv. Returns
    summary.json's document (NaN and infinity as None)."""
    out.mkdir(parents=True, exist_ok=True)
    tasks = tasks_for(scenario, policies, runs, seed, config, silence_at)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"{scenario.name}", unit="run", leave=True)

    def tick(done: int, total: int) -> None:
        if bar is not None:
            bar.update(1)

    t0 = time.perf_counter()
    results = run_tasks(tasks, workers=workers, executor=executor, scheduler=scheduler,
                        progress=tick)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    cfg = guidance_config_for(scenario, policies[0], config)
    silent = silence_rows(results)
    results = [r for r in results if r.silence is None]
    summary = summarise(scenario, results, runs, seed, cfg)
    if silence_at:
        for name, pol in summary["policies"].items():
            pol["silence"] = silence_summary([r for r in silent if r.policy == name])
        write_silence_csv(out / "silence.csv", silent)
    summary = _finite_or_null(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    (out / "table.md").write_text(table_markdown(summary))
    write_runs_csv(out / "runs.csv", results)
    if plots:
        from sim_autopilot.runs import plots as plotting

        plotting.write_campaign_plots(out, scenario, results)
    log.info("campaign %s: %d runs x %d policies (%d silent) in %.1f s wall", scenario.name,
             runs, len(policies), len(silent), wall)
    return summary
