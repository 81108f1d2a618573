"""Fisher information of a slant-range radar (range from height h, horizontal bearing).

The reference is the Fisher information of z ~ N(m(x), C(x)) on the target's ground
position x, m = (sqrt(|x|^2 + h^2), atan2(e, n)), C = diag((sigma_r rho)^2,
(sigma_phi rho)^2), computed numerically (finite differences of m and C), not from the
closed form in companion.maths.fisher.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.maths import adjoint
from companion.maths.fisher import (
    fim_increment,
    fim_increment_grad,
    log_tracking_objective_and_grad,
)
from companion.testing.numeric import numerical_fisher

SR, SP = 0.02, 1e-3


def _measure(x: np.ndarray, h: float) -> np.ndarray:
    return np.array([math.sqrt(x[0] ** 2 + x[1] ** 2 + h * h), math.atan2(x[1], x[0])])


def _cov(x: np.ndarray, h: float, sr: float, sp: float) -> np.ndarray:
    rho2 = x[0] ** 2 + x[1] ** 2 + h * h
    return np.diag([sr * sr * rho2, sp * sp * rho2])


def numerical_fim(x: np.ndarray, h: float, sr: float, sp: float) -> np.ndarray:
    """J^T C^-1 J + 1/2 tr(C^-1 dC_i C^-1 dC_j), J and dC_i by central differences."""
    return numerical_fisher(lambda y: _measure(y, h), lambda y: _cov(y, h, sr, sp), x,
                            1e-5 * max(math.hypot(*x), 1.0))


def _matrix(c: np.ndarray) -> np.ndarray:
    return np.array([[c[0], c[1]], [c[1], c[2]]])


@pytest.mark.parametrize("rel", [(300.0, 400.0), (-50.0, 20.0), (0.0, 150.0), (5.0, -3.0)])
@pytest.mark.parametrize("height", [30.0, 120.0, 500.0])
def test_slant_fim_equals_the_numerical_fisher_information(rel, height) -> None:
    got = _matrix(fim_increment(np.array([rel]), SR, SP, 0.0, height)[0])
    ref = numerical_fim(np.array(rel), height, SR, SP)
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-8 * np.abs(ref).max())


def test_height_zero_is_the_planar_fim_exactly() -> None:
    """(9)-(11) as the planar module computed them: kr x^2/s^2 + kp y^2/s^3, ..."""
    rel = np.array([[300.0, 400.0], [-20.0, 7.0], [0.0, 90.0]])
    x, y = rel[:, 0], rel[:, 1]
    s = x * x + y * y + 25.0
    kr, kp = 4.0 + 1.0 / SR**2, 1.0 / SP**2
    planar = np.stack([kr * x * x / s**2 + kp * y * y / s**3,
                       (kr / s**2 - kp / s**3) * x * y,
                       kr * y * y / s**2 + kp * x * x / s**3], axis=-1)
    np.testing.assert_allclose(fim_increment(rel, SR, SP, 5.0, 0.0), planar, rtol=1e-13)


def test_height_lowers_the_information_near_the_target() -> None:
    """A slant range of at least h: straight above the target the range carries little."""
    rel = np.array([[10.0, 0.0]])
    flat = fim_increment(rel, SR, SP, 0.0, 0.0)[0]
    high = fim_increment(rel, SR, SP, 0.0, 120.0)[0]
    assert high[0] < 1e-3 * flat[0]


def test_slant_fim_gradient_matches_central_differences() -> None:
    rel = np.array([[120.0, -80.0], [3.0, 4.0], [0.0, 0.5]])
    for height in (0.0, 60.0):
        g = fim_increment_grad(rel, SR, SP, 5.0, height)
        for d in range(2):
            e = np.zeros(2)
            e[d] = 1e-6
            num = (fim_increment(rel + e, SR, SP, 5.0, height)
                   - fim_increment(rel - e, SR, SP, 5.0, height)) / 2e-6
            np.testing.assert_allclose(g[..., d], num, rtol=1e-5,
                                       atol=1e-7 * np.abs(num).max())


def test_the_adjoint_objective_carries_the_height() -> None:
    """maths.adjoint.information (the optimisers' fused path) against the array version,
    value and position adjoints, for a slant geometry."""
    rng = np.random.default_rng(3)
    h = 5
    z = np.concatenate([rng.uniform(-2, 2, h), rng.uniform(-0.5, 0.5, h)])
    path = adjoint.forward(0.0, 0.0, 20.0, 0.4, z.tolist(), 1.0, 12.0, 30.0)
    target = [[150.0 + 14.0 * i, 60.0 - 3.0 * i] for i in range(h + 2)]
    for height in (0.0, 120.0):
        val, pxb, pyb = adjoint.information(path, target, SR, SP, 5.0, height=height)
        rel = np.array(target)[2:] - np.c_[path.px, path.py][2:]
        ref, grad = log_tracking_objective_and_grad(rel, SR, SP, 5.0, height)
        assert val == pytest.approx(ref, rel=1e-12)
        np.testing.assert_allclose(np.c_[pxb, pyb][2:], -grad, rtol=1e-9, atol=1e-15)
    flat = adjoint.information(path, target, SR, SP, 5.0)[0]
    assert adjoint.information(path, target, SR, SP, 5.0, height=120.0)[0] < flat


coord = st.floats(-5000.0, 5000.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(n=coord, e=coord, height=st.floats(0.0, 2000.0), overhead=st.booleans())
def test_slant_fim_is_finite_and_positive_semidefinite_everywhere(n, e, height, overhead):
    """Every geometry, including the UAV straight above the target (d = 0), with the
    planner's r_floor: finite information, gradient and objective; no NaN."""
    rel = np.array([[0.0, 0.0]]) if overhead else np.array([[n, e]])
    g = fim_increment(rel, SR, SP, 5.0, height)
    assert np.all(np.isfinite(g))
    assert g[0, 0] >= 0.0 and g[0, 2] >= 0.0
    assert g[0, 0] * g[0, 2] - g[0, 1] ** 2 >= -1e-9 * (g[0, 0] * g[0, 2] + 1e-300)
    assert np.all(np.isfinite(fim_increment_grad(rel, SR, SP, 5.0, height)))
    val, grad = log_tracking_objective_and_grad(np.repeat(rel, 3, axis=0), SR, SP, 5.0, height)
    assert math.isfinite(val) and np.all(np.isfinite(grad))
    path = adjoint.forward(0.0, 0.0, 20.0, 0.0, [0.0, 0.0], 1.0, 12.0, 30.0)
    target = [[float(path.px[i] + rel[0, 0]), float(path.py[i] + rel[0, 1])] for i in range(3)]
    v, pxb, pyb = adjoint.information(path, target, SR, SP, 5.0, height=height)
    assert math.isfinite(v) and all(map(math.isfinite, pxb + pyb))
