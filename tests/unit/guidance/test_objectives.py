"""The tracking objective variants (``guidance.objective``): D-optimal (12), A-optimal
and ``belief`` (G_0 = P^-1), each against an independent numpy evaluation of (9)-(11)
and each gradient against central differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.errors import ConfigError
from companion.estimation import RadarModel
from companion.guidance import GuidanceConfig, GuidanceCore
from companion.guidance.problem import DecisionProblem, belief_information, build_problem
from companion.maths.models import uav_step
from companion.testing.numeric import central_gradient
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Control, RadarMeasurement, TargetEstimate, UAVState

H = 5
DT = 1.0
RADAR = RadarModel(sigma_r=0.02, sigma_phi=3e-4, r_floor=0.0)
UAV = UAVState(-200.0, -100.0, 20.0, 1.2)
# A correlated position covariance, so G_0 has an off-diagonal term.
COV = np.diag([30.0, 12.0, 4.0, 4.0])
COV[0, 1] = COV[1, 0] = 8.0
COV[0, 2] = COV[2, 0] = 3.0
EST = TargetEstimate(0.0, np.array([0.0, 0.0, 2.0, 15.0]), COV)
OBJECTIVES = ["d-optimal", "a-optimal", "belief"]


def problem(objective: str) -> DecisionProblem:
    return build_problem(0.0, UAV, EST, [], dt=DT, horizon=H, limits=LIM, radar=RADAR,
                         objective=objective)  # type: ignore[arg-type]


def plan(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-2.5, 2.5, H), rng.uniform(-0.5, 0.5, H)])


def reference(objective: str, z: np.ndarray) -> float:
    """The objective the plain way: repeated uav_step, 2x2 matrices, det and inv."""
    states = [UAV]
    for j in range(H + 1):
        u = Control(z[j], z[H + j]) if j < H else Control(0.0, 0.0)
        states.append(uav_step(states[-1], u, DT, LIM))
    g = np.linalg.inv(COV[:2, :2]) if objective == "belief" else np.zeros((2, 2))
    total = 0.0
    for i in range(2, H + 2):
        tgt = EST.mean[:2] + i * DT * EST.mean[2:]
        x, y = tgt - states[i].position
        r2 = x * x + y * y
        dgr = np.array([[x * x, x * y], [x * y, y * y]]) / r2
        dgp = np.array([[y * y, -x * y], [-x * y, x * x]]) / r2**2
        g = g + (4 / r2 + 1 / (r2 * RADAR.sigma_r**2)) * dgr + dgp / (r2 * RADAR.sigma_phi**2)
        total += np.trace(np.linalg.inv(g)) if objective == "a-optimal" else np.linalg.det(g)
    return -math.log(total) if objective == "a-optimal" else math.log(total)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_objective_value_matches_the_plain_evaluation(objective: str) -> None:
    pb = problem(objective)
    for seed in range(4):
        z = plan(seed)
        assert pb.tracking_value(z) == pytest.approx(reference(objective, z), rel=1e-9)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_objective_gradient_matches_central_differences(objective: str) -> None:
    pb = problem(objective)
    for seed in range(3):
        z = plan(10 + seed)
        value, grad = pb.tracking(z)
        assert value == pytest.approx(pb.tracking_value(z))
        num = central_gradient(pb.tracking_value, z)
        np.testing.assert_allclose(grad, num, rtol=1e-4, atol=1e-6 * np.abs(num).max())


def test_the_variants_are_different_objectives() -> None:
    z = plan(0)
    values = {o: problem(o).tracking_value(z) for o in OBJECTIVES}
    assert len({round(v, 6) for v in values.values()}) == 3
    assert values["belief"] > values["d-optimal"]  # G_0 = P^-1 adds information


def test_belief_prior_is_the_inverse_position_covariance() -> None:
    g = np.linalg.inv(COV[:2, :2])
    assert belief_information(EST) == pytest.approx((g[0, 0], g[0, 1], g[1, 1]))
    assert problem("belief").prior == pytest.approx((g[0, 0], g[0, 1], g[1, 1]))
    assert problem("d-optimal").prior == (0.0, 0.0, 0.0)
    singular = TargetEstimate(0.0, EST.mean, np.zeros((4, 4)))
    assert belief_information(singular) == (0.0, 0.0, 0.0)


def test_the_core_decides_with_the_configured_objective() -> None:
    meas = RadarMeasurement(0.0, 400.0, 0.4)
    gains = {}
    for objective in OBJECTIVES:
        core = GuidanceCore(GuidanceConfig().with_guidance(policy="none", objective=objective))  # type: ignore[arg-type]
        core.on_radar(meas, UAV)
        d = core.decide(0.0, UAV, [])
        est = core.estimate(0.0)
        assert est is not None
        pb = build_problem(0.0, UAV, est, [], dt=1.0, horizon=core.config.guidance.horizon,
                           limits=core.config.limits, radar=core.config.radar,
                           objective=objective,  # type: ignore[arg-type]
                           model=core.config.guidance.model)
        assert d.info_gain == pytest.approx(pb.tracking_value(np.concatenate(d.plan)))
        gains[objective] = d.info_gain
    assert len({round(v, 6) for v in gains.values()}) == 3


def test_an_unknown_objective_is_a_config_error() -> None:
    with pytest.raises(ConfigError) as err:
        GuidanceConfig().with_guidance(objective="e-optimal")  # type: ignore[arg-type]
    assert err.value.key == "objective"
