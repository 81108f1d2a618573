"""``companion report`` on the demo's logs: one self-contained HTML file with the plots;
bad input is one line on stderr naming the file, exit 2, and what can be shown is."""

from __future__ import annotations

import base64
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from companion.demo import DemoResult
from sim_autopilot.testing.processes import child_env, short_demo

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
IMG = re.compile(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


def pngs(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in IMG.findall(page)]


def report(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "companion", "report", *args],
                          capture_output=True, text=True, timeout=120, env=child_env())


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> DemoResult:
    d = tmp_path_factory.mktemp("demo")
    result = short_demo(d, seed=3)
    assert result.exit_code == 0, (d / "out" / "sim.log").read_text()[-3000:]
    return result


def test_the_demo_links_its_report(demo: DemoResult) -> None:
    assert demo.report_path is not None and demo.log_dir is not None
    assert demo.report_path == demo.log_dir.parent.parent / "report.html"
    assert len(pngs(demo.report_path.read_text())) >= 6


@pytest.mark.timeout(120)
def test_report_writes_one_html_file_with_the_plots(demo: DemoResult, tmp_path: Path) -> None:
    assert demo.log_dir is not None
    out = tmp_path / "report"
    res = report(str(demo.log_dir), "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == str(out / "report.html")
    assert [p.name for p in out.iterdir()] == ["report.html"]
    page = (out / "report.html").read_text()
    images = pngs(page)
    assert len(images) >= 6 and all(i.startswith(PNG_MAGIC) for i in images)
    for title in ("Trajectory", "Mode timeline", "Estimate standard deviation", "Innovation",
                  "Decision time: histogram", "Decision time: series",
                  "Bank: commanded against achieved", "Airspeed: commanded against achieved",
                  "Link health"):
        assert f"<h2>{title}</h2>" in page
    assert "policy (announced)</td><td>hierarchical" in page
    assert not re.search(r'(src|href)="(?!data:)', page)


@pytest.mark.timeout(60)
def test_a_missing_directory_is_bad_input(tmp_path: Path) -> None:
    res = report(str(tmp_path / "nowhere"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(tmp_path / "nowhere") in lines[0], res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.timeout(120)
def test_a_corrupt_line_is_bad_input_but_the_report_is_written(demo: DemoResult,
                                                               tmp_path: Path) -> None:
    assert demo.log_dir is not None
    run = tmp_path / "run"
    shutil.copytree(demo.log_dir, run)
    decisions = run / "decisions.jsonl"
    lines = decisions.read_text().splitlines(keepends=True)
    decisions.write_text("".join([*lines[:2], "{\"time\": 2.0, \"uav\": \n", *lines[2:]]))
    res = report(str(run))
    assert res.returncode == 2
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and str(decisions) in err[0] and "line 3" in err[0], res.stderr
    page = (run / "report.html").read_text()
    assert len(pngs(page)) >= 6
    assert "1 corrupt line(s) skipped (line 3)" in page


@pytest.mark.timeout(120)
def test_an_empty_decision_log_still_shows_the_tlog(demo: DemoResult, tmp_path: Path) -> None:
    assert demo.log_dir is not None
    run = tmp_path / "run"
    shutil.copytree(demo.log_dir, run)
    (run / "decisions.jsonl").write_text("")
    res = report(str(run))
    assert res.returncode == 2 and "no decision records" in res.stderr
    page = (run / "report.html").read_text()
    assert len(pngs(page)) >= 3  # bank, airspeed and link health from the tlog
    assert "Not in this log: no decision records." in page
