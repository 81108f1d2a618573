"""Coverage of the campaign's 95 % interval for a paired mean, by simulation.

Draws ``--reps`` seeded samples of ``--n`` differences from distributions with a known
mean and counts how often the interval of :func:`sim_autopilot.runs.statistics.
paired_comparison` (bootstrap-t) holds that mean, beside the paired t interval's
coverage on the same samples. A coverage near 0.95 means the interval is honest at
that n; well below, it is too narrow. Prints one line per distribution.

    python benchmarks/interval_coverage.py [--n 20] [--reps 2000] [--resamples 1999]
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import numpy as np
from scipy import stats

from sim_autopilot.runs.statistics import paired_comparison

Draw = Callable[[np.random.Generator, int], np.ndarray]

#: name -> (draw n values, true mean, skewness)
DISTRIBUTIONS: dict[str, tuple[Draw, float, float]] = {
    "normal(1, 2)": (lambda r, n: r.normal(1.0, 2.0, n), 1.0, 0.0),
    "exponential(1)": (lambda r, n: r.exponential(1.0, n), 1.0, 2.0),
    "lognormal(0, 0.5)": (lambda r, n: r.lognormal(0.0, 0.5, n), math.exp(0.125), 1.75),
    "exp(1) - exp(3)": (lambda r, n: r.exponential(1.0, n) - r.exponential(3.0, n), -2.0,
                        -1.64),
    "lognormal(0, 1)": (lambda r, n: r.lognormal(0.0, 1.0, n), math.exp(0.5), 6.18),
}


def coverage(draw: Draw, mu: float, n: int, reps: int, resamples: int,
             seed: int) -> tuple[float, float]:
    """(bootstrap-t coverage, paired t coverage) of ``mu`` over ``reps`` samples."""
    rng = np.random.default_rng(seed)
    boot = tee = 0
    for i in range(reps):
        d = draw(rng, n)
        c = paired_comparison(d, np.zeros(n), seed=i, n_resamples=resamples)
        boot += c.ci_low <= mu <= c.ci_high
        ci = stats.ttest_1samp(d, 0.0).confidence_interval(0.95)
        tee += ci.low <= mu <= ci.high
    return boot / reps, tee / reps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--resamples", type=int, default=1999)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"n = {args.n}, {args.reps} samples, {args.resamples} resamples, seed {args.seed}")
    print(f"{'distribution':<20} {'skewness':>8} {'bootstrap-t':>12} {'paired t':>9}")
    for name, (draw, mu, skew) in DISTRIBUTIONS.items():
        boot, tee = coverage(draw, mu, args.n, args.reps, args.resamples, args.seed)
        print(f"{name:<20} {skew:>8.2f} {boot:>12.3f} {tee:>9.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
