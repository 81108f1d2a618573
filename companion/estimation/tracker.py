"""The target filter (:class:`RadarTargetTracker`): the constant-velocity model
(2)-(3) predicted between measurements, each measurement fused by the update
``tracker.method`` names (:data:`~companion.estimation.updaters.UPDATERS`)."""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from companion.errors import EstimationError
from companion.estimation.conversion import slant_to_ground, uav_position_variance
from companion.estimation.settings import RadarModel, TrackerConfig
from companion.estimation.updaters import UPDATERS
from companion.estimation.updaters.converted import converted_position, position_update
from companion.maths.models import cv_process_noise, cv_transition, measurement_std
from companion.types import FloatArray, RadarMeasurement, TargetEstimate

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



class RadarTargetTracker:
    """Gaussian belief of the target state (n, e, vn, ve), updated from radar."""

    def __init__(
        self, config: TrackerConfig | None = None, radar: RadarModel | None = None
    ) -> None:
        self.config = config or TrackerConfig()
        self.radar = radar or RadarModel()
        #: The measurement update ``tracker.method`` names.
        self.updater = UPDATERS[self.config.method]()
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
        uav_var = uav_position_variance(self.radar)
        if self._kf is None:
            pos, cov = converted_position(g, m.bearing, r_cov, cross, uav_var)
            self._initialise(m.time, uav + pos, cov)
            return True
        kf = self._kf
        self._predict_to(m.time)
        self.updater.update(kf, g, m.bearing, uav, r_cov, cross, uav_var)
        kf.P = 0.5 * (kf.P + kf.P.T)
        self._last_measurement_time = m.time
        self.updates += 1
        return True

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
        position_update(self._kf, z, r)
        self._kf.P = 0.5 * (self._kf.P + self._kf.P.T)
        self._last_measurement_time = t
        self.updates += 1
        return True
