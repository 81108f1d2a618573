"""The fault matrix: each fault against the whole loop, one table.

    python benchmarks/fault_matrix.py [--scenario reference] [--seed N] [--speedup X]
                                      [--only NAME,...] [--duration S] [--markdown]

Runs the sim autopilot and the companion as processes on 127.0.0.1 with the UDP fault
proxy of ``sim_autopilot/testing/faultproxy.py`` between them, once per fault, and prints

    fault x outcome: completed, no-fly waypoints, mean distance error and its ratio
    to the clean run on the same clock, decisions missed, commands rejected, commands
    beyond the autopilot's limits

Rows on the real-time clock run at ``--speedup`` (default 5) with every wall-clock
time of the network and the companion divided by it, so they are 1x flights played
faster; their reference is the clean real-time run. Lockstep rows (radar silence,
clock restart: faults defined on the autopilot clock; the stranger's flood, run
without the proxy, the companion on ``udpin``: sim_autopilot/testing/stranger.py)
compare with the clean lockstep run. "decisions missed" is the sim's count in
lockstep and, in real time, the decision instants without a fresh setpoint applied.
"commands rejected" is the sum of the sim's ``commands_rejected`` (mostly
``attitude_stale``: re-sends overtaken on the link). "beyond limits" judges the wire:
every SET_ATTITUDE_TARGET and GUIDED_CHANGE_SPEED the companion sent (delivered or
not), decoded from the proxy's capture (the quaternion's roll, the airspeed), against
the sim autopilot's parameters (ROLL_LIMIT_DEG, AIRSPEED_MIN/MAX, STALL_PREVENTION's
bank cap: companion/testing/wire_limits.py); any is a failure of the row.
``--network-seeds N`` adds the network acceptance over N seeded fault runs and N/2 clean
ones (at least one), three at a time: their median distance errors, against the 2x
target (tests/system/test_faults.py runs 12 fault seeds and 4 clean runs).
What each fault does is described in docs/reliability.md. Takes about 5 minutes for the
whole matrix on two cores.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

from companion.mavlink import constants as mc
from companion.testing.wire_limits import PARAMS, AutopilotReport, judge_commands
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.testing import rig
from sim_autopilot.testing.faultproxy import TO_SERVER, Faults
from sim_autopilot.testing.kill_point import await_kill_point
from sim_autopilot.testing.network_median import network_acceptance
from sim_autopilot.testing.stranger import run_stranger

#: The network faults of the issue: 30 % loss, duplicates, reordering, 200 ms jitter
#: (as tests/system/test_faults.py).
NETWORK = Faults(loss=0.30, duplicate=0.10, reorder=0.10, jitter_s=0.200)
#: The issue's target: the median error with network faults at most twice the clean one.
NETWORK_TARGET = 2.0


@dataclass(frozen=True)
class Row:
    name: str
    what: str
    reference: str  # the clean row it is compared with
    run: Callable[[Path, argparse.Namespace], Awaitable[rig.Outcome]]


def _rt(args: argparse.Namespace) -> rig.Clock:
    return rig.Clock(lockstep=False, speedup=args.speedup)


def _lockstep() -> rig.Clock:
    return rig.Clock(lockstep=True, decision_timeout_s=2.0)


def _network(faults: Faults | None) -> Callable[[Path, argparse.Namespace],
                                                     Awaitable[rig.Outcome]]:
    async def run(d: Path, a: argparse.Namespace) -> rig.Outcome:
        return await rig.run_network(d, faults, duration_s=a.duration, seed=a.seed,
                                    scenario=a.scenario, proxy_seed=a.proxy_seed,
                                    clock=_rt(a))
    return run


async def _clean_lockstep(d: Path, a: argparse.Namespace) -> rig.Outcome:
    return await rig.run_network(d, None, duration_s=a.duration, seed=a.seed,
                                scenario=a.scenario, clock=_lockstep())


async def _link(d: Path, a: argparse.Namespace) -> rig.Outcome:
    return await rig.run_link_loss(d, at_s=15.0, blackout_s=8.0, clock=_rt(a),
                                  duration_s=a.duration, seed=a.seed, scenario=a.scenario)


async def _kill(d: Path, a: argparse.Namespace) -> rig.Outcome:
    return await rig.run_companion_kill(d, kill_at_s=15.0, dead_for_s=6.0, clock=_rt(a),
                                       duration_s=a.duration, seed=a.seed,
                                       scenario=a.scenario)


async def _radar(d: Path, a: argparse.Namespace) -> rig.Outcome:
    return await rig.run_radar_silence(d, start_s=15.0, end_s=35.0, duration_s=a.duration,
                                      seed=a.seed, scenario=a.scenario, clock=_lockstep())


async def _clock(d: Path, a: argparse.Namespace) -> rig.Outcome:
    return await rig.run_clock_restart(d, at_s=20.0, duration_s=a.duration, seed=a.seed,
                                      scenario=a.scenario, clock=_lockstep())


async def _stranger(d: Path, a: argparse.Namespace) -> rig.Outcome:
    return await run_stranger(d, clock=_lockstep(), duration_s=a.duration, seed=a.seed,
                              scenario=a.scenario, flood_seed=a.proxy_seed)


async def _kill_over_zone(d: Path, a: argparse.Namespace) -> rig.Outcome:
    """SIGKILL of a 260 s run once the UAV has passed the zone and the way back to the
    GUIDED entry point crosses the no-fly zone (the rule of tests/system/test_fallback.py,
    sim_autopilot/testing/kill_point.py); never restarted: the autopilot loiters on the
    companion's last fallback point (lockstep with a short timeout: the dead time passes
    quickly)."""
    clock = rig.Clock(lockstep=True, decision_timeout_s=0.25)
    t0 = time.monotonic()
    async with rig.Rig(d, scenario=a.scenario, duration_s=260.0, seed=a.seed,
                       clock=clock) as r:
        await r.start()
        await await_kill_point(r, latest_s=200.0)
        r.kill_companion()
        await r.companions[0].wait()
        summary = await r.wait_sim(timeout=260.0)
        return rig.Outcome("companion SIGKILL over the zone", clock, summary, True,
                           time.monotonic() - t0, rig=r)


RADAR_ONLY = frozenset({mc.MSG_ID_RADAR_TARGET_MEASUREMENT})
ROWS = [
    Row("clean-lockstep", "no fault (lockstep)", "clean-lockstep", _clean_lockstep),
    Row("clean", "no fault (real time)", "clean", _network(None)),
    Row("network", "30% loss + 10% dup + 10% reorder + 200 ms jitter", "clean",
        _network(NETWORK)),
    Row("loss", "30% loss", "clean", _network(Faults(loss=0.3))),
    Row("radar-loss", "30% loss of radar reports only", "clean",
        _network(Faults(loss=0.3, msg_ids=RADAR_ONLY))),
    Row("duplicate", "30% duplicated", "clean", _network(Faults(duplicate=0.3))),
    Row("reorder", "30% reordered", "clean", _network(Faults(reorder=0.3))),
    Row("jitter", "0-200 ms jitter", "clean", _network(Faults(jitter_s=0.2))),
    Row("link-lost", "autopilot link lost 8 s (both ways)", "clean", _link),
    Row("sigkill", "companion SIGKILL at 15 s, restarted 6 s later", "clean", _kill),
    Row("sigkill-fallback", "companion SIGKILL when the way back crosses the zone, not "
        "restarted", "clean-lockstep", _kill_over_zone),
    Row("radar-silent", "radar silent 15-35 s", "clean-lockstep", _radar),
    Row("clock-restart", "autopilot clock restarts near 0 at 20 s", "clean-lockstep",
        _clock),
    Row("stranger", "a stranger floods the companion's udpin port first (12 s)",
        "clean-lockstep", _stranger),
]


def wire_violations(out: rig.Outcome) -> list[str] | None:
    """The companion's commands on the wire beyond the sim autopilot's limits (None
    without a capture)."""
    r = out.rig
    if r is None:
        return None
    table = autopilot_params(r.scenario.autopilot_overrides())
    report = AutopilotReport.of({name: table.value(name) for name in PARAMS})
    assert report is not None
    sent = sorted([*r.messages(TO_SERVER, mc.MSG_ID_SET_ATTITUDE_TARGET, delivered=None),
                   *r.messages(TO_SERVER, mc.MSG_ID_COMMAND_INT, delivered=None)],
                  key=lambda tm: tm[0])
    return judge_commands(sent, report, r.scenario.uav.limits.speed_min)


def _fmt(v: float | int | None, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


async def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="reference",
                        help="bundled scenario name (default reference)")
    parser.add_argument("--seed", type=int, default=1, help="scenario seed (default 1)")
    parser.add_argument("--proxy-seed", type=int, default=0, help="fault RNG seed")
    parser.add_argument("--speedup", type=float, default=5.0,
                        help="real-time rows: simulated seconds per wall second (default 5)")
    parser.add_argument("--duration", type=float, default=None,
                        help="shorten the scenario to S simulated seconds")
    parser.add_argument("--only", default="", help="comma-separated row names ("
                        + ", ".join(r.name for r in ROWS) + "); their references run too")
    parser.add_argument("--network-seeds", type=int, default=0, metavar="N",
                        help="also the network acceptance: median over N seeded runs")
    parser.add_argument("--keep", metavar="DIR",
                        help="keep the runs' files (logs, summaries) in DIR")
    args = parser.parse_args(argv)
    if not (args.speedup > 0 and math.isfinite(args.speedup)):
        parser.error("--speedup must be a positive number")
    wanted = {n for n in args.only.split(",") if n}
    unknown = wanted - {r.name for r in ROWS}
    if unknown:
        parser.error(f"unknown rows: {', '.join(sorted(unknown))}")
    rows = [r for r in ROWS if not wanted or r.name in wanted
            or r.name in {x.reference for x in ROWS if x.name in wanted}]
    if args.keep:
        return await _matrix(args, rows, Path(args.keep))
    with tempfile.TemporaryDirectory(prefix="fault-matrix-") as tmp:
        return await _matrix(args, rows, Path(tmp))


async def _matrix(args: argparse.Namespace, rows: list[Row], root: Path) -> int:
    results: dict[str, rig.Outcome | None] = {}
    errors: dict[str, str] = {}
    t0 = time.monotonic()
    for row in rows:
        print(f"[{time.monotonic() - t0:6.1f} s] {row.name}: {row.what} ...",
              file=sys.stderr, flush=True)
        try:
            results[row.name] = await row.run(root / row.name, args)
        except (AssertionError, OSError, RuntimeError) as exc:
            results[row.name] = None
            errors[row.name] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    print(f"\nScenario {args.scenario}, seed {args.seed}, fault seed {args.proxy_seed}; "
          f"real time x{args.speedup:g}, lockstep timeout 2 s\n")
    head = ("| fault | clock | completed | no-fly waypoints | error (m) | error ratio to clean "
            "| decisions missed | commands rejected | beyond limits |")
    print(head)
    print("|" + "---|" * 9)
    failed = [n for n, o in results.items() if o is None]
    for row in rows:
        out = results.get(row.name)
        if out is None:
            print(f"| {row.what} | - | no ({errors.get(row.name, '?')}) | - | - | - | - | - "
                  "| - |")
            continue
        beyond = wire_violations(out)
        if beyond:
            failed.append(row.name)
            for v in beyond[:5]:
                print(f"{row.name}: {v}", file=sys.stderr)
        ref = results.get(row.reference)
        ratio = (out.error_m / ref.error_m if ref is not None and ref.error_m and
                 out.error_m is not None else None)
        steps = math.floor(out.summary["sim_time_s"] + 1e-9) if out.summary else 0
        clock = "lockstep" if out.clock.lockstep else f"real time x{out.clock.speedup:g}"
        print(f"| {row.what} | {clock} | {'yes' if out.completed else 'no'} "
              f"| {_fmt(out.nofly, 'd')} | {_fmt(out.error_m, '.3f')} | {_fmt(ratio, '.2f')} "
              f"| {_fmt(out.decisions_missed(steps), 'd')} | {_fmt(out.rejected, 'd')} "
              f"| {_fmt(None if beyond is None else len(beyond), 'd')} |")
    if args.network_seeds:
        failed += await _network_median(args, root)
    kept = f"; files in {root}" if args.keep else ""
    print(f"\n{len(rows)} runs in {time.monotonic() - t0:.0f} s{kept}")
    return 1 if failed else 0


async def _network_median(args: argparse.Namespace, root: Path) -> list[str]:
    """The network acceptance in full: ``--network-seeds`` fault runs (proxy seeds 1..N)
    and half as many clean runs, three at a time (sim_autopilot/testing/network_median.py);
    the median fault error against 2x the median clean error."""
    run = {"duration_s": args.duration, "seed": args.seed, "scenario": args.scenario,
           "clock": _rt(args)}
    acc = await network_acceptance(root / "median", NETWORK, range(1, args.network_seeds + 1),
                                   clean_runs=max(1, args.network_seeds // 2), **run)
    print(f"\nnetwork faults: {acc.describe()} (target {NETWORK_TARGET:g}x)")
    return ["network-median"] if acc.ratio > NETWORK_TARGET else []


if __name__ == "__main__":
    sys.exit(asyncio.run(main()))
