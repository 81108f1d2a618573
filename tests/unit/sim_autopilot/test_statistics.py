"""Paired comparisons (sim_autopilot.runs.statistics) against hand-computed cases."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from sim_autopilot.runs.statistics import (
    EXACT_MAX,
    PairedComparison,
    compare_policies,
    paired_comparison,
)


def diff(d: list[float], seed: int = 0) -> PairedComparison:
    """Compare ``d`` against zeros: the differences are ``d`` itself."""
    return paired_comparison(d, [0.0] * len(d), seed=seed)


# -- the Wilcoxon signed-rank p-value -------------------------------------------------

def test_all_positive_differences_give_the_exact_two_sided_p() -> None:
    # ranks 1..5 all positive: W- = 0; P(W- <= 0) = 1/32 under the null; two-sided 2/32
    c = diff([1.0, 2.0, 3.0, 4.0, 5.0])
    assert c.p_value == pytest.approx(2 / 32)


def test_one_negative_difference() -> None:
    # ranks 1..5, rank 2 negative: W- = 2; subsets of {1..5} summing to <= 2: {}, {1}, {2}
    c = diff([1.0, -2.0, 3.0, 4.0, 5.0])
    assert c.p_value == pytest.approx(2 * 3 / 32)


def test_zero_differences_are_dropped_before_ranking() -> None:
    # the zeros drop out; three positive differences remain: p = 2 / 2^3
    c = diff([0.0, 0.0, 1.0, 2.0, 3.0])
    assert c.n == 5
    assert c.p_value == pytest.approx(2 / 8)


def test_tied_counts_get_the_exact_p_not_the_normal_approximation() -> None:
    # 20 runs, 4 of them one waypoint more: four tied positive ranks, p = 2 / 2^4
    # (scipy's normal approximation would say 0.0455)
    c = diff([0.0, 0.0, 0.0, 0.0, 1.0] * 4)
    assert c.p_value == pytest.approx(2 / 16)
    assert c.mean_diff == pytest.approx(0.2)


def test_beyond_the_exact_limit_the_p_value_is_scipys() -> None:
    from scipy import stats

    d = [float(k) for k in range(1, EXACT_MAX + 3)]
    assert diff(d).p_value == pytest.approx(stats.wilcoxon(d).pvalue)
    # still the exact value here (no ties): 2 / 2^m
    assert diff(d).p_value == pytest.approx(2 / 2 ** len(d))


def test_symmetric_differences_give_p_one() -> None:
    c = diff([-1.0, 1.0] * 10)
    assert c.mean_diff == 0.0
    assert c.p_value == pytest.approx(1.0)


# -- the paired difference and its interval ------------------------------------------

def test_mean_difference_is_a_minus_b_paired() -> None:
    a = [3.0, 5.0, 4.0, 10.0]
    b = [1.0, 4.0, 4.5, 2.0]
    c = paired_comparison(a, b, a="x", b="y", metric="m")
    assert (c.a, c.b, c.metric, c.n) == ("x", "y", "m", 4)
    assert c.mean_diff == pytest.approx((2.0 + 1.0 - 0.5 + 8.0) / 4)
    assert c.ci_low <= c.mean_diff <= c.ci_high
    swapped = paired_comparison(b, a)
    assert swapped.mean_diff == pytest.approx(-c.mean_diff)
    assert swapped.p_value == pytest.approx(c.p_value)


def test_interval_of_a_fair_coin_mean() -> None:
    # d = +-1 ten times each: the bootstrap mean is (2K - 20) / 20, K ~ Binomial(20, 1/2),
    # whose 2.5 % and 97.5 % quantiles are K = 6 and 14: an interval of [-0.4, 0.4]
    c = diff([-1.0, 1.0] * 10)
    assert c.ci_low == pytest.approx(-0.4, abs=0.05)
    assert c.ci_high == pytest.approx(0.4, abs=0.05)


def test_two_values_percentile_interval() -> None:
    # d = (0, 1): resampled means 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4
    c = diff([0.0, 1.0])
    assert (c.ci_low, c.ci_high) == (0.0, 1.0)
    assert c.mean_diff == 0.5


def test_interval_matches_the_normal_one_for_a_large_sample() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(1.0, 2.0, 400)
    c = paired_comparison(x, np.zeros(400))
    half = 1.96 * float(np.std(x, ddof=1)) / math.sqrt(400)
    assert c.ci_low == pytest.approx(float(np.mean(x)) - half, abs=0.03)
    assert c.ci_high == pytest.approx(float(np.mean(x)) + half, abs=0.03)
    assert c.p_value < 1e-10


def test_the_interval_is_reproducible_and_depends_on_the_seed() -> None:
    d = [0.3, -0.1, 0.7, 0.2, 0.05, 0.4, -0.2, 0.9]
    assert diff(d, seed=5) == diff(d, seed=5)
    assert diff(d, seed=5).ci_low != diff(d, seed=6).ci_low
    assert diff(d, seed=-3) == diff(d, seed=-3)  # a negative campaign seed works too


# -- degenerate cases, as defined -----------------------------------------------------

def test_all_differences_zero_gives_zero_interval_and_p_one() -> None:
    c = paired_comparison([2.0, 3.0, 4.0], [2.0, 3.0, 4.0])
    assert (c.n, c.mean_diff, c.ci_low, c.ci_high, c.p_value) == (3, 0.0, 0.0, 0.0, 1.0)
    one = paired_comparison([7.0], [7.0])
    assert (one.n, one.mean_diff, one.ci_low, one.ci_high, one.p_value) == (1, 0.0, 0.0, 0.0, 1.0)


def test_constant_nonzero_difference_has_a_point_interval() -> None:
    c = diff([3.0, 3.0, 3.0])
    assert (c.mean_diff, c.ci_low, c.ci_high) == (3.0, 3.0, 3.0)
    assert c.p_value == pytest.approx(2 / 8)


def test_fewer_than_two_pairs_have_no_interval_and_no_p() -> None:
    one = diff([2.5])
    assert one.n == 1 and one.mean_diff == 2.5
    assert math.isnan(one.ci_low) and math.isnan(one.ci_high)
    assert math.isnan(one.p_value)
    none = paired_comparison([], [])
    assert none.n == 0
    assert all(math.isnan(v) for v in (none.mean_diff, none.ci_low, none.ci_high,
                                       none.p_value))


def test_non_finite_pairs_are_left_out() -> None:
    c = paired_comparison([1.0, math.nan, 3.0, math.inf, 5.0], [0.0, 0.0, 1.0, 0.0, math.nan])
    assert c.n == 2
    assert c.mean_diff == pytest.approx((1.0 + 2.0) / 2)


def test_unpaired_lengths_are_an_error() -> None:
    with pytest.raises(ValueError, match="unpaired"):
        paired_comparison([1.0, 2.0], [1.0])


# -- every pair of policies ------------------------------------------------------------

def test_compare_policies_pairs_by_run_in_policy_order() -> None:
    per_run: dict[str, list[dict[str, Any]]] = {
        "none": [{"run": 1, "err": 5.0, "n": 3}, {"run": 0, "err": 4.0, "n": 2}],
        "penalty": [{"run": 0, "err": 1.0, "n": 2}, {"run": 1, "err": 2.0, "n": None}],
        "constrained": [{"run": 0, "err": 1.5, "n": 0}, {"run": 1, "err": 1.0, "n": 0}],
    }
    out = compare_policies(per_run, ["err", "n"], seed=3)
    assert [(c.a, c.b, c.metric) for c in out] == [
        ("none", "penalty", "err"), ("none", "penalty", "n"),
        ("none", "constrained", "err"), ("none", "constrained", "n"),
        ("penalty", "constrained", "err"), ("penalty", "constrained", "n")]
    first = out[0]  # run 0: 4 - 1, run 1: 5 - 2
    assert (first.n, first.mean_diff) == (2, 3.0)
    assert out[1].n == 1  # penalty's run 1 has no value (null)
    assert out[5].n == 1 and out[5].mean_diff == 2.0
    assert out[2].mean_diff == pytest.approx(((4 - 1.5) + (5 - 1.0)) / 2)
