"""``companion demo`` end to end on a short scenario, and its trajectory plot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from companion.decision_log import read_decisions
from companion.demo import DemoOptions, plot_trajectory, run_demo, sim_command
from sim_autopilot.testing.processes import child_env

ROOT = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def short_scenario(tmp_path: Path, duration_s: float = 12.0) -> Path:
    """The reference scenario, shortened, with a zone the sensor sees from the start."""
    text = (ROOT / "sim_autopilot" / "scenarios" / "reference.yaml").read_text()
    data = yaml.safe_load(text)
    data["name"] = "short"
    data["duration_s"] = duration_s
    data["randomize"] = {"uav_position_std_m": 0.0, "obstacle_position_std_m": 0.0}
    data["obstacles"] = [{"north": 0, "east": 250, "r_nofly": 40, "r_danger": 90}]
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_sim_command_is_the_agreed_one(tmp_path: Path) -> None:
    cmd = sim_command("reference", 4, 14555, tmp_path / "summary.json", lockstep=True,
                      speedup=10.0)
    assert cmd[1:] == ["-m", "sim_autopilot", "--mavlink", "udpin:127.0.0.1:14555",
                       "--scenario", "reference", "--seed", "4", "--summary",
                       str(tmp_path / "summary.json"), "--lockstep"]
    assert sim_command("x", 0, 1, tmp_path, lockstep=False, speedup=12.5)[-2:] == [
        "--speedup", "12.5"]


@pytest.mark.timeout(120)
async def test_run_demo_in_process(tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = await run_demo(DemoOptions(scenario=str(short_scenario(tmp_path)), seed=2,
                                        out=out, status=False))
    assert result.exit_code == 0, (out / "sim.log").read_text()
    assert result.summary is not None
    assert result.summary["decisions_missed"] == 0
    assert result.summary["decisions_applied"] == 12
    assert result.summary["policy"] == "hierarchical"
    assert result.trajectory_path == out / "trajectory.png"
    assert result.trajectory_path.read_bytes().startswith(PNG_MAGIC)
    assert result.log_dir is not None and result.log_dir.parent == out / "logs"
    rows = read_decisions(result.log_dir / "decisions.jsonl")
    assert len(rows) == 12 and any(r["obstacles"] for r in rows)
    assert (result.log_dir / "mavlink.tlog").stat().st_size > 0


@pytest.mark.timeout(120)
def test_demo_command_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    env = child_env()
    res = subprocess.run(
        [sys.executable, "-m", "companion", "demo", "--scenario",
         str(short_scenario(tmp_path, 8.0)), "--policy", "constrained", "--seed", "5",
         "--out", str(out)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=100)
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy"] == "constrained"
    assert summary["decisions_missed"] == 0 and summary["nofly_waypoints"] == 0
    assert (out / "trajectory.png").read_bytes().startswith(PNG_MAGIC)
    assert "demo finished" in res.stderr and "no-fly waypoints" in res.stderr


def test_plot_draws_paths_and_zones(tmp_path: Path) -> None:
    def row(t: float, n: float, e: float) -> dict[str, object]:
        return {
            "time": t, "uav": {"north": n, "east": e},
            "target": {"mean": [0.0, 15.0 * t, 0.0, 15.0]},
            "obstacles": [
                {"id": 1, "north": 0.0, "east": 300.0, "r_nofly": 50.0, "r_danger": 100.0,
                 "minor_ratio": 0.5, "orientation_deg": 30.0},
                {"id": 2, "north": 100.0 + t, "east": 0.0, "r_nofly": 20.0, "r_danger": 40.0,
                 "minor_ratio": None, "orientation_deg": None},
            ],
        }

    path = tmp_path / "t.png"
    plot_trajectory([row(t, -100.0 + 2 * t, 20.0 * t) for t in range(10)], path, title="x")
    assert path.read_bytes().startswith(PNG_MAGIC)
    with pytest.raises(ValueError):
        plot_trajectory([], tmp_path / "empty.png")
