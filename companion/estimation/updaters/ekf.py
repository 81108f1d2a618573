"""``ekf``: filterpy's ``ExtendedKalmanFilter`` update on the polar model (5) with the
bearing residual wrapped to (-pi, pi]; kept for comparison and far ranges."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from companion.estimation.updaters.base import Updater
from companion.maths.angles import wrap_pi
from companion.maths.models import polar_jacobian, polar_measurement
from companion.types import FloatArray


def _residual(z: FloatArray, hx: FloatArray) -> FloatArray:
    y = z - hx
    y[1, 0] = wrap_pi(float(y[1, 0]))
    return y


class EkfUpdater(Updater):
    """EKF update with the polar model (5), bearing residual wrapped. The isotropic UAV
    position variance and the cross-range one map into R through the polar Jacobian
    at the prediction: ``diag(uav_var, (uav_var + cross) / r^2)``."""

    name: ClassVar[str] = "ekf"

    def update(self, kf: ExtendedKalmanFilter, g: float, b: float, uav: FloatArray,
               r_cov: FloatArray, cross: float, uav_var: float) -> None:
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
