"""The report page from synthetic logs: the plots it draws, what it says a log lacks,
the innovation it computes, zone drawing (polygons too) and self-containment."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import pytest
from report_logs import record, write_decisions, write_field_tlog, zone

from companion.plotting import add_zone, zone_vertices
from companion.report import build_report, load_flight
from companion.report.figures import innovations, mode_of, new_figure, trajectory_plot
from companion.report.html import events

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
IMG = re.compile(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


def images(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in IMG.findall(page)]


def test_a_field_log_gives_every_plot_and_its_link_health(field_run: Path,
                                                          tmp_path: Path) -> None:
    report = build_report(field_run, tmp_path / "out")
    page = report.path.read_text()
    assert report.path == tmp_path / "out" / "report.html"
    pngs = images(page)
    assert len(pngs) == report.images == 9
    assert all(p.startswith(PNG_MAGIC) for p in pngs)
    assert "stand-down 33 %" in page and "TRACK 67 %" in page
    assert "IDLE: not GUIDED (FBWA)" in page  # the announced reason
    assert "1 gap(s) in its heartbeats (longest 7.00 s)" in page
    assert "0 gap(s) in the autopilot&#x27;s positions" in page
    assert "MAV_CMD_GUIDED_CHANGE_SPEED (43000): MAV_RESULT_DENIED" in page
    assert "constrained" in page  # the announced policy
    assert "No zone was in view" in page


def test_the_page_is_self_contained(field_run: Path) -> None:
    page = build_report(field_run).path.read_text()
    assert not re.search(r'(src|href)="(?!data:)', page)  # nothing fetched
    assert "http://" not in page and "https://" not in page
    assert 'data-images-loaded' in page  # the script that marks decoded images


def test_the_page_says_what_a_log_lacks(tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_decisions(run, [record(float(t), target=False) for t in range(5)])
    write_field_tlog(run, seconds=5, attitude=False)
    page = build_report(run).path.read_text()
    assert "No ATTITUDE stream in the tlog: the achieved bank is not shown." in page
    assert "no decision carries a target estimate" in page
    assert "fewer than two consecutive decisions with a target estimate" in page
    (run / "mavlink.tlog").unlink()
    page = build_report(run).path.read_text()
    assert "missing: no tlog" in page
    assert "No tlog: only the commanded bank is shown." in page
    assert "No tlog: the reasons announced with each mode change" in page
    assert "Not in this log: no tlog, so no positions or heartbeats" in page
    assert len(images(page)) >= 6


def test_an_empty_decision_log_still_shows_the_tlog(tmp_path: Path) -> None:
    run = tmp_path / "run"
    write_decisions(run, [])
    write_field_tlog(run, seconds=5)
    report = build_report(run)
    page = report.path.read_text()
    assert "no decision records" in page
    shown = {p.key for p in report.plots if p.png is not None}
    assert {"bank", "airspeed", "link"} <= shown


def test_innovation_is_the_estimate_minus_the_previous_prediction(tmp_path: Path) -> None:
    recs = [record(float(t)) for t in range(5)]
    recs[3]["target"]["mean"][1] += 5.0  # the radar moved the estimate 5 m east at t = 3
    recs[2]["target"] = None  # no estimate at t = 2: no innovation at 2 or 3
    write_decisions(tmp_path, recs)
    rows = innovations(load_flight(tmp_path))
    assert [r[0] for r in rows] == [1.0, 4.0]
    assert rows[0][1:3] == pytest.approx((0.0, 0.0))
    assert rows[1][1:3] == pytest.approx((0.0, -5.0))  # predicted from the moved estimate
    # 2 sigma along the major axis of P_pp + dt^2 P_vv = [[5, 1], [1, 10]]
    assert rows[0][3] == pytest.approx(2.0 * ((15.0 + 29.0**0.5) / 2.0) ** 0.5)


def test_mode_of_and_events() -> None:
    assert mode_of(record(0.0, commanded=False, mode="IDLE")) == "stand-down"
    assert mode_of(record(0.0, mode="AVOID")) == "AVOID"
    assert mode_of({"time": 0.0, "mode": "weird"}) == "IDLE"


def test_events_without_a_tlog_come_from_the_decision_log(tmp_path: Path) -> None:
    recs = [record(0.0), record(1.0, mode="AVOID", notes=["target lost: avoiding"]),
            record(2.0, mode="AVOID", notes=["target lost: avoiding"]),
            record(3.0, commanded=False, mode="IDLE")]
    write_decisions(tmp_path, recs)
    got = [(t, text) for t, _, text in events(load_flight(tmp_path))]
    assert got == [(0.0, "mode TRACK"), (1.0, "target lost: avoiding"), (1.0, "mode AVOID"),
                   (3.0, "mode stand-down")]


def test_zones_circles_ellipses_and_polygons_are_drawn(tmp_path: Path) -> None:
    from matplotlib.patches import Ellipse, Polygon

    poly = zone(3, vertices=[[0, 0], [0, 100], [100, 100]])
    assert zone_vertices(poly) == [(0.0, 0.0), (0.0, 100.0), (100.0, 100.0)]
    assert zone_vertices(zone(1)) is None
    ax = new_figure().add_subplot()
    add_zone(ax, zone(1))
    add_zone(ax, zone(2, minor_ratio=0.5, orientation_deg=30.0))
    add_zone(ax, poly)
    kinds = [type(p) for p in ax.patches]
    assert kinds.count(Ellipse) == 4 and kinds.count(Polygon) == 1
    moving = [record(float(t), zones=[zone(1), zone(4, east=300.0 + 10 * t)]) for t in range(3)]
    write_decisions(tmp_path, [*moving, record(3.0, zones=[poly])])
    plot = trajectory_plot(load_flight(tmp_path))
    assert plot.png is not None and plot.png.startswith(PNG_MAGIC)
    assert "3 zone(s)" in plot.caption
