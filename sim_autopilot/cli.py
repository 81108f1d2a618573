"""``sim-autopilot``: the software autopilot over MAVLink, and the Monte Carlo campaign.

    sim-autopilot --mavlink URL [--scenario FILE] [--seed N] [--lockstep] ...
    sim-autopilot campaign --scenario FILE --runs N --seed S --policies a,b,c --out DIR
                           [--silence-at START:STOP:STEP]

Exit codes: 0 success, 2 bad input (one line naming the file and key), 1 runtime failure.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from companion.errors import ConfigError, GuidanceError
from companion.guidance import POLICIES

log = logging.getLogger("sim_autopilot")

DEFAULT_URL = "udpout:127.0.0.1:14550"


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging")


def _policies(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in POLICIES]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown policy {', '.join(bad) or '(none)'}; choose from {', '.join(POLICIES)}")
    return names


def _silence_at(text: str) -> list[float]:
    from sim_autopilot.runs.silence import parse_silence_at

    try:
        return parse_silence_at(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def campaign_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sim-autopilot campaign",
        description="In-process Monte Carlo campaign: Table I, runs.csv and Figures 2-5.")
    p.add_argument("--scenario", required=True,
                   help="scenario YAML, or a bundled name (reference, crossing, corridor)")
    p.add_argument("--runs", type=int, default=20, help="runs per policy (default 20)")
    p.add_argument("--seed", type=int, default=0, help="run i uses seed S+i (default 0)")
    p.add_argument("--policies", type=_policies, default=["penalty", "hierarchical"],
                   help="comma-separated: none, penalty, hierarchical, constrained")
    p.add_argument("--config", help="field config YAML (guidance settings)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--executor", choices=["process", "dask"], default="process")
    p.add_argument("--scheduler", help="dask.distributed scheduler address (with --executor dask)")
    p.add_argument("--horizon", type=int, help="override the horizon H")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--silence-at", type=_silence_at, default=[], metavar="START:STOP:STEP",
                   help="also repeat each run with the companion falling silent at each "
                        "instant START, START+STEP, ... STOP (s of sim time; silence.csv)")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    _add_common(p)
    return p


def run_campaign_cli(argv: Sequence[str]) -> int:
    args = campaign_parser().parse_args(argv)
    _logging(args.verbose)

    from sim_autopilot.runs.campaign import run_campaign
    from sim_autopilot.world.scenario import load_scenario

    if args.runs < 1 or args.workers < 1:
        raise ConfigError("--runs and --workers must be >= 1", key="arguments")
    if args.executor == "dask" and not args.scheduler:
        raise ConfigError("--executor dask needs --scheduler ADDRESS", key="--scheduler")
    if args.out.exists() and not args.out.is_dir():
        raise ConfigError("exists and is not a directory", source=str(args.out), key="--out")
    scenario = load_scenario(args.scenario)
    if args.silence_at and args.silence_at[-1] >= scenario.duration_s:
        raise ConfigError(f"instants must be before the scenario's end "
                          f"({scenario.duration_s:g} s)", key="--silence-at")
    config = None
    if args.config:
        from companion.config import load_config

        config = load_config(args.config, {}).guidance_config()
    if args.horizon is not None:
        from sim_autopilot.runs.inprocess import guidance_config_for

        base = config or guidance_config_for(scenario, args.policies[0])
        config = base.with_guidance(horizon=args.horizon)
    summary = run_campaign(
        scenario, args.policies, args.runs, args.seed, args.out, config=config,
        workers=args.workers, executor=args.executor, scheduler=args.scheduler,
        progress=sys.stderr.isatty(), plots=not args.no_plots, silence_at=args.silence_at,
    )
    for name, s in summary["policies"].items():
        log.info("%-12s error %.3f m  time %.4f s  entering danger %d/%d (p <= %.3g)  "
                 "no-fly %d/%d (p <= %.3g)  waypoints danger %d  no-fly %d", name,
                 s["mean_distance_error_m"], s["mean_decision_time_s"],
                 s["runs_entering_danger"], args.runs, s["p_enter_danger_upper95"],
                 s["runs_entering_nofly"], args.runs, s["p_enter_nofly_upper95"],
                 s["danger_waypoints_total"], s["nofly_waypoints_total"])
        if "silence" in s:
            q = s["silence"]
            log.info("%-12s silent: %d of %d runs enter danger, %d no-fly; min danger "
                     "clearance %.1f m", name, q["runs_entering_danger"], q["runs"],
                     q["runs_entering_nofly"], q["min_danger_clearance_m"])
    log.info("wrote %s", args.out)
    return 0


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``sim-autopilot --mavlink URL ...`` (docs/conventions.md, Command lines)."""
    parser.add_argument("--mavlink", default=DEFAULT_URL, metavar="URL",
                        help=f"link URL as pymavlink spells it (default {DEFAULT_URL})")
    parser.add_argument("--scenario", default="reference", metavar="FILE",
                        help="scenario YAML or bundled name (default: reference)")
    parser.add_argument("--seed", type=int, default=0, metavar="N")
    parser.add_argument("--lockstep", action="store_true",
                        help="hold simulated time for each decision (docs/mavlink.md)")
    parser.add_argument("--speedup", type=float, default=1.0, metavar="X",
                        help="real-time mode: simulated seconds per wall second")
    parser.add_argument("--summary", metavar="PATH", help="write the run summary JSON here")
    parser.add_argument("--signing-key", metavar="FILE",
                        help="MAVLink 2 signing key file (64 hex digits or a passphrase)")
    parser.add_argument("--require-signing", action="store_true",
                        help="reject unsigned or wrongly signed messages")
    parser.add_argument("--tlog", metavar="PATH", help="log all traffic as a MAVProxy .tlog")
    parser.add_argument("--system-id", type=int, default=1, metavar="ID")
    parser.add_argument("--decision-period", type=float, default=1.0, metavar="S")
    parser.add_argument("--decision-timeout", type=float, default=5.0, metavar="S",
                        help="lockstep: wall seconds to wait for a decision (default 5)")
    parser.add_argument("--wait-for-peer", action="store_true",
                        help="real time: start the clock only once a MAVLink peer is heard "
                             "(then --settle-time), as lockstep does")
    parser.add_argument("--connect-timeout", type=float, default=60.0, metavar="S",
                        help="lockstep / --wait-for-peer: wall seconds to wait for the "
                             "companion (default 60)")
    parser.add_argument("--settle-time", type=float, default=1.0, metavar="S",
                        help="lockstep / --wait-for-peer: wall seconds between first "
                             "contact and the start of the clock")
    parser.add_argument("--roll-time-constant", type=float, default=0.0, metavar="S",
                        help="first-order roll lag of the airframe (default 0 = none)")
    parser.add_argument("--fence", action="store_true",
                        help="serve the static obstacles as fence exclusion circles")
    parser.add_argument("--physics-rate", type=float, default=50.0, metavar="HZ")


