"""``companion demo``: the bundled sim autopilot and the companion over loopback UDP.

The sim autopilot runs as a subprocess (``python -m sim_autopilot --mavlink
udpin:127.0.0.1:PORT ...``) on a free port; the companion runs in this process with
``udpout:127.0.0.1:PORT``, its vehicle limits, radar model, obstacle sensor range and
local origin taken from the scenario (what a field config would say for that
airframe and site). Lockstep by default, for speed and reproducibility. Writes to
``--out``: ``summary.json`` (the sim's run summary), ``logs/<UTC>/`` (decisions and
tlog), ``sim.log``, ``trajectory.png`` and ``report.html`` (``companion report`` of the
run's logs).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import math
import os
import signal
import socket
import sys
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from companion.cli_common import (
    EXIT_BAD_INPUT,
    EXIT_FAILURE,
    add_config_arguments,
    add_verbosity_argument,
    configure_logging,
    fail,
)
from companion.config import FieldConfig, load_config
from companion.decision_log import read_decisions
from companion.errors import ConfigError, GuidanceError
from companion.plotting import add_zone

log = logging.getLogger(__name__)

__all__ = [
    "DemoOptions",
    "DemoResult",
    "demo_parser",
    "free_udp_port",
    "plot_trajectory",
    "run_demo",
    "scenario_overrides",
    "sim_command",
]

DEFAULT_SCENARIO = "reference"
SUMMARY_FILE = "summary.json"
TRAJECTORY_FILE = "trajectory.png"
SIM_LOG_FILE = "sim.log"


@dataclass(frozen=True, slots=True)
class DemoOptions:
    """What ``companion demo`` was asked to do."""

    scenario: str = DEFAULT_SCENARIO
    policy: str | None = None
    seed: int = 0
    out: Path = Path("demo-out")
    lockstep: bool = True
    speedup: float = 10.0
    config: str | None = None
    status: bool = True


@dataclass(frozen=True, slots=True)
class DemoResult:
    """Where the demo left its results, and the sim's summary."""

    exit_code: int
    summary: dict[str, Any] | None
    summary_path: Path
    trajectory_path: Path | None
    log_dir: Path | None
    report_path: Path | None = None


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody is bound to right now on ``host``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def scenario_overrides(scenario: Any) -> dict[str, Any]:
    """Field-config overrides that describe the scenario's airframe, radar (as
    :func:`sim_autopilot.world.nav_error.radar_model_for`), target beacon (as
    :func:`sim_autopilot.world.beacon.target_settings`) and site.

    The fence is not used: the sim serves its static zones as fence circles at their
    true positions, which would tell the companion about obstacles its sensor has
    not yet detected (and break the agreement with the in-process campaign).
    """
    from sim_autopilot.world.beacon import target_settings
    from sim_autopilot.world.nav_error import radar_model_for

    lim = scenario.uav.limits
    o = scenario.origin
    beacon = scenario.target.beacon  # a GPS beacon on the target: target.source beacon
    target = {} if beacon is None else {
        f"target.{k}": v for k, v in asdict(target_settings(beacon)).items()}
    # The radar the sim plays, with its navigation error: the in-process campaign's too.
    radar = {f"radar.{k}": v for k, v in asdict(radar_model_for(scenario)).items()}
    return {
        **target,
        **radar,
        "vehicle.speed_min": lim.speed_min,
        "vehicle.speed_max": lim.speed_max,
        "vehicle.accel_max": lim.accel_max,
        "vehicle.bank_max_deg": lim.bank_max_deg,
        "guidance.sensor_range_m": scenario.obstacle_detection_range_m,
        "origin": {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m},
        "obstacles.use_fence": False,
    }


def demo_config(options: DemoOptions, scenario: Any, port: int) -> FieldConfig:
    """The companion's config for this demo (file, then scenario, then flags)."""
    overrides: dict[str, Any] = {
        **scenario_overrides(scenario),
        "guidance.policy": options.policy,
        "mavlink.url": f"udpout:127.0.0.1:{port}",
        "logging.dir": str(options.out / "logs"),
    }
    return load_config(options.config, overrides)


def sim_command(scenario: str, seed: int, port: int, summary: Path, *, lockstep: bool,
                speedup: float) -> list[str]:
    """The sim autopilot's command line (agreed with sim_autopilot/cli.py)."""
    cmd = [sys.executable, "-m", "sim_autopilot", "--mavlink", f"udpin:127.0.0.1:{port}",
           "--scenario", scenario, "--seed", str(seed), "--summary", str(summary)]
    cmd += ["--lockstep"] if lockstep else ["--speedup", f"{speedup:g}"]
    return cmd


