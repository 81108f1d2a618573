"""``converted`` (the default): the measurement converted to a debiased position, with
its covariance through the Jacobian of the conversion *at the measurement*, fused
linearly. Nothing is linearised about the prediction, so the update stays sound when
the prediction error is comparable to the range (docs/algorithm.md)."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from companion.estimation.conversion import polar_to_position
from companion.estimation.updaters.base import Updater
from companion.types import FloatArray


def converted_position(g: float, b: float, r_cov: FloatArray, cross: float,
                       uav_var: float) -> tuple[FloatArray, FloatArray]:
    """Offset (n, e) of ground range ``g`` at bearing ``b`` from the reported UAV
    position, with its covariance: the conversion's (:func:`polar_to_position`),
    the extra cross-range variance, and the UAV position's own error (rounding and
    navigation noise, isotropic)."""
    pos, cov = polar_to_position(g, b, r_cov)
    if cross > 0.0:
        perp = np.array([-math.sin(b), math.cos(b)])
        cov = cov + cross * np.outer(perp, perp)
    return pos, cov + np.eye(2) * uav_var


def position_update(kf: ExtendedKalmanFilter, z: FloatArray, cov: FloatArray) -> None:
    """Linear update on a position ``z`` (n, e) of covariance ``cov``: H = [I 0].

    The conversion is evaluated at the measurement itself, so no linearisation
    point can be wrong: the EKF's Jacobian at the predicted position fails when
    the prediction error is comparable to the range (the UAV over a turning
    target), and then diverges. The conversion is debiased (the mean of
    ``cos`` of a Gaussian bearing error is ``exp(-sigma^2/2)``).
    """
    h = np.zeros((2, 4))
    h[0, 0] = h[1, 1] = 1.0
    kf.update(z.reshape(2, 1), lambda _x: h, lambda x: h @ x, R=cov)


class ConvertedUpdater(Updater):
    """The converted-measurement update."""

    name: ClassVar[str] = "converted"

    def update(self, kf: ExtendedKalmanFilter, g: float, b: float, uav: FloatArray,
               r_cov: FloatArray, cross: float, uav_var: float) -> None:
        pos, cov = converted_position(g, b, r_cov, cross, uav_var)
        position_update(kf, uav + pos, cov)
