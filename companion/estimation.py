"""Target belief b(s^t) ~ N(mu, P) from range/bearing radar measurements (paper II.A).

:class:`RadarTargetTracker` runs filterpy's Kalman filter on the constant-velocity
model (2)-(3) with one of two updates for the range/bearing measurement (4)-(6),
each with a per-measurement R (std proportional to range, or the std the radar
reports):

- ``converted`` (default): the measurement is converted to a position, debiased,
  with its covariance through the Jacobian of the conversion *at the measurement*,
  and fused linearly. Nothing is linearised about the prediction, so the update
  stays sound when the prediction error is comparable to the range — the usual
  situation for a UAV shadowing a target that turns under it, where the EKF's
  Jacobian is evaluated in the wrong place, its gain collapses P, and the track
  diverges (hundreds of metres on ``corridor.yaml``, see docs/algorithm.md).
- ``ekf``: filterpy's ``ExtendedKalmanFilter`` update on the polar model with the
  bearing residual wrapped to (-pi, pi]; kept for comparison and far ranges.

A slant range (``RadarMeasurement.slant``) is first converted to the ground range
with the UAV's height above the target's ground (:func:`slant_to_ground`), well
defined straight overhead too. R then gains the UAV position's own error, which the
measurement inherits when it is placed at the reported UAV position: the degE7
rounding of GLOBAL_POSITION_INT (``step^2 / 12`` per axis) and the configured
navigation noise ``uav_position_std_m``. A navigation bias common to all
measurements (``uav_position_bias_std_m``) cannot be averaged away by the filter, so
it is added to the covariance of every estimate instead (a "consider" term).

Both updates are Joseph-form (filterpy) and P is symmetrised after every step. The
filter initialises from the first measurement (polar -> Cartesian, covariance
through the Jacobian) and coasts (predict only) when measurements stop; an
estimate older than ``stale_after_s`` is flagged stale.

The radar model (:class:`RadarModel`) and the filter tuning (:class:`TrackerConfig`)
are the field config's ``radar`` and ``tracker`` sections.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from pydantic import Field

from companion.errors import EstimationError
from companion.maths.angles import wrap_pi
from companion.maths.models import (
    cv_process_noise,
    cv_transition,
    measurement_std,
    polar_jacobian,
    polar_measurement,
)
from companion.types import (
    FloatArray,
    RadarMeasurement,
    TargetEstimate,
    not_below,
    one_of,
    section,
)

log = logging.getLogger(__name__)


#: The target filter's measurement updates (``tracker.method``).
TRACKER_METHODS = ("converted", "ekf")


@section
class RadarModel:
    """Radar model (6): standard deviations proportional to the measured range (the
    slant range for a slant radar); and the error of the UAV position it is taken from."""

    sigma_r: float = Field(default=0.01, gt=0, description="Range std per metre of range "
                           "(eq. 6); used when a measurement carries `range_std = 0`.")
    sigma_phi: float = Field(default=0.0001, gt=0, description="Bearing std (rad) per metre "
                             "of range; used when `bearing_std = 0`.")
    r_floor: float = Field(default=5.0, ge=0, description="m, range floor of the Fisher "
                           "information (9)-(11): keeps it finite with the UAV right above "
                           "the target.")
    uav_position_std_m: float = Field(default=0.2, ge=0, description="m, std per axis of "
                                      "the UAV's reported horizontal position error that "
                                      "varies from one radar measurement to the next (GNSS "
                                      "noise); added to R with the degE7 rounding.")
    uav_position_bias_std_m: float = Field(default=0.0, ge=0, description="m, std per axis "
                                           "of the slowly varying part of that error (GNSS "
                                           "bias): shared by all measurements, so it is "
                                           "added to each estimate's covariance, not to R. "
                                           "0: estimates are relative to the autopilot's "
                                           "navigation frame.")
    uav_height_std_m: float = Field(default=1.0, ge=0, description="m, std of the UAV's "
                                    "height above the target's ground, with which a slant "
                                    "range is converted to a ground range.")


@section
class TrackerConfig:
    """Target filter tuning and how long radar silence may last."""

    accel_noise: float = Field(default=0.5, gt=0, description="m/s^2, white-acceleration "
                               "process noise q of the target model (2): covers road bends "
                               "and manoeuvres.")
    init_speed_std: float = Field(default=20.0, gt=0, description="m/s, velocity prior when "
                                  "the track starts.")
    stale_after_s: float = Field(default=5.0, gt=0, description="Radar silent this long: mode "
                                 "COAST (still steering on the predicted estimate).")
    lost_after_s: float = Field(default=15.0, gt=0, validate_default=True, description="Radar "
                                "silent this long: wings level, still avoiding obstacles (see "
                                "Safety). >= `stale_after_s`.")
    method: str = Field(default="converted", description="`converted`: linear Kalman filter on "
                        "range/bearing converted to north/east; `ekf`: extended Kalman filter "
                        "on range/bearing.")
    min_std_range: float = Field(default=0.05, gt=0, description="m, floor on a measurement's "
                                 "range std (r -> 0).")
    min_std_bearing: float = Field(default=1e-4, gt=0, description="rad, floor on a "
                                   "measurement's bearing std.")

    _method = one_of("method", TRACKER_METHODS, "method")
    _after_stale = not_below("lost_after_s", "stale_after_s")


#: m, the step of a degE7 latitude on the wire (GLOBAL_POSITION_INT lat/lon): the UAV
#: position the companion fuses from is rounded to it. A longitude step is this times
#: cos(latitude), so the latitude step bounds both axes.
DEGE7_STEP_M = math.radians(1e-7) * 6_378_137.0


def uav_position_variance(radar: RadarModel) -> float:
    """Per-axis variance of the reported UAV position error that is new at each radar
    measurement: uniform degE7 rounding (``step^2 / 12``) plus the navigation noise."""
    return DEGE7_STEP_M**2 / 12.0 + radar.uav_position_std_m**2


def slant_to_ground(s: float, var_s: float, h: float, var_h: float) -> tuple[float, float]:
    """Ground range ``g = sqrt(s^2 - h^2)`` of slant range ``s`` from height ``h``, and its
    variance; finite and ``g >= 0`` for every geometry.

    Works on ``u = g^2 = s^2 - h^2``, whose variance to first order is
    ``var_u = 4 (s^2 var_s + h^2 var_h)`` and well behaved overhead. ``g`` is
    ``sqrt(max(u, 0))`` (a negative ``u`` is noise: the target is under the UAV) and
    ``var_g = var_u / (4 g^2 + 2 sd_u)``: far out the linearised
    ``(s^2 var_s + h^2 var_h) / g^2``; overhead, where that diverges, ``sd_u / 2``,
    the spread of ``sqrt(u)`` for ``u`` within a std of 0.
    """
    u = s * s - h * h
    var_u = 4.0 * (s * s * var_s + h * h * var_h)
    g = math.sqrt(max(u, 0.0))
    den = 4.0 * g * g + 2.0 * math.sqrt(var_u)
    var_g = var_u / den if den > 0.0 else 0.0
    return g, var_g


def polar_to_position(r: float, b: float, r_cov: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Debiased (n, e) offset of a range/bearing measurement and its covariance.

    ``r_cov`` is diag(var_r, var_b). The mean of ``cos(b + w)`` for ``w ~ N(0, var_b)``
    is ``cos(b) exp(-var_b/2)``; dividing by that factor removes the conversion bias.
    The covariance is the first-order one, ``J R J^T``, at the debiased point.
    """
    # Bearing variance capped at 1 rad^2: beyond it the bearing says nothing and the
    # debiasing factor would overflow.
    lam = math.exp(0.5 * min(float(r_cov[1, 1]), 1.0))
    c, s = math.cos(b), math.sin(b)
    rr = r * lam
    jac = np.array([[c, -rr * s], [s, rr * c]])
    return rr * np.array([c, s]), jac @ r_cov @ jac.T