def _child_env() -> dict[str, str]:
    """This process's environment, with the package's root on PYTHONPATH (a source checkout)."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    if root not in parts:
        env["PYTHONPATH"] = os.pathsep.join([root, *parts])
    return env


def _scenario_arg(spec: str) -> str:
    """A path the child can open whatever its cwd, or a bundled name as given."""
    p = Path(spec)
    return str(p.resolve()) if p.exists() else spec


async def _terminate(proc: asyncio.subprocess.Process, grace_s: float = 3.0) -> None:
    if proc.returncode is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        proc.terminate()
    try:
        await asyncio.wait_for(proc.wait(), grace_s)
    except asyncio.TimeoutError:
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
        await proc.wait()


async def run_demo(options: DemoOptions) -> DemoResult:
    """Run the demo to the scenario's end (raises ConfigError for bad input)."""
    from companion.service import run_companion
    from companion.status import StatusLine
    from sim_autopilot.world.scenario import load_scenario

    scenario = load_scenario(options.scenario)
    if not (options.lockstep or (options.speedup > 0 and math.isfinite(options.speedup))):
        raise ConfigError("must be a positive number", key="--speedup")
    out = options.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create: {exc.strerror}", source=str(out)) from None
    port = free_udp_port()
    config = demo_config(options, scenario, port)
    summary_path = out / SUMMARY_FILE
    with contextlib.suppress(FileNotFoundError):
        summary_path.unlink()
    cmd = sim_command(_scenario_arg(options.scenario), options.seed, port, summary_path,
                      lockstep=options.lockstep, speedup=options.speedup)
    log.info("demo: %s, policy %s, seed %d, %s; results in %s", scenario.name,
             config.guidance.policy, options.seed,
             "lockstep" if options.lockstep else f"real time x{options.speedup:g}", out)
    status = StatusLine(interval_s=config.logging.status_interval_s) if options.status else None
    if status is not None:
        status.attach_to_logging()
    stop = asyncio.Event()
    with open(out / SIM_LOG_FILE, "wb") as sim_log:
        proc = await asyncio.create_subprocess_exec(
            *cmd, stdin=asyncio.subprocess.DEVNULL, stdout=sim_log, stderr=sim_log,
            env=_child_env())
        loop = asyncio.get_running_loop()
        installed = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, proc.terminate)
                installed.append(sig)
        companion_task = asyncio.create_task(run_companion(
            config, sinks=(status,) if status is not None else (), stop=stop,
            install_signals=False))
        sim_task = asyncio.create_task(proc.wait())
        try:
            await asyncio.wait({companion_task, sim_task}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            if not sim_task.done():
                log.error("demo: the companion stopped before the sim; stopping the sim")
                await _terminate(proc)
            stop.set()
            for sig in installed:
                loop.remove_signal_handler(sig)
            if status is not None:
                status.close()
        run = await companion_task
    rc = proc.returncode
    summary = _read_summary(summary_path)
    trajectory = None
    if run.decisions_path is not None and run.decisions_path.exists():
        trajectory = out / TRAJECTORY_FILE
        try:
            plot_trajectory(read_decisions(run.decisions_path), trajectory,
                            title=f"{scenario.name} / {config.guidance.policy} / seed "
                                  f"{options.seed}")
        except (OSError, ValueError) as exc:
            log.warning("demo: no trajectory plot: %s", exc)
            trajectory = None
    report = _write_report(run.log_dir, out)
    ok = rc == 0 and summary is not None
    if not ok:
        log.error("demo: the sim autopilot exited with %s (see %s)", rc, out / SIM_LOG_FILE)
    return DemoResult(0 if ok else 1, summary, summary_path, trajectory, run.log_dir, report)


def _write_report(log_dir: Path | None, out: Path) -> Path | None:
    """``companion report`` of the run's logs into ``out`` (a failure costs a warning)."""
    from companion.report import build_report

    if log_dir is None:
        return None
    try:
        path = build_report(log_dir, out).path
    except (OSError, ValueError) as exc:
        log.warning("demo: no report: %s", exc)
        return None
    log.info("demo: report written to %s", path)
    return path


def _read_summary(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def log_summary(result: DemoResult) -> None:
    """A short final block: how the run went, where the results are."""
    s = result.summary or {}

    def num(key: str, fmt: str) -> str:
        v = s.get(key)
        return format(v, fmt) if isinstance(v, (int, float)) else "n/a"

    lines = [
        f"policy            {s.get('policy')}",
        f"decisions         {num('decisions_applied', 'd')} applied, "
        f"{num('decisions_missed', 'd')} missed",
        f"distance error    {num('mean_distance_error_m', '.2f')} m (mean)",
        f"danger waypoints  {num('danger_waypoints', 'd')}",
        f"no-fly waypoints  {num('nofly_waypoints', 'd')}",
        f"min clearance     {num('min_nofly_clearance_m', '.1f')} m to no-fly",
        f"decision time     {num('mean_decision_time_s', '.4f')} s (mean)",
        f"wall time         {num('wall_time_s', '.1f')} s for {num('sim_time_s', '.0f')} s",
        f"summary           {result.summary_path}",
        f"trajectory        {result.trajectory_path or '(none)'}",
        f"report            {result.report_path or '(none)'}",
        f"logs              {result.log_dir or '(none)'}",
    ]
    log.info("demo finished:\n  %s", "\n  ".join(lines))


# -- the trajectory plot -------------------------------------------------------------


def plot_trajectory(decisions: Sequence[Mapping[str, Any]], path: Path, *,
                    title: str = "") -> None:
    """UAV path, target estimates and zones (danger dashed, no-fly filled) from a decision log.

    The companion only knows estimates, so no truth is drawn; zones are drawn where
    they were last seen, with the track of their centres for moving ones.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not decisions:
        raise ValueError("no decisions to plot")
    fig = Figure(figsize=(8, 7))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ue = [d["uav"]["east"] for d in decisions]
    un = [d["uav"]["north"] for d in decisions]
    ax.plot(ue, un, "-", color="tab:blue", lw=1.5, label="UAV")
    ax.plot(ue[:1], un[:1], "o", color="tab:blue")
    est = [d["target"]["mean"] for d in decisions if d.get("target")]
    if est:
        ax.plot([m[1] for m in est], [m[0] for m in est], ".", color="tab:green", ms=3,
                label="target estimate")
    last: dict[int, Mapping[str, Any]] = {}
    tracks: dict[int, list[tuple[float, float]]] = {}
    for d in decisions:
        for z in d.get("obstacles", ()):
            last[int(z["id"])] = z
            tracks.setdefault(int(z["id"]), []).append((z["east"], z["north"]))
    for zid, z in last.items():
        add_zone(ax, z)
        pts = tracks[zid]
        if len(set(pts)) > 1:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], ":", color="tab:red", lw=1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title or "companion run")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    fig.savefig(path, dpi=110, bbox_inches="tight")


# -- command line ----------------------------------------------------------------------


def demo_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="companion demo",
        description="Run the bundled sim autopilot and the companion over loopback UDP; "
                    "write the run summary, logs and a trajectory plot.")
    p.add_argument("--scenario", default=DEFAULT_SCENARIO, metavar="FILE_OR_NAME",
                   help="scenario YAML or a bundled name (default: reference)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="run seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("demo-out"), metavar="DIR",
                   help="output directory (default: demo-out)")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true",
                       help="hold the sim for every decision (the default)")
    clock.add_argument("--speedup", type=float, metavar="X",
                       help="real time, X simulated seconds per wall second")
    add_config_arguments(p)
    p.add_argument("--no-status", action="store_true", help="no live status line")
    add_verbosity_argument(p)
    return p


def demo_main(argv: Sequence[str]) -> int:
    """``companion demo ...``; exit 0 ok, 2 bad input, 1 the run failed."""
    args = demo_parser().parse_args(argv)
    configure_logging(logging.INFO, args.verbose)
    options = DemoOptions(
        scenario=args.scenario, policy=args.policy, seed=args.seed, out=args.out,
        lockstep=args.speedup is None, speedup=args.speedup or 10.0, config=args.config,
        status=not args.no_status)
    try:
        result = asyncio.run(run_demo(options))
    except ConfigError as exc:
        fail("companion demo", exc, EXIT_BAD_INPUT)
    except (GuidanceError, OSError) as exc:
        fail("companion demo", exc, EXIT_FAILURE)
    log_summary(result)
    return result.exit_code
