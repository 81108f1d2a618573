"""Campaign plots: trajectories (Fig. 2/5), distance error (Fig. 3), decision time (Fig. 4)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from companion.plotting import add_zone
from sim_autopilot.inprocess import RunResult
from sim_autopilot.scenario import Scenario

COLOURS = {"none": "tab:gray", "penalty": "tab:orange", "hierarchical": "tab:blue",
           "constrained": "tab:green"}


def draw_zones(ax: Axes, zones: Sequence[dict[str, Any]], times: Sequence[float]) -> None:
    """Danger (dashed) and no-fly (shaded) boundaries; a moving zone at several times."""
    for z in zones:
        moving = abs(z["vel_north"]) + abs(z["vel_east"]) > 0
        ts = times if moving else [0.0]
        for k, t in enumerate(ts):
            a = 1.0 if not moving else 0.25 + 0.75 * k / max(1, len(ts) - 1)
            add_zone(ax, z["north"] + z["vel_north"] * t, z["east"] + z["vel_east"] * t,
                     z["r_danger"], z["r_nofly"], minor_ratio=z["minor_ratio"],
                     orientation=z["orientation"], alpha=a)


def plot_trajectories(path: Path, scenario: Scenario, runs: Sequence[RunResult], title: str
                      ) -> None:
    fig, ax = plt.subplots(figsize=(9, 6))
    first = runs[0]
    tgt = np.asarray(first.targets)
    ax.plot(tgt[:, 1], tgt[:, 0], color="k", lw=2, label="target (truth)")
    duration = scenario.duration_s
    draw_zones(ax, first.zones, list(np.linspace(0, duration, 4)))
    for r in runs:
        w = np.asarray(r.waypoints)
        blind = r.policy == "none"  # dashed and on top: the other paths hide it otherwise
        ax.plot(w[:, 1], w[:, 0], "--" if blind else ".-", ms=2, lw=1.0 if blind else 0.8,
                color=COLOURS.get(r.policy), zorder=3 if blind else 2,
                label=f"{r.policy} (danger {r.metrics['danger_waypoints']}, "
                      f"no-fly {r.metrics['nofly_waypoints']})")
        ax.plot(w[0, 1], w[0, 0], "o", color=COLOURS.get(r.policy))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_series(path: Path, runs: Sequence[RunResult], attr: str, ylabel: str, title: str,
                scale: float = 1.0, log_y: bool = False) -> None:
    fig, ax = plt.subplots(figsize=(9, 4))
    for r in runs:
        y = np.asarray(getattr(r, attr), dtype=float) * scale
        ax.plot(np.arange(len(y)), y, lw=1, color=COLOURS.get(r.policy), label=r.policy)
    ax.set_xlabel("decision step (s)")
    ax.set_ylabel(ylabel)
    if log_y:
        ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_campaign_plots(out: Path, scenario: Scenario, results: Sequence[RunResult]) -> None:
    """trajectories.png (run 1), trajectories_worst.png (the run with the most danger
    waypoints for any policy, like Fig. 5), distance_error.png, decision_time.png."""
    first = [r for r in results if r.run == 0]
    plot_trajectories(out / "trajectories.png", scenario, first,
                      f"{scenario.name}: trajectories, run 1 (cf. Fig. 2)")
    worst = max(results, key=lambda r: r.metrics["danger_waypoints"])
    plot_trajectories(out / "trajectories_worst.png", scenario,
                      [r for r in results if r.run == worst.run],
                      f"{scenario.name}: run {worst.run + 1}, most danger waypoints "
                      f"({worst.policy}) (cf. Fig. 5)")
    plot_series(out / "distance_error.png", first, "distance_errors", "distance error (m)",
                f"{scenario.name}: target location error, run 1 (cf. Fig. 3)", log_y=True)
    plot_series(out / "decision_time.png", first, "decision_times", "decision time (ms)",
                f"{scenario.name}: decision time, run 1 (cf. Fig. 4)", scale=1000.0)
