"""The target belief: EKF on range/bearing with range-proportional noise (4)-(6)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from companion.errors import EstimationError
from companion.estimation import RadarModel, RadarTargetTracker, TrackerConfig
from companion.estimation.tracker import _cv_model
from companion.maths.models import cv_process_noise, cv_transition
from companion.types import RadarMeasurement

#: Per-axis variance of the degE7 rounding of the UAV position (uniform over a step of
#: 1e-7 deg of latitude on the WGS-84 equator radius), written out independently.
QUANT_VAR = (1e-7 * math.pi / 180.0 * 6378137.0) ** 2 / 12.0


def _meas(t: float, r: float, b: float, rs: float = 0.0, bs: float = 0.0) -> RadarMeasurement:
    return RadarMeasurement(time=t, range=r, bearing=b, range_std=rs, bearing_std=bs)


def _polar(rel: np.ndarray) -> tuple[float, float]:
    return math.hypot(rel[0], rel[1]), math.atan2(rel[1], rel[0])


def _jac_cart(r: float, b: float) -> np.ndarray:
    """d(n, e)/d(r, b) by central differences of n = r cos b, e = r sin b."""
    def f(rr: float, bb: float) -> np.ndarray:
        return np.array([rr * math.cos(bb), rr * math.sin(bb)])
    hr, hb = 1e-6 * r, 1e-7
    return np.column_stack([(f(r + hr, b) - f(r - hr, b)) / (2 * hr),
                            (f(r, b + hb) - f(r, b - hb)) / (2 * hb)])


def _spd(p: np.ndarray) -> None:
    np.testing.assert_array_equal(p, p.T)
    assert np.all(np.linalg.eigvalsh(p) > 0.0)


def _truth_q(dt: float, q: float) -> np.ndarray:
    """White-acceleration Q, written out independently (per axis, interleaved state)."""
    out = np.zeros((4, 4))
    for pos, vel in ((0, 2), (1, 3)):
        out[pos, pos] = q * q * dt**3 / 3
        out[pos, vel] = out[vel, pos] = q * q * dt**2 / 2
        out[vel, vel] = q * q * dt
    return out


def test_estimate_before_any_measurement_raises() -> None:
    with pytest.raises(EstimationError):
        RadarTargetTracker().estimate(0.0)


def test_initialisation_polar_to_cartesian() -> None:
    cfg = TrackerConfig(init_speed_std=7.0)
    trk = RadarTargetTracker(cfg, RadarModel(sigma_r=0.01, sigma_phi=1e-4,
                                             uav_position_std_m=0.3))
    uav = np.array([100.0, -50.0])
    r, b = 500.0, 0.6
    assert trk.update(_meas(3.0, r, b), uav)
    assert trk.initialised
    est = trk.estimate(3.0)
    # Debiased conversion: E[cos(b + w)] = cos(b) exp(-var_b / 2) for w ~ N(0, var_b).
    lam = math.exp(0.5 * (1e-4 * r) ** 2)
    np.testing.assert_allclose(
        est.position, [100.0 + lam * r * math.cos(b), -50.0 + lam * r * math.sin(b)]
    )
    np.testing.assert_allclose(est.velocity, [0.0, 0.0])
    jac = _jac_cart(lam * r, b)
    rcov = np.diag([(0.01 * r) ** 2, (1e-4 * r) ** 2])
    # plus the UAV position's error: its degE7 rounding and the navigation noise
    uav_cov = np.eye(2) * (QUANT_VAR + 0.3**2)
    np.testing.assert_allclose(est.cov[:2, :2], jac @ rcov @ jac.T + uav_cov, rtol=1e-5,
                               atol=1e-5)
    np.testing.assert_allclose(est.cov[2:, 2:], np.eye(2) * 49.0)
    np.testing.assert_allclose(est.cov[:2, 2:], 0.0)
    _spd(est.cov)
    assert not est.stale and est.time == 3.0


def _ekf_update(x: np.ndarray, p: np.ndarray, z: tuple[float, float], uav: np.ndarray,
                rcov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One textbook EKF range/bearing update, written independently of the source."""
    dn, de = x[0] - uav[0], x[1] - uav[1]
    r2 = dn * dn + de * de
    r = math.sqrt(r2)
    hmat = np.zeros((2, 4))
    hmat[0, :2] = [dn / r, de / r]
    hmat[1, :2] = [-de / r2, dn / r2]
    y = np.array([z[0] - r, z[1] - math.atan2(de, dn)])
    y[1] = (y[1] + math.pi) % (2 * math.pi) - math.pi
    s = hmat @ p @ hmat.T + rcov
    k = p @ hmat.T @ np.linalg.inv(s)
    xn = x + k @ y
    ikh = np.eye(4) - k @ hmat
    pn = ikh @ p @ ikh.T + k @ rcov @ k.T
    return xn, pn


