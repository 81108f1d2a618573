"""Paired comparisons, Holm and Clopper-Pearson (sim_autopilot.runs.statistics) against
hand-computed cases and, for the interval's coverage, simulation on known distributions."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from scipy import stats

from sim_autopilot.runs.statistics import (
    N_RESAMPLES,
    PairedComparison,
    clopper_pearson_upper,
    compare_policies,
    holm,
    paired_comparison,
)


def diff(d: list[float] | np.ndarray, seed: int = 0, n_resamples: int = N_RESAMPLES,
         ) -> PairedComparison:
    """Compare ``d`` against zeros: the differences are ``d`` itself."""
    return paired_comparison(d, np.zeros(len(d)), seed=seed, n_resamples=n_resamples)


# -- Clopper-Pearson ------------------------------------------------------------------

def test_zero_events_bound_the_probability_as_documented() -> None:
    # k = 0: P(X = 0) = (1 - p)^n = 0.05, so p = 1 - 0.05^(1/n)
    assert clopper_pearson_upper(0, 20) == pytest.approx(1 - 0.05 ** (1 / 20))
    assert clopper_pearson_upper(0, 20) == pytest.approx(0.139, abs=5e-4)
    assert clopper_pearson_upper(0, 300) == pytest.approx(0.00994, abs=5e-6)


@pytest.mark.parametrize(("k", "n"), [(1, 20), (3, 20), (10, 20), (7, 300)])
def test_the_bound_is_where_k_or_fewer_events_become_5_percent_likely(k: int, n: int) -> None:
    p = clopper_pearson_upper(k, n)
    assert stats.binom.cdf(k, n, p) == pytest.approx(0.05, abs=1e-9)
    assert k / n < p < 1.0


def test_bound_edges() -> None:
    assert clopper_pearson_upper(20, 20) == 1.0
    assert math.isnan(clopper_pearson_upper(0, 0))
    with pytest.raises(ValueError, match="events"):
        clopper_pearson_upper(21, 20)


# -- Holm -----------------------------------------------------------------------------

def test_holm_matches_a_hand_computed_example() -> None:
    # sorted: 0.005 x 4 = 0.02; 0.01 x 3 = 0.03; 0.03 x 2 = 0.06; 0.04 x 1 = 0.04,
    # raised to 0.06 (step-down: never below an earlier adjusted value); NaN is no test
    p = [0.01, 0.04, 0.03, 0.005, math.nan, 0.5]
    # with 0.5 in the family m = 5: 0.005 x 5, 0.01 x 4, 0.03 x 3, 0.04 x 2, 0.5 x 1
    got = holm(p)
    assert got[:4] == pytest.approx([0.04, 0.09, 0.09, 0.025])
    assert math.isnan(got[4])
    assert got[5] == pytest.approx(0.5)
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.6, 0.9]) == [1.0, 1.0]  # capped at 1
    assert holm([]) == []


# -- the bootstrap-t test and interval ------------------------------------------------

COVERAGE_REPS = 2000
COVERAGE_RESAMPLES = 1999  # fewer than a campaign's, to keep the simulation short
DISTRIBUTIONS: dict[str, tuple[Callable[[np.random.Generator], np.ndarray], float]] = {
    "normal": (lambda r: r.normal(1.0, 2.0, 20), 1.0),
    "exponential": (lambda r: r.exponential(1.0, 20), 1.0),
    "lognormal": (lambda r: r.lognormal(0.0, 0.5, 20), math.exp(0.125)),
}


@pytest.mark.parametrize("name", list(DISTRIBUTIONS))
def test_the_interval_covers_the_true_mean_95_percent_of_the_time(name: str) -> None:
    """n = 20 differences, 2000 seeded samples: the standard error of a coverage near
    0.95 is 0.005, so 0.93-0.97 is four of them either side."""
    draw, mu = DISTRIBUTIONS[name]
    rng = np.random.default_rng(2024)
    hits = 0
    for i in range(COVERAGE_REPS):
        c = diff(draw(rng), seed=i, n_resamples=COVERAGE_RESAMPLES)
        hits += c.ci_low <= mu <= c.ci_high
    assert 0.93 <= hits / COVERAGE_REPS <= 0.97


def test_the_interval_excludes_zero_exactly_when_p_is_at_most_5_percent() -> None:
    """One hypothesis: the interval is the set of means the test does not reject."""
    rng = np.random.default_rng(5)
    seen = set()
    for i in range(300):
        d = rng.exponential(1.0, 12) - rng.uniform(0.2, 1.6)  # skewed, means near 0
        c = diff(d, seed=i, n_resamples=999)
        excluded = c.ci_low > 0.0 or c.ci_high < 0.0
        assert excluded == (c.p_value <= 0.05), (i, c)
        seen.add(excluded)
    assert seen == {True, False}


def test_mean_difference_is_a_minus_b_paired_and_antisymmetric() -> None:
    a = [3.0, 5.0, 4.0, 10.0, 6.0, 2.0]
    b = [1.0, 4.0, 4.5, 2.0, 5.0, 2.5]
    c = paired_comparison(a, b, a="x", b="y", metric="m")
    assert (c.a, c.b, c.metric, c.n) == ("x", "y", "m", 6)
    assert c.mean_diff == pytest.approx((2.0 + 1.0 - 0.5 + 8.0 + 1.0 - 0.5) / 6)
    assert c.ci_low <= c.mean_diff <= c.ci_high
    assert c.p_holm == c.p_value  # a lone comparison is a family of one
    swapped = paired_comparison(b, a)
    assert swapped.mean_diff == pytest.approx(-c.mean_diff)
    assert (swapped.ci_low, swapped.ci_high) == pytest.approx((-c.ci_high, -c.ci_low))
    assert swapped.p_value == pytest.approx(c.p_value)


def test_interval_and_p_match_the_paired_t_for_a_large_normal_sample() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(0.15, 1.0, 400)
    c = paired_comparison(x, np.zeros(400))
    t = stats.ttest_1samp(x, 0.0)
    ci = t.confidence_interval(0.95)
    assert c.ci_low == pytest.approx(ci.low, abs=0.01)
    assert c.ci_high == pytest.approx(ci.high, abs=0.01)
    assert c.p_value == pytest.approx(t.pvalue, abs=0.02)  # resampling error 0.007


def test_symmetric_differences_give_a_symmetric_interval_and_a_large_p() -> None:
    c = diff([-1.0, 1.0] * 10)
    assert c.mean_diff == 0.0
    assert c.p_value > 0.9
    assert c.ci_low == pytest.approx(-c.ci_high, rel=0.1)
    # about the t interval's half-width, 2.09 * 1.026 / sqrt(20) = 0.48
    assert c.ci_high == pytest.approx(0.48, abs=0.06)


def test_the_interval_is_reproducible_and_depends_on_the_seed() -> None:
    d = [0.3, -0.1, 0.7, 0.2, 0.05, 0.4, -0.2, 0.9]
    assert diff(d, seed=5) == diff(d, seed=5)
    assert diff(d, seed=5) != diff(d, seed=6)
    assert diff(d, seed=-3) == diff(d, seed=-3)  # a negative campaign seed works too


# -- degenerate cases, as defined -----------------------------------------------------

def test_all_differences_zero_gives_zero_interval_and_p_one() -> None:
    c = paired_comparison([2.0, 3.0, 4.0], [2.0, 3.0, 4.0])
    assert (c.n, c.mean_diff, c.ci_low, c.ci_high, c.p_value, c.p_holm) == (
        3, 0.0, 0.0, 0.0, 1.0, 1.0)
    one = paired_comparison([7.0], [7.0])
    assert (one.n, one.mean_diff, one.ci_low, one.ci_high, one.p_value) == (1, 0.0, 0.0, 0.0, 1.0)


def test_constant_nonzero_difference_has_a_point_interval_and_the_smallest_p() -> None:
    c = diff([3.0, 3.0, 3.0])
    assert (c.mean_diff, c.ci_low, c.ci_high) == (3.0, 3.0, 3.0)
    assert c.p_value == pytest.approx(2 / (N_RESAMPLES + 1))


def test_one_differing_run_in_twenty_leaves_the_upper_end_unbounded() -> None:
    # 36 % of the resamples miss the one run (0.95^20) and have no spread: t* = -inf
    c = diff([0.0] * 19 + [1.0])
    assert c.mean_diff == pytest.approx(0.05)
    assert c.ci_high == math.inf
    assert -0.05 < c.ci_low < 0.05
    assert 0.05 < c.p_value < 1.0 and math.isfinite(c.p_value)


def test_fewer_than_two_pairs_have_no_interval_and_no_p() -> None:
    one = diff([2.5])
    assert one.n == 1 and one.mean_diff == 2.5
    assert all(math.isnan(v) for v in (one.ci_low, one.ci_high, one.p_value, one.p_holm))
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

def test_compare_policies_pairs_by_run_in_policy_order_with_holm_over_all() -> None:
    per_run: dict[str, list[dict[str, Any]]] = {
        "none": [{"run": 1, "err": 5.0, "n": 3}, {"run": 0, "err": 4.0, "n": 2},
                 {"run": 2, "err": 4.5, "n": 1}],
        "penalty": [{"run": 0, "err": 1.0, "n": 2}, {"run": 1, "err": 2.0, "n": None},
                    {"run": 2, "err": 1.2, "n": 1}],
        "constrained": [{"run": 0, "err": 1.5, "n": 0}, {"run": 1, "err": 1.0, "n": 0},
                        {"run": 2, "err": 1.1, "n": 0}],
    }
    out = compare_policies(per_run, ["err", "n"], seed=3)
    assert [(c.a, c.b, c.metric) for c in out] == [
        ("none", "penalty", "err"), ("none", "penalty", "n"),
        ("none", "constrained", "err"), ("none", "constrained", "n"),
        ("penalty", "constrained", "err"), ("penalty", "constrained", "n")]
    first = out[0]  # run 0: 4 - 1, run 1: 5 - 2, run 2: 4.5 - 1.2
    assert (first.n, first.mean_diff) == (3, pytest.approx(3.1))
    assert out[1].n == 2  # penalty's run 1 has no value (null)
    assert out[1].mean_diff == 0.0 and out[1].p_value == 1.0
    assert out[2].mean_diff == pytest.approx(((4 - 1.5) + (5 - 1.0) + (4.5 - 1.1)) / 3)
    assert [c.p_holm for c in out] == holm([c.p_value for c in out])
    assert any(c.p_holm > c.p_value for c in out)
