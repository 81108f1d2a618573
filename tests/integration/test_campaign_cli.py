"""`sim-autopilot campaign` (`python -m sim_autopilot campaign`): exit codes and messages;
and a smoke run of the decision-time benchmark script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from companion.testing.site import short_scenario
from sim_autopilot.cli import main
from sim_autopilot.testing.processes import child_env

REPO = Path(__file__).resolve().parents[2]

SHORT: dict[str, Any] = short_scenario("cli_short", 8)


def write_scenario(tmp_path: Path, name: str = "short.yaml", **changes: Any) -> Path:
    data = {**SHORT, **changes}
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def run_module(args: list[str], cwd: Path, timeout: float = 60.0,
               module: bool = True) -> subprocess.CompletedProcess[str]:
    env = {**child_env(), "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "sim_autopilot", *args] if module else [sys.executable, *args]
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout, check=False)


def campaign_args(scenario: Path | str, out: Path, *extra: str,
                  policies: str = "none") -> list[str]:
    return ["campaign", "--scenario", str(scenario), "--runs", "1", "--seed", "0",
            "--policies", policies, "--out", str(out), *extra]


def assert_bad_input(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# -- bad input: exit 2, one line naming the file and the key --------------------------

@pytest.mark.parametrize(
    ("label", "changes", "key"),
    [("nofly-above-danger", {"obstacles": [{"north": 0, "east": 280, "r_nofly": 90,
                                            "r_danger": 60}]}, "obstacles.0"),
     ("unknown-key", {"uav": {**SHORT["uav"], "wingspan": 3}}, "uav.wingspan"),
     ("bad-radar-type", {"radar": {**SHORT["radar"], "sigma_r": "big"}}, "radar.sigma_r")],
    ids=["nofly-above-danger", "unknown-key", "bad-radar-type"],
)
def test_bad_scenario_exits_2_with_one_line_naming_file_and_key(
    tmp_path: Path, label: str, changes: dict[str, Any], key: str
) -> None:
    bad = write_scenario(tmp_path, f"BAD_{label}.yaml", **changes)
    out = tmp_path / "out"
    proc = run_module(campaign_args(bad, out), tmp_path)
    assert_bad_input(proc, bad.name, key)
    assert proc.stdout == ""
    assert not out.exists()  # nothing ran, nothing written


def test_missing_scenario_file_exits_2(tmp_path: Path) -> None:
    proc = run_module(campaign_args(tmp_path / "nowhere.yaml", tmp_path / "out"), tmp_path)
    assert_bad_input(proc, "nowhere.yaml")


def test_bad_yaml_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: [unclosed\nduration_s: 3\n")
    proc = run_module(campaign_args(bad, tmp_path / "out"), tmp_path)
    assert_bad_input(proc, "broken.yaml", "YAML")


def test_unknown_policy_exits_2(tmp_path: Path) -> None:
    good = write_scenario(tmp_path)
    proc = run_module(campaign_args(good, tmp_path / "out", policies="none,warp_drive"),
                      tmp_path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "warp_drive" in proc.stderr and "policies" in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("extra", "needle"),
    [(["--runs", "0"], "--runs"), (["--workers", "0"], "--workers"),
     (["--executor", "dask"], "--scheduler")],
    ids=["zero-runs", "zero-workers", "dask-without-scheduler"],
)
def test_bad_arguments_exit_2_in_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], needle: str
) -> None:
    good = write_scenario(tmp_path)
    code = main(campaign_args(good, tmp_path / "out", *extra))
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], err


def test_missing_config_file_exits_2_in_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = write_scenario(tmp_path)
    code = main(campaign_args(good, tmp_path / "out", "--config",
                              str(tmp_path / "field_missing.yaml")))
    err = capsys.readouterr().err
    assert code == 2
    assert "field_missing.yaml" in err and len(err.strip().splitlines()) == 1


def test_out_path_that_is_a_file_is_bad_input(tmp_path: Path) -> None:
    good = write_scenario(tmp_path)
    afile = tmp_path / "not_a_dir"
    afile.write_text("x")
    proc = run_module(campaign_args(good, afile, "--no-plots"), tmp_path)
    assert_bad_input(proc, "not_a_dir")


# -- success ------------------------------------------------------------------------

def test_campaign_cli_success_writes_outputs_and_exits_0(tmp_path: Path) -> None:
    good = write_scenario(tmp_path)
    out = tmp_path / "out"
    args = ["campaign", "--scenario", str(good), "--runs", "2", "--seed", "4",
            "--policies", "none,hierarchical", "--horizon", "3", "--no-plots",
            "--out", str(out)]
    proc = run_module(args, tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    doc = json.loads((out / "summary.json").read_text())
    assert (doc["scenario"], doc["runs"], doc["seed"], doc["horizon"]) == ("cli_short", 2, 4, 3)
    assert list(doc["policies"]) == ["none", "hierarchical"]
    for pol in doc["policies"].values():
        assert [(p["run"], p["seed"]) for p in pol["per_run"]] == [(0, 4), (1, 5)]
    assert (out / "table.md").is_file() and (out / "runs.csv").is_file()
    assert not list(out.glob("*.png"))  # --no-plots


def test_cli_bundled_name_resolves(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A bundled name is accepted by --scenario (the run itself is stubbed out)."""
    seen: dict[str, Any] = {}

    def fake_run_campaign(scenario: Any, policies: Any, runs: int, seed: int, out: Path,
                          **kw: Any) -> dict[str, Any]:
        seen.update(name=scenario.name, policies=policies, runs=runs, seed=seed, out=out, **kw)
        return {"policies": {}}

    import sim_autopilot.runs.campaign as campaign

    monkeypatch.setattr(campaign, "run_campaign", fake_run_campaign)
    code = main(["campaign", "--scenario", "reference", "--runs", "3", "--seed", "9",
                 "--policies", "penalty,constrained", "--workers", "2", "--out",
                 str(tmp_path / "o")])
    assert code == 0
    assert seen["name"] == "reference" and seen["policies"] == ["penalty", "constrained"]
    assert (seen["runs"], seen["seed"], seen["workers"]) == (3, 9, 2)
    assert seen["executor"] == "process" and seen["plots"] is True


# -- the decision-time benchmark ----------------------------------------------------

def test_decision_time_benchmark_smoke(tmp_path: Path) -> None:
    script = REPO / "benchmarks" / "decision_time.py"
    scn = write_scenario(tmp_path, duration_s=6)
    proc = run_module([str(script), "--scenario", str(scn), "--horizons", "5",
                       "--policies", "none"], tmp_path, timeout=120, module=False)
    assert proc.returncode == 0, proc.stderr
    rows = [ln.split() for ln in proc.stdout.splitlines() if ln.startswith("none")]
    assert len(rows) == 1, proc.stdout
    row = rows[0]
    assert row[1] == "5" and row[2] == "6"  # horizon, decisions recorded
    # ours, the previous (SLSQP) path and the paper-style baseline: median and p99 (ms)
    assert all(c.endswith("m") and float(c[:-1]) > 0 for c in row[3:9]), row
    assert float(row[9]) == pytest.approx(float(row[10]), abs=0.05)  # equal objectives
    assert row[12].endswith("%")  # share of decisions at least as good as the baseline
