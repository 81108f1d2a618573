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
are the field config's ``radar`` and ``tracker`` sections (:mod:`.settings`); the
conversions of a measurement are in :mod:`.conversion`; each update is an
:class:`~companion.estimation.updaters.base.Updater` in its own module of
:mod:`.updaters` (``UPDATERS``, by ``tracker.method``); :mod:`.tracker` runs the filter.
"""

from companion.estimation.settings import RadarModel, TrackerConfig
from companion.estimation.tracker import RadarTargetTracker

__all__ = ["RadarModel", "RadarTargetTracker", "TrackerConfig"]
