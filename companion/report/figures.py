"""The report's plots, one function each (matplotlib, Agg, no display).

Each function takes a :class:`~companion.report.load.FlightLog` and returns a
:class:`Plot`: a PNG (or None when the log lacks what it needs) with a caption and
notes saying what is missing. Maps are drawn in (east, north) axes, north up.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.plotting import add_zone
from companion.report.load import FlightLog

__all__ = ["MODES", "MODE_COLOURS", "Plot", "decision_time_histogram",
           "decision_time_series", "estimate_std_plot", "get", "innovation_plot",
           "innovations", "mode_of", "mode_timeline", "new_figure", "times", "to_png",
           "trajectory_plot"]

#: The rows of the mode timeline; "stand-down" is a decision that commanded nothing.
MODES = ("TRACK", "AVOID", "COAST", "IDLE", "stand-down")
MODE_COLOURS = {"TRACK": "tab:blue", "AVOID": "tab:orange", "COAST": "tab:purple",
                "IDLE": "tab:gray", "stand-down": "black"}
#: 95 % of a 2-D Gaussian lies within this many standard deviations (chi2(2) quantile).
ELLIPSE_SIGMAS = math.sqrt(5.991)
#: About this many covariance ellipses are drawn along the estimate's track.
ELLIPSES = 15
DPI = 100


@dataclass(slots=True)
class Plot:
    """One figure of the report: its image (None: nothing to draw) and what to say."""

    key: str
    title: str
    png: bytes | None
    caption: str = ""
    notes: list[str] = field(default_factory=list)


def new_figure(w: float = 9.0, h: float = 4.0) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def to_png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    return buf.getvalue()


def _plain_log_ticks(ax: Any) -> None:
    """Log-scale y tick labels as plain numbers (2, 5, 0.1), minor ones too on a short span."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    def minor(v: float, _pos: int) -> str:
        lead = round(v / 10.0 ** math.floor(math.log10(v)), 6) if v > 0 else 0.0
        return f"{v:g}" if lead in (2.0, 5.0) else ""

    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    lo, hi = ax.get_ylim()
    short = lo > 0 and hi / lo < 30.0
    ax.yaxis.set_minor_formatter(FuncFormatter(minor) if short else NullFormatter())


def _mode_legend(ax: Any, modes: Sequence[str]) -> None:
    from matplotlib.lines import Line2D

    ax.legend(handles=[Line2D([], [], color=MODE_COLOURS[m], marker="o", ls="", label=m)
                       for m in MODES if m in modes], fontsize=8, loc="upper right")


def mode_of(rec: dict[str, Any]) -> str:
    """The timeline row of a decision: its announced mode, or stand-down when it
    commanded nothing (not armed, not GUIDED, link lost, disabled)."""
    if rec.get("commanded") is False:
        return "stand-down"
    mode = str(rec.get("mode", "IDLE"))
    return mode if mode in MODE_COLOURS else "IDLE"


def times(log: FlightLog) -> np.ndarray:
    return np.array([float(d["time"]) for d in log.decisions])


def get(d: Any, *keys: str) -> float:
    """A nested number of a record (nan when absent or null)."""
    for k in keys:
        if not isinstance(d, dict):
            return math.nan
        d = d.get(k)
    return float(d) if isinstance(d, (int, float)) and not isinstance(d, bool) else math.nan


