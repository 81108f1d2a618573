"""Paired comparisons of two policies over the runs of one campaign.

Run ``i`` of every policy is flown from the same seed (common random numbers), so two
policies are compared run by run: the differences ``d_i = a_i - b_i`` of one metric
are what is summarised, never the two means apart.

:func:`paired_comparison` gives, for the finite pairs (a run whose metric is NaN or
infinite for either policy, e.g. no estimate or no obstacle, is left out and not
counted in ``n``):

* ``mean_diff``: the mean of ``d``;
* ``ci_low``, ``ci_high``: a 95 % bootstrap confidence interval of that mean,
  :func:`scipy.stats.bootstrap` on the differences alone (resampling whole runs keeps
  the pairing), bias-corrected and accelerated (BCa), with the percentile interval
  instead when BCa cannot be computed (it needs a non-degenerate jackknife), and a
  seeded generator, so the same campaign gives the same interval;
* ``p_value``: the two-sided Wilcoxon signed-rank test of ``d`` against 0
  (:func:`scipy.stats.wilcoxon`), zero differences dropped (``zero_method="wilcox"``).
  With ``m`` non-zero differences, ``m <= 13`` gets the exact null distribution over
  all ``2^m`` sign flips even with ties (waypoint counts tie a lot, and scipy's normal
  approximation is far off at such ``m``: four equal positive differences give
  p = 0.0455 instead of the exact 2/16); larger ``m`` gets scipy's default (exact
  without ties, the tie-corrected normal approximation with them).

Degenerate cases, defined here rather than left to scipy's warnings:

* every difference is 0 (the two policies flew the metric identically): mean 0,
  interval [0, 0], p = 1 (nothing tells them apart);
* all differences equal to one non-zero ``c`` (n >= 2): interval [c, c] (every
  resample has mean c), the Wilcoxon p-value as usual;
* ``n < 2`` otherwise: no interval and no p-value (NaN, written as null);
  ``n = 0``: also no mean.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

__all__ = ["CONFIDENCE", "EXACT_MAX", "N_RESAMPLES", "PairedComparison", "compare_policies",
           "paired_comparison"]

CONFIDENCE = 0.95
N_RESAMPLES = 9999
#: Up to this many non-zero differences the signed-rank p-value is exact (2^13 flips).
EXACT_MAX = 13


@dataclass(frozen=True, slots=True)
class PairedComparison:
    """``a`` minus ``b`` on ``metric`` over ``n`` paired runs (see the module docstring)."""

    a: str
    b: str
    metric: str
    n: int
    mean_diff: float
    ci_low: float
    ci_high: float
    p_value: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed % 2**63)  # a negative campaign seed too


def _bootstrap_ci(d: np.ndarray, seed: int, confidence: float,
                  n_resamples: int) -> tuple[float, float]:
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa's degenerate-jackknife warning
            res = stats.bootstrap((d,), np.mean, confidence_level=confidence,
                                  n_resamples=n_resamples, method=method, rng=_rng(seed))
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(low) and math.isfinite(high):
            return low, high
    return math.nan, math.nan


def _wilcoxon_p(d: np.ndarray) -> float:
    nonzero = d[d != 0.0]
    if nonzero.size < 2:  # one sign to flip: both assignments are as extreme
        return 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if nonzero.size <= EXACT_MAX:  # enumerates every sign flip: exact, no randomness
            exact = stats.PermutationMethod(n_resamples=2**nonzero.size)
            return float(stats.wilcoxon(nonzero, method=exact).pvalue)
        return float(stats.wilcoxon(d).pvalue)


def paired_comparison(
    a_values: ArrayLike,
    b_values: ArrayLike,
    *,
    a: str = "a",
    b: str = "b",
    metric: str = "",
    seed: int = 0,
    confidence: float = CONFIDENCE,
    n_resamples: int = N_RESAMPLES,
) -> PairedComparison:
    """Compare ``a_values[i]`` with ``b_values[i]`` (run ``i`` of each policy)."""
    x = np.asarray(a_values, dtype=float).ravel()
    y = np.asarray(b_values, dtype=float).ravel()
    if x.size != y.size:
        raise ValueError(f"unpaired: {x.size} values of {a!r}, {y.size} of {b!r}")
    keep = np.isfinite(x) & np.isfinite(y)
    d = x[keep] - y[keep]
    n = int(d.size)
    nan = math.nan
    if n == 0:
        return PairedComparison(a, b, metric, 0, nan, nan, nan, nan)
    mean = float(np.mean(d))
    if not np.any(d):
        return PairedComparison(a, b, metric, n, 0.0, 0.0, 0.0, 1.0)
    if n < 2:
        return PairedComparison(a, b, metric, n, mean, nan, nan, nan)
    if np.all(d == d[0]):
        low = high = float(d[0])
    else:
        low, high = _bootstrap_ci(d, seed, confidence, n_resamples)
    return PairedComparison(a, b, metric, n, mean, low, high, _wilcoxon_p(d))


def compare_policies(
    per_run: Mapping[str, Sequence[Mapping[str, Any]]],
    metrics: Sequence[str],
    *,
    seed: int = 0,
) -> list[PairedComparison]:
    """Every pair (a, b) of ``per_run``'s policies, in their order (a before b), on
    each of ``metrics``; ``per_run[policy]`` lists the runs' metric dicts, each with
    its ``run`` number, and runs are paired by that number."""
    out: list[PairedComparison] = []
    for pa, pb in itertools.combinations(per_run, 2):
        ra = {int(r["run"]): r for r in per_run[pa]}
        rb = {int(r["run"]): r for r in per_run[pb]}
        runs = sorted(ra.keys() & rb.keys())
        for metric in metrics:
            out.append(paired_comparison(
                [_value(ra[i][metric]) for i in runs], [_value(rb[i][metric]) for i in runs],
                a=pa, b=pb, metric=metric, seed=seed))
    return out


def _value(v: Any) -> float:
    return math.nan if v is None else float(v)
