"""The companion process at 1 Hz: its CPU share of one core, peak RSS, and the time
from its start to its first command.

Starts the bundled sim (real time, ``udpin`` on a free 127.0.0.1 port) and the
companion (``udpout``) as in benchmarks/loop_speed.py, with ``--log-dir``; the first
command is the first line of the companion's ``decisions.jsonl`` (flushed every
cycle, written when the decision's commands are emitted). The dialect cache is warmed
by a first start, so the figure is the cached one; the start-up is repeated
``--repeats`` times and the median printed. CPU and RSS come from /proc (Linux).

    python benchmarks/companion_cpu.py [--policy hierarchical] [--seconds 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from loop_speed import cpu_seconds, peak_rss_mb

from companion.config import nested_overrides
from companion.demo import free_udp_port, scenario_overrides
from sim_autopilot.testing.processes import child_env, stop
from sim_autopilot.world.scenario import load_scenario


def first_decision(log_dir: Path, deadline: float) -> float | None:
    """Monotonic time the first decision line appears under ``log_dir`` (None at deadline)."""
    while time.monotonic() < deadline:
        for path in log_dir.glob("*/decisions.jsonl"):
            if path.stat().st_size > 0:
                return time.monotonic()
        time.sleep(0.01)
    return None


def one_run(work: Path, scenario_file: Path, policy: str, seconds: float,
            sample_after_s: float, start_only: bool = False) -> dict[str, float]:
    """Sim and companion for ``seconds`` of real time (or until the first command if
    ``start_only``); the companion's figures."""
    port = free_udp_port()
    scenario = load_scenario(scenario_file)
    cfg = work / f"field-{port}.yaml"
    cfg.write_text(yaml.safe_dump(nested_overrides({**scenario_overrides(scenario),
                                                    "guidance.policy": policy})))
    logs = work / f"logs-{port}"
    sim = subprocess.Popen(
        [sys.executable, "-m", "sim_autopilot", "--mavlink", f"udpin:127.0.0.1:{port}",
         "--scenario", str(scenario_file), "--seed", "0", "--speedup", "1",
         "--summary", str(work / f"summary-{port}.json")],
        env=child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # the sim listening before the companion starts
    t0 = time.monotonic()
    comp = subprocess.Popen(
        [sys.executable, "-m", "companion", "--mavlink", f"udpout:127.0.0.1:{port}",
         "--config", str(cfg), "--log-dir", str(logs)],
        env=child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t_first = first_decision(logs, t0 + seconds)
        if start_only:
            return {"first_command_s": (t_first - t0) if t_first is not None else math.nan}
        while time.monotonic() - t0 < sample_after_s:
            time.sleep(0.1)
        cpu0, w0 = cpu_seconds(comp.pid), time.monotonic()
        while time.monotonic() - t0 < seconds and sim.poll() is None:
            time.sleep(0.2)
        cpu1, w1 = cpu_seconds(comp.pid), time.monotonic()
        rss = peak_rss_mb(comp.pid)
    finally:
        for proc in (comp, sim):
            stop(proc)
    return {"first_command_s": (t_first - t0) if t_first is not None else math.nan,
            "cpu_share": (cpu1 - cpu0) / max(w1 - w0, 1e-9), "peak_rss_mb": rss}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="reference")
    ap.add_argument("--policy", default="hierarchical")
    ap.add_argument("--seconds", type=float, default=60.0, help="real-time seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="start-ups measured (median)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        data = load_scenario(args.scenario).model_dump(mode="json", exclude_none=True)
        data["duration_s"] = args.seconds + 30.0
        scenario_file = work / "scenario.yaml"
        scenario_file.write_text(yaml.safe_dump(data, sort_keys=False))
        one_run(work, scenario_file, args.policy, 30.0, 0.0, True)  # warms the dialect cache
        starts = [one_run(work, scenario_file, args.policy, 30.0, 0.0, True)["first_command_s"]
                  for _ in range(max(1, args.repeats))]
        full = one_run(work, scenario_file, args.policy, args.seconds, 10.0)
    print(f"companion ({args.policy}, 1 Hz, {args.scenario}): start to first command "
          f"median {statistics.median(starts):.2f} s over {len(starts)} cached start-ups "
          f"({', '.join(f'{s:.2f}' for s in starts)}; target < 3 s)")
    print(f"CPU {100 * full['cpu_share']:.2f} % of one core over {args.seconds - 10:.0f} s "
          f"after a 10 s warm-up (target < 2 %); peak RSS {full['peak_rss_mb']:.0f} MB "
          "(target <= 200 MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
