"""Mutation testing of the safety core: runs mutmut (configured in pyproject.toml,
``[tool.mutmut]``), then prints the kill ratio per module.

    python benchmarks/mutation.py            # run (incremental: mutmut keeps its results)
    python benchmarks/mutation.py --report   # only print the last run's ratios
    python benchmarks/mutation.py --survivors  # ... and list every mutant not killed

The ratio is killed / (mutants - equivalent): the mutants listed in ``EQUIVALENT``
(docs/testing.md, "Mutation testing", gives each reason) change no behaviour and are
left out; a mutant with no test reaching it counts as surviving. Exit status 1 when a
module is below ``--target`` (default 0.9).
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

#: Mutants that change no behaviour (the reason of each is in docs/testing.md).
EQUIVALENT: dict[str, str] = {}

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
    ap.add_argument("--max-children", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--target", type=float, default=0.9)
    args = ap.parse_args(argv)
    if not args.report:
        subprocess.run(["mutmut", "run", "--max-children", str(args.max_children)],
                       cwd=ROOT, check=False)
    status = results()
    if not status:
        print("no mutmut results: run without --report first", file=sys.stderr)
        return 2
    by_module: dict[str, Counter[str]] = defaultdict(Counter)
    for name, st in status.items():
        by_module[module_of(name)]["equivalent" if name in EQUIVALENT else st] += 1
    print(f"{'module':34} {'mutants':>7} {'equiv':>5} {'killed':>6} {'survived':>8} "
          f"{'untested':>8} {'other':>5} {'ratio':>6}")
    below = []
    total = Counter[str]()
    for mod in sorted(by_module):
        c = by_module[mod]
        total.update(c)
        below += [mod] if _line(mod, c) < args.target else []
    _line("all", total)
    if args.survivors:
        for name, st in sorted(status.items()):
            if st != "killed" and name not in EQUIVALENT:
                print(f"  {st:10} {name}")
    if below:
        print(f"below {args.target:.0%}: {', '.join(below)}")
    return 1 if below else 0


def _line(mod: str, c: Counter[str]) -> float:
    n = sum(c.values())
    counted = n - c["equivalent"]
    other = counted - c["killed"] - c["survived"] - c["no tests"]
    ratio = c["killed"] / counted if counted else 1.0
    print(f"{mod:34} {n:7d} {c['equivalent']:5d} {c['killed']:6d} {c['survived']:8d} "
          f"{c['no tests']:8d} {other:5d} {ratio:6.1%}")
    return ratio


if __name__ == "__main__":
    sys.exit(main())
