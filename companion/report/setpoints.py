"""Commanded against achieved: bank and airspeed from the decisions and the tlog."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from companion.report.figures import Plot, get, new_figure, times, to_png
from companion.report.load import FlightLog

__all__ = ["airspeed_plot", "bank_plot"]


def _series_plot(log: FlightLog, key: str, title: str, ylabel: str,
                 commanded: Callable[[dict[str, Any]], float],
                 sent: list[tuple[float, float]] | None, sent_label: str,
                 achieved: list[tuple[float, float]] | None, achieved_label: str,
                 missing: list[str]) -> Plot:
    """Commanded (record), sent (tlog) and achieved (tlog) of one quantity over time."""
    if not log.decisions and not sent and not achieved:
        return Plot(key, title, None, notes=["Not in this log: no decisions and no tlog."])
    fig = new_figure(9.0, 3.4)
    ax = fig.add_subplot()
    if log.decisions:
        t = times(log)
        v = np.array([commanded(d) if d.get("commanded") is not False else math.nan
                      for d in log.decisions])
        ax.step(t, v, where="post", color="tab:blue", lw=1.4, label="commanded (decision log)")
    if sent:
        s = np.array(sent)
        ax.plot(s[:, 0], s[:, 1], ".", color="tab:purple", ms=3, label=sent_label)
    if achieved:
        a = np.array(achieved)
        ax.plot(a[:, 0], a[:, 1], color="tab:red", lw=1.0, alpha=0.8, label=achieved_label)
    ax.set_xlabel("autopilot time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    caption = ("Commanded: the decision's setpoint (gaps: nothing commanded). Sent: the "
               "frames in the tlog. Achieved: what the autopilot reported.")
    return Plot(key, title, to_png(fig), caption, missing)


def _missing(tlog: object, quantity: str, stream: str, streamed: bool) -> list[str]:
    """What the plot of ``quantity`` must say it lacks: the tlog, or its ``stream``."""
    if tlog is None:
        return [f"No tlog: only the commanded {quantity} is shown."]
    if not streamed:
        return [f"No {stream} stream in the tlog: the achieved {quantity} is not shown."]
    return []


def bank_plot(log: FlightLog) -> Plot:
    tl = log.tlog
    missing = _missing(tl, "bank", "ATTITUDE", tl is not None and bool(tl.attitude))
    sent = [(t, math.degrees(b)) for t, b in tl.bank_targets] if tl else None
    achieved = [(t, math.degrees(r)) for t, r in tl.attitude] if tl else None
    return _series_plot(log, "bank", "Bank: commanded against achieved", "bank (deg)",
                        lambda d: get(d, "control", "bank_deg"), sent,
                        "sent (SET_ATTITUDE_TARGET)", achieved, "achieved (ATTITUDE roll)",
                        missing)


def airspeed_plot(log: FlightLog) -> Plot:
    tl = log.tlog
    missing = _missing(tl, "airspeed", "VFR_HUD", tl is not None and bool(tl.vfr_hud))
    achieved = [(t, a) for t, a, _ in tl.vfr_hud] if tl else None
    return _series_plot(log, "airspeed", "Airspeed: commanded against achieved",
                        "airspeed (m/s)", lambda d: get(d, "airspeed_cmd"),
                        tl.speed_commands if tl else None, "sent (GUIDED_CHANGE_SPEED)",
                        achieved, "achieved (VFR_HUD airspeed)", missing)
