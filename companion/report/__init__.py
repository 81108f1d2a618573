"""``companion report LOGDIR``: a run's decision log and tlog as one self-contained HTML page.

:mod:`~companion.report.load` reads and aligns the logs; :mod:`~companion.report.figures`,
:mod:`~companion.report.setpoints` and :mod:`~companion.report.health` draw one plot per
function; and
:mod:`~companion.report.html` assembles the page.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from companion.report.figures import (
    Plot,
    decision_time_histogram,
    decision_time_series,
    estimate_std_plot,
    innovation_plot,
    mode_timeline,
    trajectory_plot,
)
from companion.report.health import link_health_plot, rejects
from companion.report.html import events, render_page
from companion.report.load import FlightLog, LogProblem, find_run_dir, load_flight
from companion.report.setpoints import airspeed_plot, bank_plot

__all__ = ["REPORT_FILE", "FlightLog", "LogProblem", "Report", "build_report", "find_run_dir",
           "load_flight", "make_plots", "write_report"]

REPORT_FILE = "report.html"


@dataclass(frozen=True, slots=True)
class Report:
    """A written report: where it is, the log it shows and its plots."""

    path: Path
    log: FlightLog
    plots: tuple[Plot, ...]

    @property
    def images(self) -> int:
        return sum(1 for p in self.plots if p.png is not None)


def make_plots(log: FlightLog) -> list[Plot]:
    """Every plot of the page, in its order (a plot the log cannot fill says why)."""
    evts = events(log)
    return [
        trajectory_plot(log),
        mode_timeline(log, [(t, text) for t, _, text in evts]),
        estimate_std_plot(log),
        innovation_plot(log),
        decision_time_histogram(log),
        decision_time_series(log),
        bank_plot(log),
        airspeed_plot(log),
        link_health_plot(log),
    ]


def write_report(log: FlightLog, out_dir: str | os.PathLike[str] | None = None) -> Report:
    """Draw ``log`` and write ``<out_dir or the run dir>/report.html`` (OSError if it cannot)."""
    plots = make_plots(log)
    page = render_page(log, plots, events(log), rejects(log))
    out = Path(out_dir) if out_dir is not None else log.run_dir
    out.mkdir(parents=True, exist_ok=True)
    path = out / REPORT_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, path)
    return Report(path, log, tuple(plots))


def build_report(logdir: str | os.PathLike[str],
                 out_dir: str | os.PathLike[str] | None = None) -> Report:
    """Read the run at ``logdir`` (see :func:`find_run_dir`) and write its report."""
    return write_report(load_flight(logdir), out_dir)
