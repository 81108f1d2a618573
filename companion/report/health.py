"""Link health: gaps in the autopilot's positions and heartbeats, and rejects by reason."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.report.figures import Plot, new_figure, to_png
from companion.report.load import FlightLog

__all__ = ["HEARTBEAT_GAP_S", "Gaps", "link_health_plot", "position_gaps", "rejects"]

#: ArduPilot sends its heartbeat at 1 Hz; the companion's link timeout defaults to 3 s.
HEARTBEAT_GAP_S = 2.0
#: A position interval this many times the median one is a gap.
GAP_FACTOR = 3.0


@dataclass(frozen=True, slots=True)
class Gaps:
    """Gaps found in one series: how many, the longest (s) and the threshold used."""

    count: int
    longest: float
    threshold: float


def _gaps(intervals: np.ndarray, threshold: float) -> Gaps:
    big = intervals[intervals > threshold]
    return Gaps(int(big.size), float(big.max()) if big.size else 0.0, threshold)


def position_gaps(times: list[float]) -> tuple[np.ndarray, np.ndarray, Gaps | None]:
    """(times, intervals, gaps) of the autopilot's GLOBAL_POSITION_INT, autopilot clock."""
    t = np.asarray(times, float)
    if t.size < 2:
        return t[:0], t[:0], None
    dt = np.diff(t)
    keep = dt > 0  # a clock restart or a repeated stamp is not an interval
    tt, dt = t[1:][keep], dt[keep]
    if dt.size == 0:
        return tt, dt, None
    return tt, dt, _gaps(dt, GAP_FACTOR * float(np.median(dt)))


def heartbeat_gaps(wall: list[float], start: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray, Gaps | None]:
    """(times since ``start``, intervals, gaps) of heartbeats, tlog wall clock."""
    w = np.asarray(wall, float)
    if w.size < 2:
        return w[:0], w[:0], None
    dt = np.diff(w)
    return w[1:] - start, dt, _gaps(dt, HEARTBEAT_GAP_S)


def rejects(log: FlightLog) -> dict[str, Counter[str]]:
    """Rejects by reason, by where the log has them: refusals in the tlog's COMMAND_ACKs,
    the sim autopilot's ``commands_rejected`` (a demo), a record's ``rejected``."""
    out: dict[str, Counter[str]] = {}
    if log.tlog is not None and log.tlog.refusals:
        out["Commands the autopilot refused (COMMAND_ACK in the tlog)"] = Counter(log.tlog.refusals)
    sim = (log.sim_summary or {}).get("commands_rejected")
    if isinstance(sim, dict) and sim:
        out["Commands the sim autopilot rejected (its summary.json)"] = Counter(
            {str(k): int(v) for k, v in sim.items() if isinstance(v, (int, float))})
    for d in reversed(log.decisions):
        rej = d.get("rejected")
        if isinstance(rej, dict):
            out["Input the companion rejected (the last decision record)"] = Counter(
                {str(k): int(v) for k, v in rej.items() if isinstance(v, (int, float))})
            break
    return out


def _shade(ax: Any, t: np.ndarray, dt: np.ndarray, threshold: float) -> None:
    """Shade each gap: the wait of ``dt`` ending at ``t``."""
    for end, wait in zip(t, dt, strict=True):
        if wait > threshold:
            ax.axvspan(end - wait, end, color="tab:red", alpha=0.15, lw=0)


def link_health_plot(log: FlightLog) -> Plot:
    """Position intervals (autopilot clock) and heartbeat intervals (wall clock), each
    drawn over the wait it ends; gaps shaded."""
    key, title = "link", "Link health"
    tl = log.tlog
    if tl is None:
        return Plot(key, title, None, notes=["Not in this log: no tlog, so no positions or "
                                             "heartbeats to check for gaps."])
    pt, pdt, pg = position_gaps(tl.positions)
    ht, hdt, hg = heartbeat_gaps(tl.heartbeat_wall, tl.start_wall)
    ct, cdt, _ = heartbeat_gaps(tl.companion_heartbeat_wall, tl.start_wall)
    notes = []
    if pg is None:
        notes.append("Fewer than two autopilot GLOBAL_POSITION_INT in the tlog.")
    if hg is None:
        notes.append("Fewer than two autopilot HEARTBEATs in the tlog (a lockstep run is "
                     "faster than the 1 Hz heartbeat).")
    if pg is None and hg is None:
        return Plot(key, title, None, notes=notes)
    fig = new_figure(9.0, 4.6)
    ax1, ax2 = fig.subplots(2, 1)
    if pg is not None:
        ax1.plot(pt, pdt, color="tab:blue", lw=0.8, drawstyle="steps-pre")
        _shade(ax1, pt, pdt, pg.threshold)
        ax1.axhline(pg.threshold, color="tab:red", ls="--", lw=0.8,
                    label=f"gap threshold {pg.threshold:.3g} s")
        ax1.legend(fontsize=8, loc="upper right")
    ax1.set_xlabel("autopilot time (s)")
    ax1.set_ylabel("position interval (s)")
    if hg is not None:
        ax2.plot(ht, hdt, "o", color="tab:blue", ms=3, label="autopilot")
        _shade(ax2, ht, hdt, HEARTBEAT_GAP_S)
        ax2.axhline(HEARTBEAT_GAP_S, color="tab:red", ls="--", lw=0.8,
                    label=f"gap threshold {HEARTBEAT_GAP_S:g} s")
    if cdt.size:
        ax2.plot(ct, cdt, "x", color="tab:gray", ms=3, label="companion")
    ax2.set_xlabel("wall time since the tlog's first frame (s)")
    ax2.set_ylabel("heartbeat interval (s)")
    ax2.legend(fontsize=8, loc="upper right")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.set_ylim(bottom=0.0)
    parts = []
    if pg is not None:
        parts.append(f"{pg.count} gap(s) in the autopilot's positions"
                     + (f" (longest {pg.longest:.2f} s)" if pg.count else ""))
    if hg is not None:
        parts.append(f"{hg.count} gap(s) in its heartbeats"
                     + (f" (longest {hg.longest:.2f} s)" if hg.count else ""))
    return Plot(key, title, to_png(fig), "; ".join(parts) + ".", notes)