def run_from_args(args: argparse.Namespace) -> int:
    """Run from parsed arguments; exit code 0 ok, 2 bad input, 1 runtime failure."""
    from companion.mavlink.signing import SigningConfig
    from sim_autopilot.runs.runner import RunOptions, run_sim
    from sim_autopilot.world.scenario import load_scenario

    try:
        scenario = load_scenario(args.scenario)
        signing = None
        if args.signing_key:
            signing = SigningConfig.from_key_file(args.signing_key, args.require_signing)
        elif args.require_signing:
            raise ConfigError("needs --signing-key", key="--require-signing")
        if not 1 <= args.system_id <= 255:
            raise ConfigError("must be 1..255", key="--system-id")
        if not (args.speedup > 0 and math.isfinite(args.speedup)):
            raise ConfigError("must be a positive number", key="--speedup")
        options = RunOptions(
            lockstep=args.lockstep, speedup=args.speedup, summary_path=args.summary,
            decision_period=args.decision_period, decision_timeout=args.decision_timeout,
            connect_timeout=args.connect_timeout, settle_time=args.settle_time,
            physics_rate_hz=args.physics_rate, roll_time_constant=args.roll_time_constant,
            fence=args.fence, wait_for_peer=args.wait_for_peer)
        coro = run_sim(scenario, args.seed, args.mavlink, options, signing=signing,
                       tlog_path=args.tlog, system_id=args.system_id)
    except ConfigError as exc:
        log.error("sim-autopilot: %s", exc)
        return 2
    try:
        summary = asyncio.run(coro)
    except ConfigError as exc:  # e.g. a bad --mavlink URL, found when opening
        log.error("sim-autopilot: %s", exc)
        return 2
    except (GuidanceError, OSError) as exc:
        log.error("sim-autopilot: %s", exc)
        return 1
    except KeyboardInterrupt:
        return 1
    log.info("sim-autopilot: done: %d decisions applied, %d missed",
             summary["decisions_applied"], summary["decisions_missed"])
    return 0


def run_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sim-autopilot",
        description="ArduPlane-like software autopilot over MAVLink "
                    "(`sim-autopilot campaign --help` for the Monte Carlo campaign).")
    add_run_arguments(p)
    _add_common(p)
    return p


def _logging(verbose: int) -> None:
    level = logging.WARNING - 10 * min(verbose + 1, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s")


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "campaign":
            return run_campaign_cli(argv[1:])
        args = run_parser().parse_args(argv)
        _logging(args.verbose)
        return run_from_args(args)
    except ConfigError as exc:
        print(f"sim-autopilot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except GuidanceError as exc:
        print(f"sim-autopilot: {exc}", file=sys.stderr)
        return 1
