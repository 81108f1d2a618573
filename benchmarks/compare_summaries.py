"""Compare the per-run metrics of two campaign summaries (behaviour-neutral changes).

    python benchmarks/compare_summaries.py BEFORE/summary.json AFTER/summary.json

Every field of every policy's ``per_run`` entry is compared, run by run, except the
wall-clock timings (``*_time_s``), which no two runs share. The comparison is exact
unless ``--rtol`` is given. It prints one line per policy and exits 1 on any difference,
so a refactoring that should not change behaviour can be checked with two campaigns
of the same scenario, runs and seed.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any

log = logging.getLogger("compare_summaries")

#: Wall-clock measurements: they differ between any two runs of the same code.
TIMING_SUFFIX = "_time_s"


def _same(a: Any, b: Any, rtol: float) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        if not isinstance(a, int | float) or not isinstance(b, int | float):
            return False
        if math.isnan(a) and math.isnan(b):
            return True
        return a == b or math.isclose(a, b, rel_tol=rtol, abs_tol=0.0)
    return bool(a == b)


def compare(before: dict[str, Any], after: dict[str, Any], rtol: float = 0.0) -> list[str]:
    """The differences between two summaries' per-run metrics, one line each."""
    problems: list[str] = []
    for key in ("scenario", "runs", "seed", "horizon"):
        if before.get(key) != after.get(key):
            problems.append(f"{key}: {before.get(key)!r} != {after.get(key)!r}")
    pols_b, pols_a = before["policies"], after["policies"]
    if set(pols_b) != set(pols_a):
        problems.append(f"policies: {sorted(pols_b)} != {sorted(pols_a)}")
    for policy in sorted(set(pols_b) & set(pols_a)):
        runs_b, runs_a = pols_b[policy]["per_run"], pols_a[policy]["per_run"]
        if len(runs_b) != len(runs_a):
            problems.append(f"{policy}: {len(runs_b)} runs != {len(runs_a)}")
            continue
        for rb, ra in zip(runs_b, runs_a, strict=True):
            if set(rb) != set(ra):
                problems.append(f"{policy} run {rb.get('run')}: fields {sorted(set(rb) ^ set(ra))}")
            for field in sorted(set(rb) & set(ra)):
                if field.endswith(TIMING_SUFFIX):
                    continue
                if not _same(rb[field], ra[field], rtol):
                    problems.append(
                        f"{policy} run {rb.get('run')}: {field} {rb[field]!r} != {ra[field]!r}"
                    )
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument(
        "--rtol", type=float, default=0.0, help="relative tolerance (default exact)"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    before = json.loads(args.before.read_text())
    after = json.loads(args.after.read_text())
    problems = compare(before, after, args.rtol)
    for policy in sorted(after["policies"]):
        n = len(after["policies"][policy]["per_run"])
        bad = sum(1 for p in problems if p.startswith(f"{policy} "))
        log.info("%-13s %d runs, %d differing fields", policy, n, bad)
    for line in problems:
        log.info("DIFF %s", line)
    log.info("%s: %s", before.get("scenario"), "identical" if not problems else "DIFFERENT")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
