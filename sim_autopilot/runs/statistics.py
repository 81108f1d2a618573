"""Paired comparisons of two policies over the runs of one campaign, their Holm
adjustment, and the incursion probability's Clopper-Pearson bound.

Run ``i`` of every policy is flown from the same seed (common random numbers), so two
policies are compared run by run: the differences ``d_i = a_i - b_i`` of one metric
are what is summarised, never the two means apart.

:func:`paired_comparison` gives, for the finite pairs (a run whose metric is NaN or
infinite for either policy, e.g. no estimate or no obstacle, is left out and not
counted in ``n``), one claim about the **mean** difference, tested and bounded alike:

* ``mean_diff``: the mean ``m`` of ``d``, with ``se = s / sqrt(n)`` (``s`` the sample
  standard deviation);
* a studentized (bootstrap-t) test of "the mean difference is 0": ``B`` resamples of
  whole runs (the pairing is kept), each giving ``t* = (m* - m) / se*``, against the
  observed ``t = m / se``. Two-sided ``p_value = min(1, 2 min(#{t* >= t} + 1,
  #{t* <= t} + 1) / (B + 1))``;
* ``ci_low``, ``ci_high``: the 95 % bootstrap-t interval ``[m - se t*_hi, m - se
  t*_lo]``, ``t*_lo`` the ``k``-th smallest and ``t*_hi`` the ``k``-th largest ``t*``
  with ``k = floor(0.025 (B + 1))``: the values ``mu`` the same test does not reject,
  so the interval excludes 0 exactly when ``p_value <= 0.05``. Studentizing makes it
  second-order accurate where the paired t and the percentile bootstrap are not: at
  n = 20 it covers 0.95 on normal and exponential differences, the t interval 0.93 on
  exponential ones (docs/results.md, "How to read the numbers");
* ``p_holm``: ``p_value`` Holm-adjusted over the family it is reported in
  (:func:`compare_policies`: all of a campaign's comparisons; :func:`holm` by hand);
  a lone :func:`paired_comparison` is a family of one.

A resample without spread (all its differences equal) has ``se* = 0``: its ``t*`` is
``+inf`` or ``-inf`` by the sign of ``m* - m`` (0 when ``m* = m``). When more than
2.5 % of the resamples are such (three or fewer runs differ from the rest), one end of
the interval is unbounded (infinite, written as null): the mean of so few distinct
runs cannot be bounded by resampling them, and a count of runs with an event is read
from its Clopper-Pearson bound (:func:`clopper_pearson_upper`) instead.

Degenerate cases, defined here rather than left to NaN:

* every difference is 0 (the two policies flew the metric identically): mean 0,
  interval [0, 0], p = 1 (nothing tells them apart);
* all differences equal to one non-zero ``c`` (n >= 2): interval [c, c] and the
  smallest p the test gives, ``2 / (B + 1)`` (``t`` is infinite, every ``t*`` is 0);
* ``n < 2`` otherwise: no interval and no p-value (NaN, written as null);
  ``n = 0``: also no mean.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

__all__ = ["CONFIDENCE", "N_RESAMPLES", "PairedComparison", "clopper_pearson_upper",
           "compare_policies", "holm", "paired_comparison"]

CONFIDENCE = 0.95
N_RESAMPLES = 9999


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
    p_holm: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def clopper_pearson_upper(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """The one-sided Clopper-Pearson upper bound on a per-run probability from ``k``
    runs with the event out of ``n``: the ``p`` with ``P(X <= k | n, p) = 1 -
    confidence``, i.e. the ``confidence`` quantile of Beta(k + 1, n - k); 1 when
    ``k = n``, NaN without runs. 0 of 20 gives 0.139 (``1 - 0.05^(1/20)``), 0 of 300
    0.00994."""
    if n <= 0:
        return math.nan
    if not 0 <= k <= n:
        raise ValueError(f"{k} events in {n} runs")
    if k == n:
        return 1.0
    return float(stats.beta.ppf(confidence, k + 1, n - k))


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of a family of p-values, in their order: with the
    ``m`` finite ones sorted ``p_(1) <= ... <= p_(m)``, ``p_holm_(i) = max_{j <= i}
    min(1, (m - j + 1) p_(j))``. A NaN (no test) stays NaN and is not counted in ``m``.
    Rejecting where ``p_holm <= alpha`` keeps the family-wise error at ``alpha``."""
    out = [math.nan] * len(p_values)
    finite = sorted((p, i) for i, p in enumerate(p_values) if math.isfinite(p))
    m = len(finite)
    running = 0.0
    for j, (p, i) in enumerate(finite):
        running = max(running, min(1.0, (m - j) * p))
        out[i] = running
    return out


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed % 2**63)  # a negative campaign seed too


