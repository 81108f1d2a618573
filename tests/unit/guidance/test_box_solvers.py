"""The box-bounded solvers of companion/guidance/solvers.py and the setting that picks one."""

from __future__ import annotations

from typing import get_args

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.estimation import RadarModel
from companion.guidance import GuidanceConfig, make_policy
from companion.guidance.policies import TrackingPolicy
from companion.guidance.problem import DecisionProblem, build_problem
from companion.guidance.solvers import BOX_SOLVERS, SolverName, box_qp, box_sqp, slsqp_box
from companion.testing.numeric import assert_box_qp_kkt, random_box_qps
from companion.testing.site import PAPER_LIMITS
from companion.types import FloatArray, TargetEstimate, UAVState

#: Every solver ``guidance.solver`` may name (each must be in BOX_SOLVERS).
SOLVERS: list[SolverName] = list(get_args(SolverName))


def tracking_problem() -> DecisionProblem:
    """A target 300 m off the UAV's beam, moving: the decision has to turn and slow."""
    uav = UAVState(0.0, 0.0, 20.0, 0.0)
    est = TargetEstimate(0.0, np.array([100.0, 300.0, 3.0, -2.0]), np.eye(4) * 25.0)
    return build_problem(0.0, uav, est, [], dt=1.0, horizon=5,
                         limits=PAPER_LIMITS,
                         radar=RadarModel())


def quadratic(a: FloatArray, b: FloatArray):  # type: ignore[no-untyped-def]
    """f(x) = x.A.x / 2 - b.x and its gradient."""
    def fg(x: FloatArray) -> tuple[float, FloatArray]:
        return float(0.5 * x @ a @ x - b @ x), a @ x - b
    return fg


def rosenbrock(x: FloatArray) -> tuple[float, FloatArray]:
    f = 100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2
    g = np.array([-400.0 * x[0] * (x[1] - x[0] ** 2) - 2.0 * (1.0 - x[0]),
                  200.0 * (x[1] - x[0] ** 2)])
    return float(f), g


@pytest.mark.parametrize("name", SOLVERS)
def test_interior_optimum(name: str) -> None:
    a = np.array([[3.0, 1.0], [1.0, 2.0]])
    b = np.array([1.0, -0.5])
    res = BOX_SOLVERS[name](quadratic(a, b), np.array([0.9, 0.9]), -np.ones(2), np.ones(2),
                            max_iter=50)
    np.testing.assert_allclose(res.x, np.linalg.solve(a, b), atol=1e-5)


def test_box_sqp_rosenbrock_in_a_box_holds_the_bound() -> None:
    # The unconstrained optimum (1, 1) is outside x_0 <= 0.5: the box optimum is on it.
    lower, upper = np.array([-2.0, -2.0]), np.array([0.5, 2.0])
    res = box_sqp(rosenbrock, np.array([-1.2, 1.0]), lower, upper, max_iter=200, ftol=1e-14)
    assert res.converged
    np.testing.assert_allclose(res.x, [0.5, 0.25], atol=1e-4)
    ref = slsqp_box(rosenbrock, np.array([-1.2, 1.0]), lower, upper, max_iter=200, ftol=1e-14)
    assert res.fun <= ref.fun + 1e-8


@pytest.mark.parametrize("name", SOLVERS)
def test_optimum_on_a_corner(name: str) -> None:
    # Minimiser of |x - (3, -4)|^2 over the unit box: the corner (1, -1).
    a = 2.0 * np.eye(2)
    b = np.array([6.0, -8.0])
    res = BOX_SOLVERS[name](quadratic(a, b), np.zeros(2), -np.ones(2), np.ones(2),
                            max_iter=50)
    np.testing.assert_allclose(res.x, [1.0, -1.0], atol=1e-9)


def test_box_sqp_projects_an_infeasible_start() -> None:
    a = np.eye(3)
    b = np.array([0.2, -0.1, 5.0])
    seen: list[FloatArray] = []

    def fg(x: FloatArray) -> tuple[float, FloatArray]:
        seen.append(x.copy())
        return quadratic(a, b)(x)

    res = box_sqp(fg, np.array([7.0, -9.0, 0.0]), -np.ones(3), np.ones(3), max_iter=50)
    assert all(np.all(np.abs(x) <= 1.0) for x in seen)  # never evaluated outside the box
    np.testing.assert_allclose(res.x, [0.2, -0.1, 1.0], atol=1e-6)


def test_box_qp_kkt_on_random_problems() -> None:
    """The QP step satisfies the KKT conditions of the box QP."""
    for hess, g, lower, upper in random_box_qps(seed=3):
        assert_box_qp_kkt(hess, g, lower, upper, box_qp(hess, g, lower, upper))


def test_setting_switches_the_solver(monkeypatch: pytest.MonkeyPatch) -> None:
    from companion.guidance.policies import base

    used: list[str] = []
    real = dict(BOX_SOLVERS)
    for name in SOLVERS:
        def spy(*args, _name=name, **kw):  # type: ignore[no-untyped-def]
            used.append(_name)
            return real[_name](*args, **kw)
        monkeypatch.setitem(base.BOX_SOLVERS, name, spy)
    problem = tracking_problem()
    for name in SOLVERS:
        policy = make_policy(GuidanceConfig().with_guidance(policy="none", solver=name))
        assert isinstance(policy, TrackingPolicy) and policy.solver == name
        used.clear()
        policy.decide(problem)
        if name == "compiled" and policy.compiled:
            assert used == []  # the whole search ran in the compiled kernel
        else:
            assert used and set(used) == {name}


def test_unknown_solver_is_refused() -> None:
    with pytest.raises(ConfigError, match="solver"):
        GuidanceConfig().with_guidance(solver="newton")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown solver"):
        TrackingPolicy(solver="newton")  # type: ignore[arg-type]


def test_solvers_agree_on_a_tracking_decision() -> None:
    """On a real decision problem box-sqp reaches SLSQP's objective (to 1e-3)."""
    problem = tracking_problem()
    values = {}
    for name in SOLVERS:
        d = TrackingPolicy(solver=name, max_iter=100).decide(problem)
        z = np.concatenate([d.plan[0], d.plan[1]])
        lo, hi = np.array(problem.bounds).T
        assert np.all(z >= lo - 1e-12) and np.all(z <= hi + 1e-12)
        values[name] = problem.tracking_value(z)
    assert values["box-sqp"] >= values["slsqp"] - 1e-3


def test_box_sqp_learns_the_curvature() -> None:
    """On an ill-conditioned quadratic (condition 1e3, optimum inside the box) the BFGS
    model converges within 3n iterations; steepest descent would take hundreds."""
    n = 8
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    a = q @ np.diag(np.logspace(0, 3, n)) @ q.T
    x_star = rng.uniform(-0.5, 0.5, n)
    res = box_sqp(quadratic(a, a @ x_star), np.zeros(n), -np.ones(n), np.ones(n),
                  max_iter=3 * n, ftol=1e-16)
    np.testing.assert_allclose(res.x, x_star, atol=1e-5)
