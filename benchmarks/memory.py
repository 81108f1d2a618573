"""Where the companion's resident memory goes: RSS after each stage of its start, in a
fresh process per run (Linux /proc).

    python benchmarks/memory.py [--no-jit]

Stages: numpy and scipy; scipy.linalg and scipy.optimize (the companion's own use);
filterpy (its ``filterpy.stats`` imports ``scipy.stats``, which the companion does not
use);
pymavlink; numba; the companion's own modules; the first compiled kernel loaded from
numba's cache (numba's JIT runtime comes up with it); the rest of ``kernels.warm_up``.
``benchmarks/companion_cpu.py`` measures the running companion's peak RSS.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

from sim_autopilot.testing.processes import child_env

STAGES = r"""
import sys, time
def rss():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return float("nan")
rows = [("interpreter", rss())]
import numpy, scipy; rows.append(("numpy, scipy", rss()))
import scipy.linalg, scipy.optimize; rows.append(("scipy.linalg, scipy.optimize", rss()))
import filterpy.kalman; rows.append(("filterpy (scipy.stats)", rss()))
import pymavlink.mavutil; rows.append(("pymavlink", rss()))
from companion.maths import kernels
if kernels.AVAILABLE:
    import numba
rows.append(("numba" if kernels.AVAILABLE else "numba (disabled)", rss()))
import companion.service; rows.append(("companion modules", rss()))
if kernels.AVAILABLE:
    import numpy as np
    h, n = 2, 4
    ix = kernels.layout
    st = np.zeros(ix.STATE_SIZE)
    st[[ix.V0, ix.DT, ix.LO, ix.HI, ix.SCALE]] = (
        20.0, 1.0, 12.0, 30.0, 100.0)
    targets = np.zeros((h + 2, 2))
    centres, maps = ix.empty_zones(h)
    kernels.objective.objective(np.zeros(n), st, targets, centres, maps, np.empty(n), True)
    rows.append(("first kernel (JIT runtime)", rss()))
    kernels.warm_up()
    rows.append(("every kernel (warm_up)", rss()))
prev = 0.0
for name, mb in rows:
    print(f"| {name} | {mb:.0f} | {mb - prev:+.0f} |")
    prev = mb
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-jit", action="store_true", help="FISHER_GUIDANCE_NO_JIT=1")
    args = ap.parse_args()
    env = child_env()
    if args.no_jit:
        env["FISHER_GUIDANCE_NO_JIT"] = "1"
    # A first run compiles or loads the kernels into numba's cache; the second measures.
    for _ in range(2):
        res = subprocess.run([sys.executable, "-c", STAGES], env=env, capture_output=True,
                             text=True, timeout=600, cwd=os.getcwd())
        if res.returncode != 0:
            sys.stderr.write(res.stderr)
            return 1
    print("| stage | RSS (MB) | added (MB) |\n|---|---|---|")
    sys.stdout.write(res.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
