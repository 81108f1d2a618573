"""Horizon rollout of model (1) and its forward-mode Jacobian."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.maths.angles import wrap_pi
from companion.maths.models import uav_step
from companion.maths.trajectory import rollout
from companion.testing.site import PAPER_LIMITS as LIM
from companion.types import Control, UAVState


def _pack(accel, bank):
    return np.concatenate([np.asarray(accel, float), np.asarray(bank, float)])


def _repeated_steps(s0: UAVState, z: np.ndarray, dt: float) -> list[UAVState]:
    h = z.shape[0] // 2
    states = [s0]
    for j in range(h):
        states.append(uav_step(states[-1], Control(z[j], z[h + j]), dt, LIM))
    return states


CASES = [
    (UAVState(0.0, 0.0, 20.0, 0.0),
     _pack([1.0, -0.5, 0.3, 0.0, 2.0], [0.2, -0.4, 0.6, 0.1, -0.1])),
    (UAVState(-300.0, 120.0, 14.0, 2.5), _pack([3.0, 3.0, -3.0, -3.0, 3.0], [0.6] * 5)),
    (UAVState(50.0, 50.0, 28.0, -1.0), _pack([0.0, 0.0, 0.0], [-0.61, 0.0, 0.61])),
]


@pytest.mark.parametrize(("s0", "z"), CASES)
@pytest.mark.parametrize("dt", [1.0, 0.5])
def test_rollout_equals_repeated_uav_step(s0, z, dt):
    h = z.shape[0] // 2
    ro = rollout(s0, z, dt, LIM, jacobian=False)
    states = _repeated_steps(s0, z, dt)
    assert ro.positions.shape == (h + 2, 2)
    assert ro.speeds.shape == (h + 1,) and ro.courses.shape == (h + 1,)
    for j, st in enumerate(states):
        np.testing.assert_allclose(ro.positions[j], [st.north, st.east], atol=1e-9)
        assert ro.speeds[j] == pytest.approx(st.speed)
        assert wrap_pi(ro.courses[j] - st.course) == pytest.approx(0.0, abs=1e-12)
    # p_{H+1}: one more step with the last speed and course, no further control
    last = uav_step(states[-1], Control(0.0, 0.0), dt, LIM)
    np.testing.assert_allclose(ro.positions[h + 1], [last.north, last.east], atol=1e-9)


def test_rollout_with_and_without_jacobian_agree():
    s0, z = CASES[0]
    a = rollout(s0, z, 1.0, LIM, jacobian=True)
    b = rollout(s0, z, 1.0, LIM, jacobian=False)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert b.d_positions is None and a.d_positions is not None


def test_p1_independent_of_controls():
    s0 = UAVState(10.0, -20.0, 22.0, 0.7)
    rng = np.random.default_rng(0)
    p1 = None
    for _ in range(5):
        z = _pack(rng.uniform(-3, 3, 4), rng.uniform(-0.6, 0.6, 4))
        ro = rollout(s0, z, 1.0, LIM)
        if p1 is None:
            p1 = ro.positions[1].copy()
        np.testing.assert_allclose(ro.positions[1], p1)
        np.testing.assert_array_equal(ro.d_positions[1], 0.0)
        np.testing.assert_array_equal(ro.d_positions[0], 0.0)
    np.testing.assert_allclose(p1, [10.0 + 22.0 * math.cos(0.7), -20.0 + 22.0 * math.sin(0.7)])


def test_control_j_first_affects_p_j_plus_2():
    s0 = UAVState(0.0, 0.0, 20.0, 0.0)
    h = 4
    z = _pack(np.zeros(h), np.zeros(h))
    ro = rollout(s0, z, 1.0, LIM)
    for j in range(h):
        for col in (j, h + j):  # a_j and phi_j
            assert np.all(ro.d_positions[: j + 2, :, col] == 0.0)
            assert np.any(ro.d_positions[j + 2, :, col] != 0.0)


def _fd_jacobian(s0, z, dt, eps=1e-6):
    n = z.shape[0]
    base = rollout(s0, z, dt, LIM, jacobian=False)
    dpos = np.zeros((*base.positions.shape, n))
    dv = np.zeros((*base.speeds.shape, n))
    dth = np.zeros((*base.courses.shape, n))
    for k in range(n):
        zp, zm = z.copy(), z.copy()
        zp[k] += eps
        zm[k] -= eps
        rp = rollout(s0, zp, dt, LIM, jacobian=False)
        rm = rollout(s0, zm, dt, LIM, jacobian=False)
        dpos[..., k] = (rp.positions - rm.positions) / (2 * eps)
        dv[:, k] = (rp.speeds - rm.speeds) / (2 * eps)
        dth[:, k] = (rp.courses - rm.courses) / (2 * eps)
    return dpos, dv, dth


@pytest.mark.parametrize(
    ("s0", "z"),
    [
        (UAVState(0.0, 0.0, 20.0, 0.3),
         _pack([1.0, -0.5, 0.3, 0.0, 2.0], [0.2, -0.4, 0.6, 0.1, -0.1])),
        (UAVState(100.0, -40.0, 16.0, -2.9), _pack([-1.0, 0.5, 1.0], [0.5, 0.5, -0.3])),
        (UAVState(0.0, 0.0, 25.0, 1.0), _pack([0.0] * 6, [0.0] * 6)),
    ],
)
def test_jacobian_matches_finite_differences_away_from_clamps(s0, z):
    # speeds stay strictly within (12, 30) for these controls
    ro = rollout(s0, z, 1.0, LIM)
    assert np.all((ro.speeds[1:] > LIM.speed_min + 0.1) & (ro.speeds[1:] < LIM.speed_max - 0.1))
    dpos, dv, dth = _fd_jacobian(s0, z, 1.0)
    np.testing.assert_allclose(ro.d_positions, dpos, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(ro.d_speeds, dv, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(ro.d_courses, dth, rtol=1e-6, atol=1e-8)


def test_jacobian_clamped_speed_is_flat():
    s0 = UAVState(0.0, 0.0, 29.5, 0.0)
    z = _pack([3.0, 3.0, 3.0], [0.3, 0.3, 0.3])  # saturates at 30 from step 1 on
    ro = rollout(s0, z, 1.0, LIM)
    assert np.all(ro.speeds[1:] == 30.0)
    np.testing.assert_array_equal(ro.d_speeds, 0.0)
    dpos, _, dth = _fd_jacobian(s0, z, 1.0, eps=1e-7)
    np.testing.assert_allclose(ro.d_positions, dpos, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(ro.d_courses, dth, rtol=1e-5, atol=1e-7)


def test_bank_derivative_hand_value():
    """d theta_1 / d phi_0 = g T sec^2(phi_0) / v_0."""
    s0 = UAVState(0.0, 0.0, 20.0, 0.0)
    z = _pack([0.0, 0.0], [0.3, 0.0])
    ro = rollout(s0, z, 1.0, LIM)
    assert ro.d_courses[1, 2] == pytest.approx(9.80665 / math.cos(0.3) ** 2 / 20.0)
    # d theta_2 / d a_0 = -g T tan(phi_1) / v_1^2 * T  (phi_1 = 0 here -> 0)
    assert ro.d_courses[2, 0] == pytest.approx(0.0)
    assert ro.d_speeds[1, 0] == pytest.approx(1.0)


def test_adjoint_rollout_and_gradient_agree_with_forward_mode():
    """maths.adjoint (the optimisers' fused path) against rollout's forward-mode
    Jacobian composed with fisher.log_tracking_objective_and_grad."""
    from companion.maths import adjoint
    from companion.maths.fisher import log_tracking_objective_and_grad

    s0 = UAVState(-200.0, -100.0, 18.0, 1.1)
    h = 6
    rng = np.random.default_rng(4)
    z = _pack(rng.uniform(-2.0, 2.0, h), rng.uniform(-0.5, 0.5, h))
    targets = np.array([[5.0 * i, 15.0 * i] for i in range(h + 2)])
    ro = rollout(s0, z, 1.0, LIM)
    path = adjoint.forward(s0.north, s0.east, s0.speed, s0.course, z.tolist(), 1.0,
                           LIM.speed_min, LIM.speed_max)
    np.testing.assert_allclose(np.column_stack([path.px, path.py]), ro.positions, atol=1e-9)
    val, g_rel = log_tracking_objective_and_grad(targets[2:] - ro.positions[2:], 0.01, 1e-4, 5.0)
    grad_fwd = -np.einsum("id,idn->n", g_rel, ro.d_positions[2:])
    v2, g2 = adjoint.tracking_value_and_grad(
        s0.north, s0.east, s0.speed, s0.course, z.tolist(), 1.0, LIM.speed_min, LIM.speed_max,
        targets.tolist(), 0.01, 1e-4, 5.0)
    assert v2 == pytest.approx(val, rel=1e-12)
    np.testing.assert_allclose(g2, grad_fwd, rtol=1e-8, atol=1e-12 * np.abs(grad_fwd).max())