def _bootstrap_t(d: np.ndarray, seed: int, confidence: float,
                 n_resamples: int) -> tuple[float, float, float]:
    """(ci_low, ci_high, p_value) of the bootstrap-t test of mean 0 (module docstring)."""
    n = d.size
    m = float(np.mean(d))
    se = float(np.std(d, ddof=1)) / math.sqrt(n)
    idx = _rng(seed).integers(0, n, size=(n_resamples, n))
    res = d[idx]
    m_star = res.mean(axis=1)
    se_star = res.std(axis=1, ddof=1) / math.sqrt(n)
    num = m_star - m
    spread = se_star > 0.0
    with np.errstate(invalid="ignore"):  # 0 * inf where m* = m without spread: t* = 0
        jump = np.where(num == 0.0, 0.0, np.sign(num) * np.inf)
    t_star = np.where(spread, num / np.where(spread, se_star, 1.0), jump)
    t_obs = m / se
    ge = int(np.count_nonzero(t_star >= t_obs))
    le = int(np.count_nonzero(t_star <= t_obs))
    p = min(1.0, 2.0 * (min(ge, le) + 1) / (n_resamples + 1))
    # (le + 1) / (B + 1) <= alpha / 2 rejects; the tolerance keeps 0.025 * 1000 at 25
    k = max(1, math.floor((1.0 - confidence) / 2.0 * (n_resamples + 1) + 1e-9))
    t_sorted = np.sort(t_star)
    t_lo, t_hi = float(t_sorted[k - 1]), float(t_sorted[n_resamples - k])
    return m - se * t_hi, m - se * t_lo, p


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
        return PairedComparison(a, b, metric, 0, nan, nan, nan, nan, nan)
    mean = float(np.mean(d))
    if not np.any(d):
        return PairedComparison(a, b, metric, n, 0.0, 0.0, 0.0, 1.0, 1.0)
    if n < 2:
        return PairedComparison(a, b, metric, n, mean, nan, nan, nan, nan)
    if np.all(d == d[0]):
        c = float(d[0])
        p = 2.0 / (n_resamples + 1)
        return PairedComparison(a, b, metric, n, c, c, c, p, p)
    low, high, p = _bootstrap_t(d, seed, confidence, n_resamples)
    return PairedComparison(a, b, metric, n, mean, low, high, p, p)


def compare_policies(
    per_run: Mapping[str, Sequence[Mapping[str, Any]]],
    metrics: Sequence[str],
    *,
    seed: int = 0,
) -> list[PairedComparison]:
    """Every pair (a, b) of ``per_run``'s policies, in their order (a before b), on
    each of ``metrics``, with ``p_holm`` adjusted over all of them (one family);
    ``per_run[policy]`` lists the runs' metric dicts, each with its ``run`` number,
    and runs are paired by that number."""
    out: list[PairedComparison] = []
    for pa, pb in itertools.combinations(per_run, 2):
        ra = {int(r["run"]): r for r in per_run[pa]}
        rb = {int(r["run"]): r for r in per_run[pb]}
        runs = sorted(ra.keys() & rb.keys())
        for metric in metrics:
            out.append(paired_comparison(
                [_value(ra[i][metric]) for i in runs], [_value(rb[i][metric]) for i in runs],
                a=pa, b=pb, metric=metric, seed=seed))
    adjusted = holm([c.p_value for c in out])
    return [replace(c, p_holm=p) for c, p in zip(out, adjusted, strict=True)]


def _value(v: Any) -> float:
    return math.nan if v is None else float(v)