def _target(rec: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """(mean (4,), cov (4, 4)) of a record's estimate, or None."""
    t = rec.get("target")
    if not isinstance(t, dict):
        return None
    try:
        mean = np.array([math.nan if v is None else float(v) for v in t["mean"]], float)
        cov = np.array([[math.nan if v is None else float(v) for v in row] for row in t["cov"]],
                       float)
    except (KeyError, TypeError, ValueError):
        return None
    if mean.shape != (4,) or cov.shape != (4, 4) or not np.all(np.isfinite(mean[:2])):
        return None
    return mean, cov


def _no_decisions(key: str, title: str) -> Plot:
    return Plot(key, title, None, notes=["Not in this log: no decision records."])


# -- map ----------------------------------------------------------------------------


def _ellipse(ax: Any, mean: np.ndarray, cov: np.ndarray) -> None:
    from matplotlib.patches import Ellipse

    p = cov[:2, :2]
    if not np.all(np.isfinite(p)):
        return
    vals, vecs = np.linalg.eigh(p)  # in (north, east)
    vals = np.clip(vals, 0.0, None)
    major = vecs[:, 1]
    angle = math.degrees(math.atan2(major[0], major[1]))  # from the east axis
    ax.add_patch(Ellipse((mean[1], mean[0]), 2 * ELLIPSE_SIGMAS * math.sqrt(vals[1]),
                         2 * ELLIPSE_SIGMAS * math.sqrt(vals[0]), angle=angle, fill=False,
                         ec="tab:green", lw=0.8, alpha=0.8))


def _map_size(pts: np.ndarray) -> tuple[float, float]:
    """A figure size (in) whose shape follows the path's extent (north up, equal axes)."""
    span = np.nanmax(pts, axis=0) - np.nanmin(pts, axis=0) if len(pts) else np.ones(2)
    ratio = float(np.clip((span[1] + 200.0) / (span[0] + 200.0), 0.35, 1.4))
    return 9.0, max(3.5, 9.0 * ratio)


def trajectory_plot(log: FlightLog) -> Plot:
    """The UAV's path coloured by mode, every zone seen, the estimate and its ellipses."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    key, title = "trajectory", "Trajectory"
    if not log.decisions:
        return _no_decisions(key, title)
    ds = log.decisions
    pts = np.array([[get(d, "uav", "east"), get(d, "uav", "north")] for d in ds])
    fig = new_figure(*_map_size(pts))
    ax = fig.add_subplot()
    modes = [mode_of(d) for d in ds]
    if len(pts) > 1:
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        ax.add_collection(LineCollection(list(segs), colors=[MODE_COLOURS[m] for m in modes[:-1]],
                                         linewidths=2.0))
    ax.plot(pts[:1, 0], pts[:1, 1], "o", color="black", ms=6)
    ax.annotate("start", pts[0], textcoords="offset points", xytext=(6, 6), fontsize=8)
    last: dict[Any, dict[str, Any]] = {}
    tracks: dict[Any, list[tuple[float, float]]] = {}
    for d in ds:
        for z in d.get("obstacles") or ():
            if isinstance(z, dict):
                last[z.get("id")] = z
                tracks.setdefault(z.get("id"), []).append((get(z, "east"), get(z, "north")))
    for zid, z in last.items():
        add_zone(ax, z)
        track = tracks[zid]
        if len(set(track)) > 1:
            add_zone(ax, next(o for d in ds for o in d.get("obstacles") or ()
                                if isinstance(o, dict) and o.get("id") == zid), alpha=0.3)
            ax.plot([p[0] for p in track], [p[1] for p in track], ":", color="tab:red", lw=1)
    targets = [(i, tc) for i, d in enumerate(ds) if (tc := _target(d)) is not None]
    if targets:
        est = np.array([tc[0][:2] for _, tc in targets])
        ax.plot(est[:, 1], est[:, 0], ".", color="tab:green", ms=3)
        every = max(1, len(targets) // ELLIPSES)
        for _, (mean, cov) in targets[::every]:
            _ellipse(ax, mean, cov)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(True, alpha=0.3)
    handles = [Line2D([], [], color=MODE_COLOURS[m], lw=2, label=f"UAV, {m}")
               for m in MODES if m in modes]
    if targets:
        handles += [Line2D([], [], color="tab:green", marker=".", ls="", label="target estimate"),
                    Line2D([], [], color="tab:green", lw=0.8, label="95 % ellipse")]
    if last:
        handles += [Line2D([], [], color="tab:red", ls="--", lw=1, label="danger boundary"),
                    Line2D([], [], color="tab:red", lw=4, alpha=0.3, label="no-fly zone")]
    ax.legend(handles=handles, loc="best", fontsize=8)
    notes = []
    if not targets:
        notes.append("No decision carries a target estimate (no radar track).")
    if not last:
        notes.append("No zone was in view in any decision.")
    caption = (f"{len(ds)} decisions; {len(last)} zone(s) as last seen (moving ones faded "
               "where first seen, their centres dotted); the target estimate at every "
               f"decision with its 95 % position ellipse every {max(1, len(targets) // ELLIPSES)}"
               " decision(s).")
    return Plot(key, title, to_png(fig), caption, notes)


# -- modes --------------------------------------------------------------------------


def mode_timeline(log: FlightLog, events: Sequence[tuple[float, str]]) -> Plot:
    """One row per mode, a bar per decision; ``events`` (time, label) marked above."""
    key, title = "modes", "Mode timeline"
    if not log.decisions:
        return _no_decisions(key, title)
    fig = new_figure(9.0, 3.2)
    ax = fig.add_subplot()
    t = times(log)
    width = log.decision_period
    # A decision's bar lasts until the next one (a gap of over 3 T is left blank).
    ends = np.append(t[1:], t[-1] + width)
    widths = np.where((ends > t) & (ends - t <= 3.0 * width), ends - t, width)
    rows = {m: i for i, m in enumerate(reversed(MODES))}
    for m in MODES:
        spans = [(float(ti), float(wi)) for ti, wi, d in zip(t, widths, log.decisions,
                                                              strict=True) if mode_of(d) == m]
        if spans:
            ax.broken_barh(spans, (rows[m] - 0.4, 0.8), facecolors=MODE_COLOURS[m])
    top = len(MODES)
    span = max(float(t[-1] - t[0]) + width, width)
    labelled = -math.inf
    for i, (te, _label) in enumerate(events, start=1):
        ax.plot([te], [top], "v", color="tab:red", ms=5)
        if te - labelled >= span / 45.0:  # number only the markers that have room
            ax.annotate(str(i), (te, top), textcoords="offset points", xytext=(0, 5),
                        ha="center", fontsize=7)
            labelled = te
    ax.set_yticks([*rows.values(), top], [*rows.keys(), "announced"])
    ax.set_ylim(-0.7, top + 0.9)
    ax.set_xlabel("autopilot time (s)")
    ax.grid(True, axis="x", alpha=0.3)
    notes = [] if events else ["No announcements (STATUSTEXT) or decision notes to mark."]
    caption = ("Each decision's announced mode (stand-down: it commanded nothing). "
               "Triangles mark the announcements and decision notes listed in the table "
               "below (numbered where there is room).")
    return Plot(key, title, to_png(fig), caption, notes)


# -- estimate -----------------------------------------------------------------------


def estimate_std_plot(log: FlightLog) -> Plot:
    """Position std along the 95 % ellipse's axes and the velocity std, against time."""
    key, title = "estimate_std", "Estimate standard deviation"
    if not log.decisions:
        return _no_decisions(key, title)
    rows = []
    for d in log.decisions:
        tc = _target(d)
        if tc is None:
            continue
        cov = tc[1]
        if not np.all(np.isfinite(cov)):
            continue
        pos = np.sqrt(np.clip(np.linalg.eigvalsh(cov[:2, :2]), 0.0, None))
        vel = math.sqrt(max(0.0, float(cov[2, 2] + cov[3, 3])))
        rows.append((float(d["time"]), pos[1], pos[0], vel))
    if not rows:
        return Plot(key, title, None, notes=["Not in this log: no decision carries a target "
                                             "estimate with its covariance."])
    a = np.array(rows)
    fig = new_figure(9.0, 4.5)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogy(a[:, 0], a[:, 1], color="tab:green", label="major axis")
    ax1.semilogy(a[:, 0], a[:, 2], color="tab:olive", label="minor axis")
    ax1.set_ylabel("position std (m)")
    ax1.legend(fontsize=8)
    ax2.semilogy(a[:, 0], a[:, 3], color="tab:cyan")
    ax2.set_ylabel("speed std (m/s)")
    ax2.set_xlabel("autopilot time (s)")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        _plain_log_ticks(ax)
    caption = ("Square roots of the position covariance's eigenvalues, and of the trace "
               f"of the velocity covariance; {len(rows)} decisions with an estimate.")
    return Plot(key, title, to_png(fig), caption)


def innovations(log: FlightLog) -> list[tuple[float, float, float, float]]:
    """(time, north, east, 2-sigma) per decision: the estimate's position minus the
    previous decision's estimate carried forward at its own velocity to this time (what
    the measurements fused in between moved it by); 2-sigma of that prediction from the
    previous covariance, without process noise (the log does not carry it)."""
    out = []
    prev: tuple[float, np.ndarray, np.ndarray] | None = None
    for d in log.decisions:
        tc = _target(d)
        t = float(d["time"])
        if tc is None:
            prev = None
            continue
        if prev is not None and t > prev[0] and np.all(np.isfinite(prev[1])):
            dt = t - prev[0]
            m0, p0 = prev[1], prev[2]
            pred = m0[:2] + dt * m0[2:]
            f = np.hstack([np.eye(2), dt * np.eye(2)])
            pc = f @ p0 @ f.T
            sig = 2.0 * math.sqrt(max(0.0, float(np.max(np.linalg.eigvalsh(pc)))))
            inn = tc[0][:2] - pred
            out.append((t, float(inn[0]), float(inn[1]), sig))
        prev = (t, tc[0], tc[1])
    return out


def innovation_plot(log: FlightLog) -> Plot:
    key, title = "innovation", "Innovation"
    if not log.decisions:
        return _no_decisions(key, title)
    rows = innovations(log)
    if not rows:
        return Plot(key, title, None, notes=["Not in this log: fewer than two consecutive "
                                             "decisions with a target estimate."])
    a = np.array(rows)
    fig = new_figure(9.0, 3.6)
    ax = fig.add_subplot()
    ax.plot(a[:, 0], np.hypot(a[:, 1], a[:, 2]), color="black", lw=1.2, label="|innovation|")
    ax.plot(a[:, 0], a[:, 1], color="tab:blue", lw=0.8, alpha=0.7, label="north")
    ax.plot(a[:, 0], a[:, 2], color="tab:orange", lw=0.8, alpha=0.7, label="east")
    ax.plot(a[:, 0], a[:, 3], color="tab:gray", ls="--", lw=0.8,
            label="2σ of the prediction (no process noise)")
    ax.set_xlabel("autopilot time (s)")
    ax.set_ylabel("m")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    caption = ("The estimate's position minus the previous decision's estimate carried "
               "forward at its velocity: what the radar measurements fused between the two "
               "decisions moved it by. The log carries estimates, not the measurements, so "
               "this is the filter's net correction per decision period.")
    return Plot(key, title, to_png(fig), caption)


# -- decision time ------------------------------------------------------------------


def _decision_ms(log: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    t = times(log)
    ms = np.array([get(d, "decision_time_s") * 1e3 for d in log.decisions])
    ok = np.isfinite(ms)
    return t[ok], ms[ok]


def _decision_time_plot(log: FlightLog, key: str, title: str, size: tuple[float, float],
                        draw: Callable[[Any, np.ndarray, np.ndarray], str]) -> Plot:
    """The plot ``draw(ax, times, ms)`` makes of the decision times (it returns the
    caption), or the plot that says they are missing."""
    if not log.decisions:
        return _no_decisions(key, title)
    t, ms = _decision_ms(log)
    if ms.size == 0:
        return Plot(key, title, None, notes=["Not in this log: no decision times."])
    fig = new_figure(*size)
    caption = draw(fig.add_subplot(), t, ms)
    return Plot(key, title, to_png(fig), caption)


def decision_time_histogram(log: FlightLog) -> Plot:
    def draw(ax: Any, _: np.ndarray, ms: np.ndarray) -> str:
        ax.hist(ms, bins=min(50, max(5, ms.size // 4)), color="tab:blue", alpha=0.8)
        p99 = float(np.percentile(ms, 99))
        ax.axvline(p99, color="tab:red", ls="--", lw=1, label=f"p99 {p99:.2f} ms")
        ax.set_xlabel("decision time (ms)")
        ax.set_ylabel("decisions")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
        return (f"Mean {ms.mean():.2f} ms, median {np.median(ms):.2f} ms, "
                f"max {ms.max():.2f} ms over {ms.size} decisions.")

    return _decision_time_plot(log, "decision_time_hist", "Decision time: histogram",
                               (6.5, 3.4), draw)


def decision_time_series(log: FlightLog) -> Plot:
    def draw(ax: Any, t: np.ndarray, ms: np.ndarray) -> str:
        colours = [MODE_COLOURS[mode_of(d)] for d in log.decisions
                   if math.isfinite(get(d, "decision_time_s"))]
        ax.plot(t, ms, color="tab:gray", lw=0.6)
        ax.scatter(t, ms, c=colours, s=8, zorder=3)
        ax.set_xlabel("autopilot time (s)")
        ax.set_ylabel("decision time (ms)")
        ax.grid(True, alpha=0.3)
        _mode_legend(ax, [mode_of(d) for d in log.decisions])
        return "Wall time of each decision's policy computation, coloured by mode."

    return _decision_time_plot(log, "decision_time_series", "Decision time: series",
                               (9.0, 3.0), draw)
