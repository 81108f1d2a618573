"""The starts' scores: each candidate evaluated once, and penalty's value-only path."""

from __future__ import annotations

import numpy as np

from companion.estimation import RadarModel
from companion.guidance.policies import PenaltyPolicy, candidate_starts, pick_starts
from companion.guidance.policies.base import scored_starts
from companion.guidance.problem import DecisionProblem, build_problem
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import FloatArray, TargetEstimate, UAVState, Zone


def problem_with_zone() -> DecisionProblem:
    uav = UAVState(0.0, 0.0, 20.0, 0.0)
    est = TargetEstimate(0.0, np.array([250.0, 100.0, 2.0, 0.0]), np.eye(4) * 25.0)
    zone = Zone(zone_id=1, north=120.0, east=0.0, r_danger=40.0, r_nofly=20.0)
    return build_problem(0.0, uav, est, [zone], dt=1.0, horizon=5, limits=LIM,
                         radar=RadarModel(), margin=10.0)


def test_scored_starts_evaluate_each_candidate_once_in_pick_starts_order() -> None:
    problem = problem_with_zone()
    warm = np.linspace(-1.0, 1.0, 10) * 0.3
    calls: list[bytes] = []

    def value(z: FloatArray) -> float:
        calls.append(z.tobytes())
        return problem.tracking_value(z)

    scored = scored_starts(problem, warm, value, 3)
    assert len(calls) == len(candidate_starts(problem, warm))
    picked = pick_starts(problem, warm, problem.tracking_value, 3)
    assert [z.tobytes() for z, _ in scored] == [z.tobytes() for z in picked]
    # Independently: the warm start plus the two best primitives, best first.
    starts = candidate_starts(problem, warm)
    primitives = sorted(starts[1:], key=problem.tracking_value, reverse=True)[:2]
    expected = sorted([starts[0], *primitives], key=problem.tracking_value, reverse=True)
    assert [z.tobytes() for z in picked] == [z.tobytes() for z in expected]
    assert [v for _, v in scored] == [problem.tracking_value(z) for z in expected]


def test_penalty_value_is_the_objective_without_its_gradient() -> None:
    problem = problem_with_zone()
    policy = PenaltyPolicy()
    rng = np.random.default_rng(5)
    lo, hi = np.array(problem.bounds).T
    penalised = 0
    for _ in range(50):
        z = rng.uniform(lo, hi)
        assert policy.value(problem, z) == policy.objective(problem, z)[0]
        penalised += policy.penalty(problem, problem.path(z))[0] > 0.0
    assert penalised > 0  # some of the plans meet the zone: the penalty term is exercised
