"""The Monte Carlo campaign (docs/conventions.md, Command lines): Table I and Figures 2-5,
in-process.

Run ``i`` uses seed ``S + i`` for every policy (common random numbers), so policies
are compared run by run (:mod:`sim_autopilot.statistics`: paired differences, their
bootstrap interval and a Wilcoxon signed-rank p-value). Runs are independent, so they
spread over K local processes (``--workers``) or a dask.distributed cluster
(``--executor dask --scheduler ADDRESS``); results are keyed by (policy, run) and do
not depend on where they ran.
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
from sim_autopilot.inprocess import RunResult, guidance_config_for, run_one
from sim_autopilot.scenario import Scenario
from sim_autopilot.statistics import compare_policies

log = logging.getLogger(__name__)

PER_RUN_KEYS = ("mean_distance_error_m", "mean_decision_time_s", "danger_waypoints",
                "nofly_waypoints", "fence_waypoints", "min_nofly_clearance_m",
                "min_danger_clearance_m", "mode_switches", "bank_reversals",
                "position_nees_mean", "shield_overridden", "shield_fell_back")
#: The per-run metrics every pair of policies is compared on (``comparisons``).
COMPARED_METRICS = ("mean_distance_error_m", "danger_waypoints", "nofly_waypoints",
                    "min_danger_clearance_m")


@dataclass(frozen=True, slots=True)
class Task:
    scenario: Scenario
    policy: str
    run: int
    seed: int
    config: GuidanceConfig | None


def _execute(task: Task) -> RunResult:
    limit_blas_threads()  # a worker may have loaded numpy before the package's cap
    return run_one(task.scenario, task.policy, task.seed, task.config, run=task.run)


def tasks_for(scenario: Scenario, policies: Sequence[str], runs: int, seed: int,
              config: GuidanceConfig | None) -> list[Task]:
    return [Task(scenario, p, i, seed + i, config) for i in range(runs) for p in policies]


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
            # runs whose continuous danger clearance went below 0 (k of n runs)
            "runs_entering_danger": int(sum(1 for p in per_run
                                            if p["min_danger_clearance_m"] < 0.0)),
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
             f"{summary['decision_period_s']} s.", "", head1, sep]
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
    lines.append("| policy | runs with no-fly waypoints | min no-fly clearance (m) | "
                 "min danger clearance (m) | mode switches / run | bank reversals / run | "
                 "position NEES | p99 decision time (s) |")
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
        lines.append("Paired by run (a - b): mean difference, 95 % bootstrap interval (BCa), "
                     "Wilcoxon signed-rank p-value.")
        lines.append("")
        lines.append("| a - b | metric | n | mean difference | 95 % CI | p |")
        lines.append("|---|---|---|---|---|---|")
        for c in comps:
            lines.append(f"| {c['a']} - {c['b']} | {c['metric']} | {c['n']} "
                         f"| {_num(c['mean_diff'], '.4g')} "
                         f"| [{_num(c['ci_low'], '.4g')}, {_num(c['ci_high'], '.4g')}] "
                         f"| {_num(c['p_value'], '.3g')} |")
    return "\n".join(lines) + "\n"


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
) -> dict[str, Any]:
    """Run the campaign and write summary.json, table.md, runs.csv and the plots to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    tasks = tasks_for(scenario, policies, runs, seed, config)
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
    summary = summarise(scenario, results, runs, seed, cfg)
    (out / "summary.json").write_text(json.dumps(_finite_or_null(summary), indent=2,
                                                 allow_nan=False) + "\n")
    (out / "table.md").write_text(table_markdown(summary))
    write_runs_csv(out / "runs.csv", results)
    if plots:
        from sim_autopilot import plots as plotting

        plotting.write_campaign_plots(out, scenario, results)
    log.info("campaign %s: %d runs x %d policies in %.1f s wall", scenario.name, runs,
             len(policies), wall)
    return summary
