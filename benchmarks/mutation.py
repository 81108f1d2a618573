"""Mutation testing of the safety core: runs mutmut (configured in pyproject.toml,
``[tool.mutmut]``), then prints the kill ratio per module.

    python benchmarks/mutation.py            # run (incremental: mutmut keeps its results)
    python benchmarks/mutation.py --report   # only print the last run's ratios
    python benchmarks/mutation.py --survivors  # ... and list every mutant not killed
    python benchmarks/mutation.py --module companion.step  # run the mutants of one module

The ratio is caught / (mutants - equivalent), caught being killed by a test, rejected
by mypy (``type_check_command``: CI runs mypy, so such a change cannot be merged) or
timed out (a test hung on it: CI fails on the pytest timeout). The mutants listed in
``EQUIVALENT`` (docs/testing.md, "Mutation testing", gives each reason) change no
behaviour and are left out; a mutant with no test reaching it counts as surviving.
Exit status 1 when a module is below ``--target`` (default 0.9).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_W = "companion.vehicle.watch.xǁAutopilotWatchǁ__init____mutmut_"
_BEFORE_HEARTBEAT = ("an initial value before the first heartbeat: `up` is False until then "
                     "(no command, why_not() says 'no autopilot yet', check() is idle) and "
                     "the first on_heartbeat() overwrites it")
_OVERRUN_WORDS = "the wording of the overrun warning's explanation (the count is pinned)"
_PROMOTED = ("np.asarray without dtype=float: numeric input is promoted to float by the "
             "arithmetic that follows")
_RATIO = ("the grown axis ratio (a r + m) / (a + m) lies in (0, 1] for r in (0, 1] and a "
          "margin m > 0, so the clamp's other bounds never act")
#: Mutants that change no behaviour, each with its reason (docs/testing.md lists them).
EQUIVALENT: dict[str, str] = {
    **{f"{_W}{n}": _BEFORE_HEARTBEAT for n in (7, 9, 11, 12, 16, 20)},
    **{f"companion.vehicle.trigger.xǁDecisionTriggerǁoffer__mutmut_{n}": _OVERRUN_WORDS
       for n in (20, 21, 22)},
    "companion.vehicle.clock.xǁClockOrderǁjudge__mutmut_18":
        "a stamp equal to the restart sequence's last is returned as position_clock_back "
        "one line before, so the difference is never 0 there",
    "companion.mavlink.outbox.xǁOutboxǁcommand_long__mutmut_9":
        "[:8] instead of [:7]: only p[0]..p[6] are read",
    "companion.step.xǁDecisionStepǁ_level__mutmut_16":
        "the plan of the wings-level decision is never read (not logged, not a warm start)",
    "companion.loop.xǁDecisionLoopǁemit__mutmut_15":
        "the remembered fault is only compared with a fault text, never empty: '' and None "
        "both differ from it",
    "companion.vehicle.radar.xǁRadarCadenceǁdue__mutmut_11":
        "stamps are kept strictly increasing (seen()), so the period is at least 1 us",
    "companion.vehicle.radar.xǁRadarQueueǁawait_due__mutmut_9":
        "a fallback period of 1.001 T shifts the expected stamp by 1 ms, well within the "
        "tenth of a period due() allows",
    "companion.vehicle.radar.xǁRadarQueueǁawait_due__mutmut_18":
        "due() returns None before the first stamp, so `newest` is never None when a "
        "wait starts",
    "companion.vehicle.radar.xǁRadarQueueǁawait_due__mutmut_24":
        "`left < 0` for `left <= 0`: a wall-clock difference of exactly 0.0",
    "companion.vehicle.history.xǁStateHistoryǁbetween__mutmut_5":
        "`<` for `<=` differs only at a state's own stamp, and RadarQueue.take calls "
        "between() only for a measurement more than MAX_STATE_GAP_S after a state",
    "companion.step.xǁDecisionStepǁreset__mutmut_1":
        "'' for None as the last fused stamp: no integer stamp equals either",
    **{f"companion.zones.x_in_collision_cone__mutmut_{n}": _PROMOTED for n in (4, 6, 16, 18)},
    **{f"companion.zones.x_signed_distance__mutmut_{n}": _PROMOTED for n in (13, 15)},
    **{f"companion.zones.base.xǁZoneShapeǁdistance_and_gradient__mutmut_{n}":
       "gx * gn for gx / gn: the only shape on the base method, the polygon, returns "
       "gn = 1 (its distance is Euclidean); the ellipse (and circle) overrides it"
       for n in (6, 7)},
    "companion.zones.ellipse.xǁEllipseǁlevel_and_gradient__mutmut_8":
        "axis=+1 for axis=-1 on the (N, 2) points the [:, None] below requires",
    **{f"companion.zones.ellipse.xǁEllipseǁgrown__mutmut_{n}": _RATIO for n in (23, 25, 26, 27)},
}

CAUGHT = ("killed", "caught by type check", "timeout")
_LINE = re.compile(r"^\s*(?P<name>\S+__mutmut_\d+): (?P<status>.+?)\s*$")


def module_of(mutant: str) -> str:
    """``companion.step.xǁDecisionStepǁfuse__mutmut_3`` -> ``companion.step``."""
    head = mutant.split("__mutmut_")[0]
    parts = head.split(".")
    while parts and (parts[-1].startswith("xǁ") or parts[-1].startswith("x_")):
        parts.pop()
    return ".".join(parts)


def results() -> dict[str, str]:
    out = subprocess.run(["mutmut", "results", "--all", "true"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout
    found = {}
    for line in out.splitlines():
        m = _LINE.match(line)
        if m:
            found[m["name"]] = m["status"]
    return found


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--report", action="store_true", help="do not run, only report")
    ap.add_argument("--survivors", action="store_true", help="list the mutants not killed")
    ap.add_argument("--module", action="append", default=[],
                    help="run only this module's mutants (repeatable), e.g. companion.step")
    ap.add_argument("--max-children", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--target", type=float, default=0.9)
    args = ap.parse_args(argv)
    if not args.report:
        # mutmut matches names with fnmatch: "companion.step.*" is one module's mutants.
        patterns = [f"{mod}.*" for mod in args.module]
        subprocess.run(["mutmut", "run", "--max-children", str(args.max_children), *patterns],
                       cwd=ROOT, check=False)
    status = results()
    if not status:
        print("no mutmut results: run without --report first", file=sys.stderr)
        return 2
    by_module: dict[str, Counter[str]] = defaultdict(Counter)
    for name, st in status.items():
        by_module[module_of(name)]["equivalent" if name in EQUIVALENT else st] += 1
    print(f"{'module':34} {'mutants':>7} {'equiv':>5} {'killed':>6} {'mypy':>5} "
          f"{'timeout':>7} {'survived':>8} {'untested':>8} {'other':>5} {'ratio':>6}")
    below = []
    total = Counter[str]()
    for mod in sorted(by_module):
        c = by_module[mod]
        total.update(c)
        below += [mod] if _line(mod, c) < args.target else []
    _line("all", total)
    if args.survivors:
        for name, st in sorted(status.items()):
            if st not in CAUGHT and name not in EQUIVALENT:
                print(f"  {st:10} {name}")
    if below:
        print(f"below {args.target:.0%}: {', '.join(below)}")
    return 1 if below else 0


def _line(mod: str, c: Counter[str]) -> float:
    n = sum(c.values())
    counted = n - c["equivalent"]
    typed, hung = c["caught by type check"], c["timeout"]
    other = counted - c["killed"] - typed - hung - c["survived"] - c["no tests"]
    ratio = (c["killed"] + typed + hung) / counted if counted else 1.0
    print(f"{mod:34} {n:7d} {c['equivalent']:5d} {c['killed']:6d} {typed:5d} {hung:7d} "
          f"{c['survived']:8d} {c['no tests']:8d} {other:5d} {ratio:6.1%}")
    return ratio


if __name__ == "__main__":
    sys.exit(main())
