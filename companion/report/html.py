"""The report page: one self-contained HTML file, every plot a ``data:`` URI, no network.

A small script marks each ``<img>`` that decoded (``data-loaded="yes"``, from
``naturalWidth > 0``) and counts them on ``<body data-images-loaded=N>``, so a headless
browser's DOM dump tells whether the plots displayed.
"""

from __future__ import annotations

import base64
import html
import math
from collections import Counter
from collections.abc import Sequence
from datetime import datetime, timezone
from typing import Any

from companion.mavlink import constants as mc
from companion.report.figures import MODE_COLOURS, MODES, Plot, mode_of
from companion.report.load import FlightLog

__all__ = ["Event", "events", "render_page"]

Event = tuple[float, str, str]  # (autopilot time s, source, text)
MAX_EVENT_ROWS = 300

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1000px; padding: 1em 2em; color: #222; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; } h2 { font-size: 1.15em; margin: 1.6em 0 0.4em; }
h3 { font-size: 1em; margin: 1em 0 0.3em; }
.sub { color: #666; margin-top: 0; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
td, th { border: 1px solid #ddd; padding: 2px 8px; text-align: left; vertical-align: top; }
th { background: #f4f4f4; }
img { max-width: 100%; height: auto; display: block; border: 1px solid #eee; }
figure { margin: 0; } figcaption { color: #444; font-size: 0.9em; margin: 0.3em 0; }
.missing { background: #fff4e5; border-left: 4px solid #f0a030; padding: 0.4em 0.8em;
           margin: 0.4em 0; font-size: 0.9em; }
.bad { background: #fde8e8; border-left-color: #d03030; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; vertical-align: middle;
          margin-right: 0.3em; }
.events { max-height: 22em; overflow-y: auto; display: block; }
"""

SCRIPT = """
(function () {
  function mark() {
    var ok = 0, imgs = document.images;
    for (var i = 0; i < imgs.length; i++) {
      var good = imgs[i].complete && imgs[i].naturalWidth > 0;
      imgs[i].setAttribute("data-loaded", good ? "yes" : "no");
      if (good) ok++;
    }
    document.body.setAttribute("data-images", String(imgs.length));
    document.body.setAttribute("data-images-loaded", String(ok));
  }
  if (document.readyState === "complete") { mark(); }
  else { window.addEventListener("load", mark); }
})();
"""


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def events(log: FlightLog) -> list[Event]:
    """Announcements and reasons in time order: the companion's STATUSTEXTs from the tlog
    and each decision note where it first appears; without a tlog, the mode changes the
    decision log shows (their reasons are only in the STATUSTEXTs)."""
    out: list[Event] = []
    if log.tlog is not None:
        out += [(t, "STATUSTEXT", text) for t, _sev, text in log.tlog.statustexts]
        out += [(t, "STATUSTEXT", f"{mc.STATUSTEXT_POLICY_PREFIX}{p}")
                for t, p in log.tlog.policies[1:]]
    prev_notes: tuple[str, ...] = ()
    prev_mode: str | None = None
    for d in log.decisions:
        notes = tuple(str(n) for n in d.get("notes") or ())
        for n in notes:
            if n not in prev_notes:
                out.append((float(d["time"]), "decision note", n))
        prev_notes = notes
        mode = mode_of(d)
        if log.tlog is None and mode != prev_mode:
            out.append((float(d["time"]), "decision log", f"mode {mode}"))
        prev_mode = mode
    out.sort(key=lambda e: e[0])
    return out


def _summary_rows(log: FlightLog) -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = [("run directory", log.run_dir.name)]
    ds = log.decisions
    if ds:
        t0, t1 = float(ds[0]["time"]), float(ds[-1]["time"])
        rows.append(("decisions", f"{len(ds)} over {t1 - t0:.1f} s of autopilot time "
                                  f"(period {log.decision_period:g} s)"))
        counts = Counter(mode_of(d) for d in ds)
        rows.append(("modes", ", ".join(f"{m} {100.0 * counts[m] / len(ds):.0f} %"
                                        for m in MODES if counts[m])))
        tracked = sum(1 for d in ds if isinstance(d.get("target"), dict))
        rows.append(("with a target estimate", f"{tracked} of {len(ds)}"))
    if log.tlog is not None:
        tl = log.tlog
        rows.append(("tlog", f"{tl.frames} frames"))
        if log.policy:
            rows.append(("policy (announced)", log.policy))
        if tl.clock_restarts:
            rows.append(("autopilot clock restarts", f"{tl.clock_restarts} (times overlap)"))
    sim = log.sim_summary or {}
    for key, label, fmt in (("mean_distance_error_m", "distance error (sim truth)", "{:.2f} m"),
                            ("danger_waypoints", "danger waypoints (sim)", "{}"),
                            ("nofly_waypoints", "no-fly waypoints (sim)", "{}"),
                            ("min_nofly_clearance_m", "min no-fly clearance (sim)", "{:.1f} m")):
        v = sim.get(key)
        if isinstance(v, (int, float)) and math.isfinite(v):
            rows.append((label, fmt.format(v)))
    return rows


def _table(rows: Sequence[Sequence[Any]], header: Sequence[str] | None = None,
           cls: str = "") -> str:
    head = ("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>") if header else ""
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>" for row in rows)
    attr = f' class="{cls}"' if cls else ""
    return f"<table{attr}>{head}{body}</table>"


def _plot(p: Plot) -> str:
    parts = [f'<section id="{_e(p.key)}"><h2>{_e(p.title)}</h2>']
    if p.png is not None:
        data = base64.b64encode(p.png).decode("ascii")
        parts.append(f'<figure><img src="data:image/png;base64,{data}" alt="{_e(p.title)}">'
                     f"<figcaption>{_e(p.caption)}</figcaption></figure>")
    for note in p.notes:
        parts.append(f'<p class="missing">{_e(note)}</p>')
    return "".join(parts)


def _legend() -> str:
    return " ".join(f'<span class="swatch" style="background:{_mpl_css(MODE_COLOURS[m])}">'
                    f"</span>{_e(m)}" for m in MODES)


def _mpl_css(colour: str) -> str:
    from matplotlib.colors import to_hex

    return to_hex(colour)


def render_page(log: FlightLog, plots: Sequence[Plot], evts: Sequence[Event],
                rejects: dict[str, Counter[str]]) -> str:
    """The whole page."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>Flight report: {_e(log.run_dir.name)}</title>",
           f"<style>{STYLE}</style></head><body>",
           f"<h1>Flight report: {_e(log.run_dir.name)}</h1>",
           f'<p class="sub">Made {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by '
           "<code>companion report</code> from "
           + ", ".join(f"<code>{_e(f.name)}</code>" for f in (log.decisions_file, log.tlog_file)
                       if f is not None) + ".</p>",
           _table(_summary_rows(log))]
    if log.problems:
        out.append("<h2>What this log lacks</h2>")
        out += [f'<p class="missing{" bad" if p.bad_input else ""}">{_e(p.line())}</p>'
                for p in log.problems]
    for p in plots:
        out.append(_plot(p))
        if p.key == "modes":
            out.append(f"<p>{_legend()}</p>")
            if evts:
                rows = [(i, f"{t:.1f}", src, text) for i, (t, src, text)
                        in enumerate(evts[:MAX_EVENT_ROWS], start=1)]
                out.append(_table(rows, ("#", "time (s)", "from", "announcement or note"),
                                  "events"))
                if len(evts) > MAX_EVENT_ROWS:
                    out.append(f"<p>... and {len(evts) - MAX_EVENT_ROWS} more.</p>")
            if log.tlog is None:
                out.append('<p class="missing">No tlog: the reasons announced with each mode '
                           "change (STATUSTEXT) are not in this log; the mode changes above "
                           "come from the decision log.</p>")
        if p.key == "link":
            for title, counts in rejects.items():
                out.append(f"<h3>{_e(title)}</h3>")
                out.append(_table(sorted(counts.items(), key=lambda kv: -kv[1]),
                                  ("reason", "count")))
            if not rejects:
                out.append('<p class="missing">No rejects by reason in this log (the '
                           "companion counts its input rejects in its console log at the "
                           "end of a run; no COMMAND_ACK refused a command).</p>")
    out.append(f"<script>{SCRIPT}</script></body></html>")
    return "\n".join(out) + "\n"