@pytest.mark.parametrize(
    ("rs", "bs", "expected_r_std", "expected_b_std"),
    [
        (0.0, 0.0, None, None),  # radar model (6): sigma * measured range
        (2.0, 0.003, 2.0, 0.003),  # per-measurement stds from the message
        (0.0, 0.01, None, 0.01),  # only bearing std given
    ],
)
def test_update_matches_independent_ekf_with_the_right_noise(
    rs: float, bs: float, expected_r_std: float | None, expected_b_std: float | None
) -> None:
    cfg = TrackerConfig(accel_noise=0.4, method="ekf")
    trk = RadarTargetTracker(cfg, RadarModel(sigma_r=0.02, sigma_phi=2e-4,
                                             uav_position_std_m=0.4))
    uav0 = np.array([0.0, 0.0])
    trk.update(_meas(0.0, 400.0, 0.5), uav0)
    prior = trk.estimate(1.0)  # predicted belief at the next measurement time
    uav1 = np.array([20.0, 5.0])
    z = (395.0, 0.52)
    assert trk.update(_meas(1.0, z[0], z[1], rs, bs), uav1)
    post = trk.estimate(1.0)
    r_std = expected_r_std if expected_r_std is not None else 0.02 * z[0]
    b_std = expected_b_std if expected_b_std is not None else 2e-4 * z[0]
    # the UAV position variance enters R through the polar Jacobian at the prediction
    uav_var = QUANT_VAR + 0.4**2
    r_pred2 = float(np.sum((prior.mean[:2] - uav1) ** 2))
    rcov = np.diag([r_std**2 + uav_var, b_std**2 + uav_var / r_pred2])
    xn, pn = _ekf_update(prior.mean, prior.cov, z, uav1, rcov)
    np.testing.assert_allclose(post.mean, xn, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(post.cov, pn, rtol=1e-7, atol=1e-9)
    # and a different R would have given a measurably different posterior
    _, p_other = _ekf_update(prior.mean, prior.cov, z, uav1, 1.5 * rcov)
    assert not np.allclose(post.cov, p_other, rtol=1e-3)


def test_noise_floors_apply_for_tiny_stds() -> None:
    cfg = TrackerConfig(min_std_range=0.5, min_std_bearing=1e-3)
    trk = RadarTargetTracker(cfg, RadarModel(uav_position_std_m=0.0))
    trk.update(_meas(0.0, 10.0, 0.2), np.zeros(2))  # 6) gives 0.1 m, 1e-3 rad
    est = trk.estimate(0.0)
    jac = _jac_cart(10.0, 0.2)
    np.testing.assert_allclose(est.cov[:2, :2], jac @ np.diag([0.25, 1e-6]) @ jac.T
                               + np.eye(2) * QUANT_VAR, rtol=1e-5, atol=1e-6)


def test_prediction_is_constant_velocity_with_white_acceleration_q() -> None:
    cfg = TrackerConfig(accel_noise=0.7)
    trk = RadarTargetTracker(cfg)
    trk.update(_meas(0.0, 300.0, 0.0), np.zeros(2))
    trk.update(_meas(1.0, 300.0, 0.0), np.zeros(2))
    e1 = trk.estimate(1.0)
    e4 = trk.estimate(4.0)
    a = np.eye(4)
    a[0, 2] = a[1, 3] = 3.0
    np.testing.assert_allclose(e4.mean, a @ e1.mean)
    np.testing.assert_allclose(e4.cov, a @ e1.cov @ a.T + _truth_q(3.0, 0.7), rtol=1e-10)


def test_coasting_grows_covariance_and_does_not_move_the_filter() -> None:
    trk = RadarTargetTracker()
    for k in range(10):
        trk.update(_meas(float(k), 300.0 + k, 0.1), np.array([5.0 * k, 0.0]))
    now = trk.estimate(9.0)
    later = trk.estimate(15.0)
    much_later = trk.estimate(30.0)
    assert np.trace(later.cov) > np.trace(now.cov)
    assert np.trace(much_later.cov) > np.trace(later.cov)
    assert np.linalg.det(later.cov[:2, :2]) > np.linalg.det(now.cov[:2, :2])
    again = trk.estimate(9.0)  # asking for the future changed nothing
    np.testing.assert_array_equal(again.mean, now.mean)
    np.testing.assert_array_equal(again.cov, now.cov)
    # a measurement between the filter time and the coasted time is still accepted
    assert trk.update(_meas(10.0, 310.0, 0.1), np.array([50.0, 0.0]))


def test_out_of_order_and_invalid_measurements_are_rejected() -> None:
    trk = RadarTargetTracker()
    assert trk.update(_meas(5.0, 300.0, 0.1), np.zeros(2))
    before = trk.estimate(5.0)
    assert not trk.update(_meas(4.0, 310.0, 0.1), np.zeros(2))
    assert not trk.update(_meas(6.0, float("nan"), 0.1), np.zeros(2))
    assert not trk.update(_meas(6.0, -1.0, 0.1), np.zeros(2))
    assert not trk.update(_meas(6.0, 300.0, float("inf")), np.zeros(2))
    assert trk.rejected == 4
    after = trk.estimate(5.0)
    np.testing.assert_array_equal(after.mean, before.mean)


def test_stale_flag() -> None:
    cfg = TrackerConfig(stale_after_s=5.0)
    trk = RadarTargetTracker(cfg)
    trk.update(_meas(10.0, 300.0, 0.1), np.zeros(2))
    assert not trk.estimate(14.9).stale
    assert not trk.estimate(15.0).stale
    assert trk.estimate(15.1).stale
    trk.update(_meas(15.5, 300.0, 0.1), np.zeros(2))
    assert not trk.estimate(16.0).stale
    assert trk.last_measurement_time == 15.5


def test_reset_forgets_track() -> None:
    trk = RadarTargetTracker()
    trk.update(_meas(10.0, 300.0, 0.1), np.zeros(2))
    trk.reset()
    assert not trk.initialised
    with pytest.raises(EstimationError):
        trk.estimate(10.0)
    assert trk.update(_meas(1.0, 200.0, -0.3), np.zeros(2))  # earlier clock is fine now
    np.testing.assert_allclose(trk.estimate(1.0).position,
                               [200.0 * math.cos(-0.3), 200.0 * math.sin(-0.3)], rtol=1e-3)


def test_bearing_wraparound_due_south() -> None:
    """Target due south: bearings straddle +-pi. Without a wrapped residual the
    2 pi jump would throw the estimate hundreds of metres east/west."""
    rng = np.random.default_rng(5)
    cfg = TrackerConfig(accel_noise=0.05)
    trk = RadarTargetTracker(cfg, RadarModel(sigma_r=0.01, sigma_phi=1e-4))
    target = np.array([-300.0, 0.0])
    signs_seen = set()
    for k in range(40):
        uav = np.array([0.0, 0.5 * math.sin(k)])  # tiny jitter across the boundary
        r, b = _polar(target - uav)
        r += rng.normal(0.0, 0.01 * r)
        b += rng.normal(0.0, 1e-4 * r)
        b = (b + math.pi) % (2 * math.pi) - math.pi  # report in (-pi, pi]
        signs_seen.add(b > 0)
        assert trk.update(_meas(float(k), r, b), uav)
        est = trk.estimate(float(k))
        assert np.all(np.isfinite(est.mean))
        assert abs(est.position[1]) < 60.0, (k, est.position)
        assert abs(est.position[0] + 300.0) < 60.0
    assert signs_seen == {True, False}  # both sides of the boundary really occurred
    est = trk.estimate(39.0)
    err = est.position - target
    assert float(err @ np.linalg.solve(est.cov[:2, :2], err)) < chi2.ppf(0.999, 2)


def test_bearing_alternating_plus_minus_pi_noise_free() -> None:
    trk = RadarTargetTracker(TrackerConfig(accel_noise=0.05))
    for k in range(20):
        b = math.pi - 1e-3 if k % 2 == 0 else -math.pi + 1e-3
        trk.update(_meas(float(k), 400.0, b), np.zeros(2))
        est = trk.estimate(float(k))
        assert abs(est.position[0] + 400.0) < 5.0
        assert abs(est.position[1]) < 5.0


def test_covariance_spd_after_many_updates() -> None:
    rng = np.random.default_rng(9)
    trk = RadarTargetTracker(TrackerConfig(accel_noise=0.2))
    tgt = np.array([0.0, 0.0, 3.0, -2.0])
    for k in range(500):
        t = 0.5 * k
        tgt_pos = tgt[:2] + tgt[2:] * t
        ang = 0.05 * k
        uav = tgt_pos + 350.0 * np.array([math.cos(ang), math.sin(ang)])
        r, b = _polar(tgt_pos - uav)
        trk.update(_meas(t, r + rng.normal(0, 0.01 * r), b + rng.normal(0, 1e-4 * r)), uav)
        if k % 50 == 49:
            _spd(trk.estimate(t).cov)
    est = trk.estimate(0.5 * 499)
    _spd(est.cov)
    assert np.linalg.cond(est.cov) < 1e12
    assert est.position_std == pytest.approx(math.sqrt(est.cov[0, 0] + est.cov[1, 1]))


def test_nees_consistency_monte_carlo() -> None:
    """A CV target driven by the same white acceleration the filter assumes, seen from
    a circling UAV with the range-proportional noise of (6): the average NEES of the
    full state after convergence lies in the two-sided 95 % chi-square bounds."""
    rng = np.random.default_rng(20240607)
    n_runs, n_steps, burn_in, dt = 50, 60, 15, 1.0
    q, sig_r, sig_p, v_std = 0.3, 0.01, 1e-4, 5.0
    cfg = TrackerConfig(accel_noise=q, init_speed_std=v_std, stale_after_s=100.0,
                        lost_after_s=100.0)
    radar = RadarModel(sigma_r=sig_r, sigma_phi=sig_p, uav_position_std_m=0.0)
    a = np.eye(4)
    a[0, 2] = a[1, 3] = dt
    lq = np.linalg.cholesky(_truth_q(dt, q))
    nees = np.zeros((n_runs, n_steps + 1))
    for run in range(n_runs):
        trk = RadarTargetTracker(cfg, radar)
        x = np.array([0.0, 0.0, *rng.normal(0.0, v_std, 2)])  # prior-consistent velocity
        phase = rng.uniform(0, 2 * math.pi)
        for k in range(n_steps + 1):
            if k > 0:
                x = a @ x + lq @ rng.standard_normal(4)
            ang = phase + 25.0 * k * dt / 400.0  # 25 m/s on a 400 m circle
            uav = 400.0 * np.array([math.cos(ang), math.sin(ang)])
            r, b = _polar(x[:2] - uav)
            zr = r + rng.normal(0.0, sig_r * r)
            zb = b + rng.normal(0.0, sig_p * r)
            zb = (zb + math.pi) % (2 * math.pi) - math.pi
            assert trk.update(_meas(k * dt, zr, zb), uav)
            est = trk.estimate(k * dt)
            err = x - est.mean
            nees[run, k] = float(err @ np.linalg.solve(est.cov, err))
    per_step = nees[:, burn_in:].mean(axis=0)  # average over runs at each step
    lo, hi = chi2.ppf([0.025, 0.975], 4 * n_runs) / n_runs
    avg = float(per_step.mean())
    assert lo < avg < hi, (lo, avg, hi)
    # most individual steps are within the bounds too (95 % expected)
    assert np.mean((per_step > lo) & (per_step < hi)) > 0.8


def test_converted_update_matches_independent_linear_kalman_update() -> None:
    """The default update: the measurement as a debiased position, fused linearly."""
    cfg = TrackerConfig(accel_noise=0.4)
    trk = RadarTargetTracker(cfg, RadarModel(sigma_r=0.02, sigma_phi=2e-4,
                                             uav_position_std_m=0.7))
    trk.update(_meas(0.0, 400.0, 0.5), np.zeros(2))
    prior = trk.estimate(1.0)
    uav = np.array([30.0, 10.0])
    r, b = 380.0, 0.55
    assert trk.update(_meas(1.0, r, b), uav)
    var_r, var_b = (0.02 * r) ** 2, (2e-4 * r) ** 2
    lam = math.exp(0.5 * var_b)
    z = uav + lam * r * np.array([math.cos(b), math.sin(b)])
    jac = _jac_cart(lam * r, b)
    rc = jac @ np.diag([var_r, var_b]) @ jac.T + np.eye(2) * (QUANT_VAR + 0.7**2)
    hmat = np.hstack([np.eye(2), np.zeros((2, 2))])
    s = hmat @ prior.cov @ hmat.T + rc
    k = prior.cov @ hmat.T @ np.linalg.inv(s)
    x = prior.mean + k @ (z - hmat @ prior.mean)
    ikh = np.eye(4) - k @ hmat
    p = ikh @ prior.cov @ ikh.T + k @ rc @ k.T
    post = trk.estimate(1.0)
    np.testing.assert_allclose(post.mean, x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(post.cov, p, rtol=1e-7, atol=1e-9)


def test_converted_update_survives_a_target_turning_under_the_uav() -> None:
    """The EKF linearises about the prediction; with the UAV a few metres from a target
    that turns, the prediction error is comparable to the range and the EKF's update
    goes wrong, while the converted update stays within centimetres."""
    errors = {}
    for method in ("converted", "ekf"):
        trk = RadarTargetTracker(TrackerConfig(accel_noise=0.5, method=method),
                                 RadarModel(uav_position_std_m=0.0))  # exact UAV positions
        rng = np.random.default_rng(3)
        worst = 0.0
        for k in range(40):
            t = float(k)
            # Target drives east at 15 m/s, then turns north-east at t = 20 s.
            if t <= 20:
                tgt = np.array([0.0, 15.0 * t])
            else:
                d = 15.0 * (t - 20) / math.sqrt(2)
                tgt = np.array([d, 300.0 + d])
            uav = tgt + np.array([2.0, -1.5])  # shadowing, 2.5 m away
            rel = tgt - uav
            rng_true = math.hypot(*rel)
            r = rng_true + rng.standard_normal() * 0.01 * rng_true
            b = math.atan2(rel[1], rel[0]) + rng.standard_normal() * 1e-4 * rng_true
            trk.update(_meas(t, r, b), uav)
            if k > 5:
                worst = max(worst, float(np.hypot(*(trk.estimate(t).position - tgt))))
        errors[method] = worst
    assert errors["converted"] < 0.5
    assert errors["ekf"] > 5 * errors["converted"]


def test_settings_are_validated_where_declared() -> None:
    """The radar model and the filter tuning are the field config's sections: the same
    bounds hold when the code builds them."""
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        RadarModel(sigma_r=0.0)
    with pytest.raises(ValidationError):
        TrackerConfig(method="ukf")
    with pytest.raises(ValidationError):
        TrackerConfig(stale_after_s=20.0)  # beyond the default lost_after_s


def test_model_matrices_are_memoised_read_only_copies_of_the_models() -> None:
    for dt in (0.0, 0.25, 1.0, 1.0):
        a, q = _cv_model(dt, 0.5)
        assert np.array_equal(a, cv_transition(dt))
        assert np.array_equal(q, cv_process_noise(dt, 0.5))
        assert _cv_model(dt, 0.5)[0] is a
        with pytest.raises(ValueError):
            a[0, 2] = 9.0  # shared between filters: never written
    assert not np.array_equal(_cv_model(1.0, 0.5)[1], _cv_model(1.0, 0.6)[1])
