"""Loop-speed benchmark: the SITL loop as two real processes over loopback UDP.

1. Lockstep, reference scenario: simulated seconds per wall second (target >= 30).
2. Lockstep, ``physical-jsbsim`` (the 6-DoF JSBSim aircraft; skipped, and said so, without
   the jsbsim extra): simulated seconds per wall second (target >= 10), the share of
   decisions applied (target >= 95 %) and the no-fly waypoints (target 0).
3. Real time, 1 Hz decisions: the companion's CPU share of one core and its peak
   RSS (targets < 5 % and < 150 MB), read from /proc (Linux).

    python benchmarks/loop_speed.py [--scenario reference] [--policy hierarchical]
                                    [--realtime-s 60] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

from companion.config import nested_overrides
from companion.demo import free_udp_port, scenario_overrides
from sim_autopilot.testing.processes import child_env
from sim_autopilot.world.scenario import load_scenario


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process, from /proc/PID/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def run_loop(work: Path, scenario_file: Path, policy: str, seed: int, *, lockstep: bool,
             speedup: float = 1.0, sample_after_s: float = 0.0) -> dict[str, Any]:
    """Run sim + companion to the scenario's end; returns the summary and companion figures."""
    scenario = load_scenario(scenario_file)
    port = free_udp_port()
    cfg = nested_overrides({**scenario_overrides(scenario), "guidance.policy": policy})
    cfg_file = work / f"field-{port}.yaml"
    cfg_file.write_text(yaml.safe_dump(cfg))
    summary = work / f"summary-{port}.json"
    sim_cmd = [sys.executable, "-m", "sim_autopilot", "--mavlink", f"udpin:127.0.0.1:{port}",
               "--scenario", str(scenario_file), "--seed", str(seed), "--summary", str(summary)]
    sim_cmd += ["--lockstep"] if lockstep else ["--speedup", str(speedup)]
    comp_cmd = [sys.executable, "-m", "companion", "--mavlink", f"udpout:127.0.0.1:{port}",
                "--config", str(cfg_file), "--log-dir", str(work / "logs")]
    sim = subprocess.Popen(sim_cmd, env=child_env(), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    comp = subprocess.Popen(comp_cmd, env=child_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    cpu0 = t_cpu0 = None
    try:
        while sim.poll() is None:
            time.sleep(0.2)
            if cpu0 is None and time.monotonic() - t0 >= sample_after_s:
                cpu0, t_cpu0 = cpu_seconds(comp.pid), time.monotonic()
        cpu1, t_cpu1 = cpu_seconds(comp.pid), time.monotonic()
        rss = peak_rss_mb(comp.pid)
    finally:
        comp.terminate()
        try:
            comp.wait(10)
        except subprocess.TimeoutExpired:
            comp.kill()
    result = json.loads(summary.read_text())
    assert cpu0 is not None and t_cpu0 is not None
    result["companion_cpu_share"] = (cpu1 - cpu0) / max(t_cpu1 - t_cpu0, 1e-9)
    result["companion_peak_rss_mb"] = rss
    result["loop_wall_s"] = time.monotonic() - t0
    return result


def jsbsim_line(work: Path, policy: str, seed: int) -> None:
    """The lockstep loop on ``physical-jsbsim`` (the JSBSim aircraft), one printed line."""
    try:
        import jsbsim  # noqa: F401
    except ImportError:
        print("lockstep physical-jsbsim: not run (pip install '.[jsbsim]')")
        return
    scenario = load_scenario("physical-jsbsim")
    path = work / "physical-jsbsim.yaml"
    path.write_text(yaml.safe_dump(scenario.model_dump()))
    r = run_loop(work, path, policy, seed, lockstep=True)
    decisions = r["decisions_applied"] + r["decisions_missed"]
    print(f"lockstep physical-jsbsim ({policy}, seed {seed}): "
          f"{r['sim_time_s'] / r['wall_time_s']:.1f} sim s per wall s (target >= 10); "
          f"decisions applied {r['decisions_applied']} of {decisions} "
          f"({100 * r['decisions_applied'] / max(decisions, 1):.0f} %, target >= 95 %), "
          f"no-fly waypoints {r['nofly_waypoints']} (target 0), mean error "
          f"{r['mean_distance_error_m']:.2f} m")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="reference")
    ap.add_argument("--policy", default="hierarchical")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--realtime-s", type=float, default=60.0,
                    help="simulated (= wall) seconds of the real-time run")
    args = ap.parse_args()
    scenario = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        full = work / "full.yaml"
        full.write_text(yaml.safe_dump(scenario.model_dump()))
        ls = run_loop(work, full, args.policy, args.seed, lockstep=True)
        rate = ls["sim_time_s"] / ls["wall_time_s"]
        print(f"lockstep {scenario.name} ({args.policy}, seed {args.seed}): "
              f"{ls['sim_time_s']:.0f} sim s in {ls['wall_time_s']:.1f} wall s = "
              f"{rate:.1f} sim s per wall s (target >= 30); decisions applied "
              f"{ls['decisions_applied']}, missed {ls['decisions_missed']}, "
              f"no-fly waypoints {ls['nofly_waypoints']}; whole run with process start-up, "
              f"connection and settle time: {ls['loop_wall_s']:.1f} s")
        jsbsim_line(work, args.policy, args.seed)
        data = scenario.model_dump()
        data["duration_s"] = args.realtime_s
        short = work / "realtime.yaml"
        short.write_text(yaml.safe_dump(data))
        rt = run_loop(work, short, args.policy, args.seed, lockstep=False, speedup=1.0,
                      sample_after_s=10.0)
        print(f"real time x1, {args.realtime_s:.0f} s, 1 Hz decisions: companion CPU "
              f"{100 * rt['companion_cpu_share']:.1f} % of one core (target < 5 %, "
              f"sampled after a 10 s warm-up), peak RSS {rt['companion_peak_rss_mb']:.0f} MB "
              f"(target < 150 MB); decisions applied {rt['decisions_applied']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
