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
from sim_autopilot.runs.inprocess import RunResult
from sim_autopilot.world.scenario import Scenario

COLOURS = {"none": "tab:gray", "penalty": "tab:orange", "hierarchical": "tab:blue",
           "constrained": "tab:green"}


def _moving(z: dict[str, Any]) -> bool:
    return abs(z["vel_north"]) + abs(z["vel_east"]) > 0


def _centre(z: dict[str, Any], t: float) -> tuple[float, float]:
    return z["north"] + z["vel_north"] * t, z["east"] + z["vel_east"] * t


def _moved(z: dict[str, Any], t: float) -> tuple[float, float]:
    """How far (north, east m) a zone has moved by time ``t``."""
    return z["vel_north"] * t, z["vel_east"] * t


def draw_zones(ax: Axes, zones: Sequence[dict[str, Any]], times: Sequence[float]) -> None:
    """Danger (dashed) and no-fly (shaded) boundaries; a moving zone at several times
    (fainter the earlier)."""
    for z in zones:
        ts = times if _moving(z) else [0.0]
        for k, t in enumerate(ts):
            a = 1.0 if not _moving(z) else 0.25 + 0.75 * k / max(1, len(ts) - 1)
            add_zone(ax, z, alpha=a, shift=_moved(z, t))


def encounter_time(zone: dict[str, Any], runs: Sequence[RunResult]) -> float:
    """The waypoint time at which one of ``runs`` came closest to the (moving) zone's
    centre."""
    best, t_best = np.inf, 0.0
    for r in runs:
        for t, (n, e) in zip(r.waypoint_times, r.waypoints, strict=False):
            cn, ce = _centre(zone, t)
            d = float(np.hypot(n - cn, e - ce))
            if d < best:
                best, t_best = d, t
    return t_best


def plot_trajectories(path: Path, scenario: Scenario, runs: Sequence[RunResult], title: str
                      ) -> None:
    """The runs' waypoint paths over the target's, the zones and their boundaries.

    A moving zone is drawn where it was when an avoiding run (the blind one if there is
    none) came closest to it (solid, with each run's position at that instant marked
    x), and 10 s before and after (faint); the view is the paths', so the zone's
    far-away positions are cut off."""
    fig, ax = plt.subplots(figsize=(9, 6))
    first = runs[0]
    tgt = np.asarray(first.targets)
    ax.plot(tgt[:, 1], tgt[:, 0], color="k", lw=2, label="target (truth)")
    static = [z for z in first.zones if not _moving(z)]
    draw_zones(ax, static, [0.0])
    notes = []
    for i, z in enumerate(first.zones):
        if not _moving(z):
            continue
        t_enc = encounter_time(z, [r for r in runs if r.policy != "none"] or runs)
        for t, alpha in ((max(0.0, t_enc - 10.0), 0.3), (t_enc + 10.0, 0.3), (t_enc, 1.0)):
            add_zone(ax, z, alpha=alpha, shift=_moved(z, t))
        for r in runs:
            k = int(np.argmin([abs(t - t_enc) for t in r.waypoint_times]))
            n, e = r.waypoints[k]
            ax.plot(e, n, "x", ms=7, mew=1.5, color=COLOURS.get(r.policy), zorder=4)
        notes.append(f"zone {i + 1} at t = {t_enc:.0f} s")
    for r in runs:
        w = np.asarray(r.waypoints)
        blind = r.policy == "none"  # dashed and on top: the other paths hide it otherwise
        ax.plot(w[:, 1], w[:, 0], "--" if blind else ".-", ms=2, lw=1.0 if blind else 0.8,
                color=COLOURS.get(r.policy), zorder=3 if blind else 2,
                label=f"{r.policy} (danger {r.metrics['danger_waypoints']}, "
                      f"no-fly {r.metrics['nofly_waypoints']}, "
                      f"min danger clearance {_clearance(r)})")
        ax.plot(w[0, 1], w[0, 0], "o", color=COLOURS.get(r.policy))
    _fit_view(ax, runs, tgt)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title + (f"\nmoving zone drawn at closest approach ({', '.join(notes)}; "
                          "x: the UAVs then; faint: 10 s before and after)" if notes else ""),
                 fontsize=10 if notes else None)
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fit_view(ax: Axes, runs: Sequence[RunResult], tgt: np.ndarray) -> None:
    """Equal axes around the paths and the target, with room for a zone's boundary."""
    polygons = [z for z in runs[0].zones if z.get("vertices") is not None]
    corners = [np.asarray(z["vertices"], dtype=float) for z in polygons]
    pts = np.vstack([tgt, *(np.asarray(r.waypoints) for r in runs), *corners])
    pad = max([150.0, *(float(z["r_danger"]) for z in runs[0].zones
                        if z.get("vertices") is None),
               *(float(z["r_danger"] - z["r_nofly"]) + 50.0 for z in polygons)])
    (n0, e0), (n1, e1) = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    # widen the shorter side to the axes' 3:2 shape, so equal axes fill the figure
    width, height = e1 - e0, n1 - n0
    if width < 1.5 * height:
        e0, e1 = e0 - (1.5 * height - width) / 2, e1 + (1.5 * height - width) / 2
    else:
        n0, n1 = n0 - (width / 1.5 - height) / 2, n1 + (width / 1.5 - height) / 2
    ax.set_xlim(e0, e1)
    ax.set_ylim(n0, n1)
    ax.set_aspect("equal", adjustable="box")


def _clearance(r: RunResult) -> str:
    d = float(r.metrics.get("min_danger_clearance_m", np.inf))
    return f"{d:.1f} m" if np.isfinite(d) else "-"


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
    """trajectories.png (run 1), trajectories_worst.png (like Fig. 5: the run in which an
    avoidance policy, or the blind tracker if there is none, came deepest into a danger
    zone: the smallest continuous danger clearance), distance_error.png,
    decision_time.png and bank.png (the commanded bank, run 1: chatter shows as a
    saw-tooth)."""
    first = [r for r in results if r.run == 0]
    plot_trajectories(out / "trajectories.png", scenario, first,
                      f"{scenario.name}: trajectories, run 1 (cf. Fig. 2)")
    avoiding = [r for r in results if r.policy != "none"] or list(results)
    worst = min(avoiding, key=lambda r: (float(r.metrics["min_danger_clearance_m"]),
                                         -int(r.metrics["danger_waypoints"]), r.run))
    plot_trajectories(out / "trajectories_worst.png", scenario,
                      [r for r in results if r.run == worst.run],
                      f"{scenario.name}: run {worst.run + 1}, deepest into a danger zone "
                      f"({worst.policy}) (cf. Fig. 5)")
    plot_series(out / "distance_error.png", first, "distance_errors", "distance error (m)",
                f"{scenario.name}: target location error, run 1 (cf. Fig. 3)", log_y=True)
    plot_series(out / "decision_time.png", first, "decision_times", "decision time (ms)",
                f"{scenario.name}: decision time, run 1 (cf. Fig. 4)", scale=1000.0)
    plot_series(out / "bank.png", first, "banks", "commanded bank (deg)",
                f"{scenario.name}: commanded bank, run 1", scale=180.0 / np.pi)
