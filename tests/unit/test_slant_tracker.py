"""Slant ranges, the UAV position's own error in R, and the filter's consistency at the
ranges of closed-loop shadowing (companion.estimation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from companion.estimation import RadarModel, RadarTargetTracker, TrackerConfig
from companion.estimation.conversion import DEGE7_STEP_M, slant_to_ground
from companion.types import RadarMeasurement

#: A degE7 step of latitude in metres, written out independently (WGS-84 equator).
STEP = 1e-7 * math.pi / 180.0 * 6378137.0


def _slant(t: float, s: float, b: float, h: float, rs: float = 0.0,
           bs: float = 0.0) -> RadarMeasurement:
    return RadarMeasurement(t, s, b, rs, bs, slant=True, height=h)


def _psd(p: np.ndarray) -> None:
    assert np.all(np.isfinite(p))
    np.testing.assert_allclose(p, p.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(p).max())))
    assert np.all(np.linalg.eigvalsh(p) > 0.0)


def test_degE7_step_is_a_centimetre() -> None:
    assert pytest.approx(STEP, rel=1e-12) == DEGE7_STEP_M
    assert 0.011 < STEP < 0.0112


def test_slant_to_ground_far_out_is_the_linearised_conversion() -> None:
    s, h, vs, vh = 500.0, 120.0, 5.0**2, 1.0
    g, var_g = slant_to_ground(s, vs, h, vh)
    assert g == pytest.approx(math.sqrt(s * s - h * h), rel=1e-12)
    # d g / d s = s / g, d g / d h = -h / g
    lin = (s / g) ** 2 * vs + (h / g) ** 2 * vh
    # within the overhead term's share, 2 sd_u / (4 g^2) ~ 1 % here
    assert var_g == pytest.approx(lin, rel=0.015)
    assert var_g < lin


def test_slant_to_ground_overhead_is_clipped_and_inflated() -> None:
    # the slant range below the height: noise; the target is under the UAV
    g, var_g = slant_to_ground(118.0, 1.2**2, 120.0, 1.0)
    assert g == 0.0
    sd_u = 2.0 * math.sqrt(118.0**2 * 1.2**2 + 120.0**2 * 1.0)
    assert var_g == pytest.approx(sd_u / 2.0)
    # the ground range's std is metres here, not the metre-scale slant noise / 0
    assert 5.0 < math.sqrt(var_g) < 20.0


@settings(max_examples=300, deadline=None)
@given(s=st.floats(0.0, 1e5), h=st.floats(-10.0, 1e4), sd_s=st.floats(0.0, 1e3),
       sd_h=st.floats(0.0, 100.0))
def test_slant_to_ground_is_finite_and_non_negative(s: float, h: float, sd_s: float,
                                                    sd_h: float) -> None:
    g, var_g = slant_to_ground(s, sd_s * sd_s, h, sd_h * sd_h)
    assert math.isfinite(g) and math.isfinite(var_g)
    assert g >= 0.0 and var_g >= 0.0


@settings(max_examples=150, deadline=None)
@given(
    steps=st.lists(st.tuples(
        st.floats(0.0, 300.0),  # ground offset of the target from the UAV (0: overhead)
        st.floats(-math.pi, math.pi),  # its bearing
        st.floats(0.0, 500.0),  # UAV height above the target's ground
        st.floats(-3.0, 3.0),  # slant range noise, in stds
    ), min_size=1, max_size=12),
    method=st.sampled_from(["converted", "ekf"]),
    sd_h=st.floats(0.0, 5.0),
)
def test_tracker_stays_finite_and_psd_for_any_slant_geometry(
    steps: list[tuple[float, float, float, float]], method: str, sd_h: float
) -> None:
    """Including the UAV straight above the target and slant ranges below the height."""
    trk = RadarTargetTracker(TrackerConfig(method=method),
                             RadarModel(sigma_r=0.01, sigma_phi=1e-4, uav_height_std_m=sd_h))
    uav = np.array([10.0, -20.0])
    for k, (g, b, h, w) in enumerate(steps):
        s = math.hypot(g, h)
        s = abs(s + w * 0.01 * s)
        assert trk.update(_slant(float(k), s, b, h), uav)
        est = trk.estimate(float(k) + 0.5)
        assert np.all(np.isfinite(est.mean))
        _psd(est.cov)


def test_slant_range_is_converted_with_the_height() -> None:
    trk = RadarTargetTracker(radar=RadarModel(uav_position_std_m=0.0, uav_height_std_m=0.0))
    g, h, b = 300.0, 120.0, 0.4
    assert trk.update(_slant(0.0, math.hypot(g, h), b, h, rs=1e-3, bs=1e-6), np.zeros(2))
    np.testing.assert_allclose(trk.estimate(0.0).position, [g * math.cos(b), g * math.sin(b)],
                               atol=1e-3)


def test_slant_range_without_a_height_is_rejected() -> None:
    trk = RadarTargetTracker()
    assert not trk.update(RadarMeasurement(0.0, 200.0, 0.1, slant=True), np.zeros(2))
    assert trk.rejected == 1 and not trk.initialised


def test_navigation_bias_is_in_every_estimate_and_never_reduced() -> None:
    """The bias is common to all measurements: its variance stays on the position."""
    base = RadarModel(uav_position_std_m=0.0)
    biased = RadarModel(uav_position_std_m=0.0, uav_position_bias_std_m=1.5)
    a, b = RadarTargetTracker(radar=base), RadarTargetTracker(radar=biased)
    for k in range(30):
        for trk in (a, b):
            trk.update(RadarMeasurement(float(k), 50.0, 0.2), np.array([float(k), 0.0]))
    pa, pb = a.estimate(29.0).cov, b.estimate(29.0).cov
    np.testing.assert_allclose(pb[:2, :2] - pa[:2, :2], np.eye(2) * 1.5**2, atol=1e-12)
    np.testing.assert_allclose(pb[2:, 2:], pa[2:, 2:], atol=1e-12)


# -- consistency at shadowing range ---------------------------------------------------

N_RUNS, N_STEPS, BURN_IN, EVERY = 200, 40, 10, 2


def _shadowing_nees(nav_std: float, seed: int) -> np.ndarray:
    """2-D position NEES of the default filter tracking a white-acceleration target from
    a UAV 2-20 m away (as in closed-loop shadowing), the UAV's reported position off by
    white navigation noise and rounded to the degE7 grid. Returns the NEES at every
    EVERY-th step after BURN_IN, of every run."""
    rng = np.random.default_rng(seed)
    q = 0.5
    cfg = TrackerConfig(accel_noise=q, stale_after_s=1e3, lost_after_s=1e3)
    radar = RadarModel(sigma_r=0.01, sigma_phi=1e-4, uav_position_std_m=nav_std)
    a = np.eye(4)
    a[0, 2] = a[1, 3] = 1.0
    qm = np.zeros((4, 4))
    for pos, vel in ((0, 2), (1, 3)):
        qm[pos, pos], qm[pos, vel], qm[vel, vel] = q * q / 3, q * q / 2, q * q
        qm[vel, pos] = qm[pos, vel]
    lq = np.linalg.cholesky(qm)
    out = []
    for _ in range(N_RUNS):
        trk = RadarTargetTracker(cfg, radar)
        x = np.array([0.0, 0.0, *rng.normal(0.0, 15.0, 2)])
        for k in range(N_STEPS):
            if k:
                x = a @ x + lq @ rng.standard_normal(4)
            d, ang = rng.uniform(2.0, 20.0), rng.uniform(-math.pi, math.pi)
            uav = x[:2] - d * np.array([math.cos(ang), math.sin(ang)])
            rel = x[:2] - uav
            r, b = math.hypot(*rel), math.atan2(rel[1], rel[0])
            sr, sb = max(0.01 * r, 0.05), max(1e-4 * r, 1e-4)  # the filter's floors
            reported = np.round((uav + rng.normal(0.0, nav_std, 2)) / STEP) * STEP
            z = RadarMeasurement(float(k), r + sr * rng.standard_normal(),
                                 b + sb * rng.standard_normal(), sr, sb)
            assert trk.update(z, reported)
            if k >= BURN_IN and (k - BURN_IN) % EVERY == 0:
                est = trk.estimate(float(k))
                e = est.mean[:2] - x[:2]
                out.append(float(e @ np.linalg.solve(est.cov[:2, :2], e)))
    return np.asarray(out)


@pytest.mark.parametrize(("nav_std", "seed"), [(0.0, 11), (0.3, 12)])
def test_position_nees_at_shadowing_range_is_chi_square(nav_std: float, seed: int) -> None:
    """The average of N position NEES of a consistent filter is chi2(2N) / N: mean 2,
    std 2 / sqrt(N). With N = 200 runs x 15 steps (2 s apart, where the filter at a few
    metres has forgotten the last error: measured lag-2 correlation ~0.01), the
    two-sided 99 % band is 2 +- 0.094; a covariance 20 % too large gives 2 / 1.2 = 1.67,
    20 % too small 2 / 0.8 = 2.5, both outside. At these ranges the radar's cross-range
    std is millimetres, below the UAV position's degE7 rounding: without it in R the
    average is several times 2."""
    nees = _shadowing_nees(nav_std, seed)
    n = nees.size
    assert n == N_RUNS * ((N_STEPS - BURN_IN + EVERY - 1) // EVERY)
    lo, hi = chi2.ppf([0.005, 0.995], 2 * n) / n
    assert 2.0 / 1.2 < lo < hi < 2.0 / 0.8
    avg = float(nees.mean())
    assert lo < avg < hi, (lo, avg, hi)
