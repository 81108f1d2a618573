"""The tracker's measurement update as a component: one :class:`Updater` subclass per
way of fusing a range/bearing measurement into the Kalman filter
(``tracker.method``, :data:`companion.estimation.updaters.UPDATERS`)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

from filterpy.kalman import ExtendedKalmanFilter

from companion.types import FloatArray


class Updater(ABC):
    """Fuses one measurement, already on the ground, into the predicted filter."""

    #: The ``tracker.method`` that selects this update.
    name: ClassVar[str]

    @abstractmethod
    def update(self, kf: ExtendedKalmanFilter, g: float, b: float, uav: FloatArray,
               r_cov: FloatArray, cross: float, uav_var: float) -> None:
        """Update ``kf`` (predicted to the measurement's time) with ground range ``g``
        and bearing ``b`` taken from the reported UAV position ``uav`` (n, e): ``r_cov``
        is diag(var_r, var_b), ``cross`` the extra cross-range variance of a converted
        slant range, ``uav_var`` the per-axis variance of the UAV position's error."""