#: Model matrices by time step: the filter predicts over the radar period and its
#: estimates over the few offsets of the decision instants from it, again and again.
_MODEL_CACHE_SIZE = 64
_model_cache: dict[tuple[float, float], tuple[FloatArray, FloatArray]] = {}


def _cv_model(dt: float, q: float) -> tuple[FloatArray, FloatArray]:
    """(A, Q) of the constant-velocity model over ``dt`` (:func:`cv_transition`,
    :func:`cv_process_noise`), memoised; read-only arrays, shared between callers."""
    key = (dt, q)
    model = _model_cache.get(key)
    if model is None:
        a, qm = cv_transition(dt), cv_process_noise(dt, q)
        a.flags.writeable = False
        qm.flags.writeable = False
        if len(_model_cache) >= _MODEL_CACHE_SIZE:
            _model_cache.clear()
        model = _model_cache[key] = (a, qm)
    return model


def _residual(z: FloatArray, hx: FloatArray) -> FloatArray:
    y = z - hx
    y[1, 0] = wrap_pi(float(y[1, 0]))
    return y


class RadarTargetTracker:
    """Gaussian belief of the target state (n, e, vn, ve), updated from radar."""

    def __init__(
        self, config: TrackerConfig | None = None, radar: RadarModel | None = None
    ) -> None:
        self.config = config or TrackerConfig()
        self.radar = radar or RadarModel()
        self._kf: ExtendedKalmanFilter | None = None
        self._time = 0.0
        self._last_measurement_time = -math.inf
        self.updates = 0
        self.rejected = 0

    @property
    def initialised(self) -> bool:
        return self._kf is not None

    @property
    def last_measurement_time(self) -> float:
        return self._last_measurement_time

    def reset(self) -> None:
        """Forget the track (e.g. after an autopilot clock restart)."""
        self._kf = None
        self._last_measurement_time = -math.inf

    def _ground(self, m: RadarMeasurement) -> tuple[float, FloatArray, float] | None:
        """The measurement on the ground: (ground range, diag(var_r, var_b), the extra
        cross-range variance of a converted slant range), or None if it cannot be fused
        (a slant range without a height).

        Stds are the measurement's own or the radar model's (6), proportional to the
        measured range (the slant range for a slant radar), floored by the tracker's.
        A converted ground range ``g`` of variance ``var_g`` places the target
        ``g sin(db)`` across the bearing, of variance ``(g^2 + var_g) var_b``: the
        ``var_g var_b`` part is returned (it keeps R regular straight overhead).
        """
        sr, sp = measurement_std(m.range, self.radar.sigma_r, self.radar.sigma_phi)
        if m.range_std > 0.0:
            sr = m.range_std
        if m.bearing_std > 0.0:
            sp = m.bearing_std
        sr = max(sr, self.config.min_std_range)
        sp = max(sp, self.config.min_std_bearing)
        if not m.slant:
            return m.range, np.diag([sr * sr, sp * sp]), 0.0
        if not math.isfinite(m.height):
            return None
        g, var_g = slant_to_ground(m.range, sr * sr, m.height, self.radar.uav_height_std_m**2)
        var_g = max(var_g, self.config.min_std_range**2)
        return g, np.diag([var_g, sp * sp]), var_g * sp * sp

    def update(self, m: RadarMeasurement, uav_position: FloatArray) -> bool:
        """Fuse one measurement taken from ``uav_position`` (n, e). False if rejected.

        Measurements older than the filter's time are rejected (the belief is kept
        at the latest measurement time; decisions predict a copy forward), and so is
        a slant range without the UAV's height.
        """
        if not (math.isfinite(m.range) and math.isfinite(m.bearing) and m.range >= 0.0):
            self.rejected += 1
            return False
        if self._kf is not None and m.time < self._time:
            self.rejected += 1
            return False
        ground = self._ground(m)
        if ground is None:
            self.rejected += 1
            return False
        g, r_cov, cross = ground
        uav = np.asarray(uav_position, dtype=float).reshape(2)
        if self._kf is None:
            pos, cov = self._converted(g, m.bearing, r_cov, cross)
            self._initialise(m.time, uav + pos, cov)
            return True
        kf = self._kf
        self._predict_to(m.time)
        if self.config.method == "ekf":
            self._update_ekf(kf, g, m.bearing, uav, r_cov,
                             uav_position_variance(self.radar), cross)
        else:
            pos, cov = self._converted(g, m.bearing, r_cov, cross)
            self._update_converted(kf, uav + pos, cov)
        kf.P = 0.5 * (kf.P + kf.P.T)
        self._last_measurement_time = m.time
        self.updates += 1
        return True

    def _converted(
        self, g: float, b: float, r_cov: FloatArray, cross: float
    ) -> tuple[FloatArray, FloatArray]:
        """Offset (n, e) of ground range ``g`` at bearing ``b`` from the reported UAV
        position, with its covariance: the conversion's (:func:`polar_to_position`),
        the extra cross-range variance, and the UAV position's own error (rounding and
        navigation noise, isotropic)."""
        pos, cov = polar_to_position(g, b, r_cov)
        if cross > 0.0:
            perp = np.array([-math.sin(b), math.cos(b)])
            cov = cov + cross * np.outer(perp, perp)
        return pos, cov + np.eye(2) * uav_position_variance(self.radar)

    @staticmethod
    def _update_ekf(
        kf: ExtendedKalmanFilter, g: float, b: float, uav: FloatArray, r_cov: FloatArray,
        uav_var: float, cross: float,
    ) -> None:
        """EKF update with the polar model (5), bearing residual wrapped. The isotropic
        UAV position variance and the cross-range one map into R through the polar
        Jacobian at the prediction: ``diag(uav_var, (uav_var + cross) / r^2)``."""

        def hx(x: FloatArray) -> FloatArray:
            return polar_measurement(x[:2, 0] - uav).reshape(2, 1)

        def jac(x: FloatArray) -> FloatArray:
            h = np.zeros((2, 4))
            h[:, :2] = polar_jacobian(x[:2, 0] - uav)
            return h

        rel = kf.x[:2, 0] - uav
        r2 = max(float(rel @ rel), 1e-6)
        r = r_cov + np.diag([uav_var, (uav_var + cross) / r2])
        z = np.array([[g], [wrap_pi(b)]])
        kf.update(z, jac, hx, R=r, residual=_residual)

    @staticmethod
    def _update_converted(kf: ExtendedKalmanFilter, z: FloatArray, cov: FloatArray) -> None:
        """Linear update on the measurement converted to a position ``z`` (n, e).

        The conversion is evaluated at the measurement itself, so no linearisation
        point can be wrong: the EKF's Jacobian at the predicted position fails when
        the prediction error is comparable to the range (the UAV over a turning
        target), and then diverges. The conversion is debiased (the mean of
        ``cos`` of a Gaussian bearing error is ``exp(-sigma^2/2)``).
        """
        h = np.zeros((2, 4))
        h[0, 0] = h[1, 1] = 1.0
        kf.update(z.reshape(2, 1), lambda _x: h, lambda x: h @ x, R=cov)

    def _initialise(self, t: float, pos: FloatArray, cov: FloatArray) -> None:
        p = np.zeros((4, 4))
        p[:2, :2] = cov + np.eye(2) * 1e-6
        p[2:, 2:] = np.eye(2) * self.config.init_speed_std**2
        kf = ExtendedKalmanFilter(dim_x=4, dim_z=2)
        kf.x = np.array([[pos[0]], [pos[1]], [0.0], [0.0]])
        kf.P = p
        self._kf = kf
        self._time = t
        self._last_measurement_time = t
        self.updates += 1

    def _predict_to(self, t: float) -> None:
        assert self._kf is not None
        dt = t - self._time
        if dt > 0.0:
            kf = self._kf
            kf.F, kf.Q = _cv_model(dt, self.config.accel_noise)
            kf.predict()
            kf.P = 0.5 * (kf.P + kf.P.T)
            self._time = t

    def estimate(self, t: float) -> TargetEstimate:
        """The belief predicted to time ``t`` (the filter itself is not advanced), with
        the navigation bias's variance on the position (it is in every measurement
        alike, so no update reduces it)."""
        if self._kf is None:
            raise EstimationError("no radar measurement yet")
        dt = max(0.0, t - self._time)
        a, q = _cv_model(dt, self.config.accel_noise)
        x = a @ self._kf.x[:, 0]
        p = a @ self._kf.P @ a.T + q
        p[:2, :2] += np.eye(2) * self.radar.uav_position_bias_std_m**2
        p = 0.5 * (p + p.T)
        stale = (t - self._last_measurement_time) > self.config.stale_after_s
        return TargetEstimate(time=t, mean=x, cov=p, stale=stale)

    def update_position(self, t: float, position: FloatArray, cov: FloatArray) -> bool:
        """Fuse a direct fix of the target's position (n, e) at time ``t`` with
        covariance ``cov`` (2x2): predict to ``t`` with (2)-(3), then the linear update
        with H = [I 0] (a GPS beacon on the target). Starts the track if there is none.
        False (rejected) for a non-finite fix or one older than the filter's time."""
        z = np.asarray(position, dtype=float).reshape(2)
        r = np.asarray(cov, dtype=float).reshape(2, 2)
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(r)) and math.isfinite(t)):
            self.rejected += 1
            return False
        if self._kf is None:
            self._initialise(t, z, r)
            return True
        if t < self._time:
            self.rejected += 1
            return False
        self._predict_to(t)
        self._update_converted(self._kf, z, r)
        self._kf.P = 0.5 * (self._kf.P + self._kf.P.T)
        self._last_measurement_time = t
        self.updates += 1
        return True
