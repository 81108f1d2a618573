"""The field config's ``radar`` (the radar model (6) and the UAV position's error) and
``tracker`` (the target filter's tuning and its update, by name from
:data:`~companion.estimation.updaters.UPDATERS`) sections."""

from __future__ import annotations

from pydantic import Field

from companion.estimation.updaters import UPDATERS
from companion.types import not_below, one_of, section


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

    _method = one_of("method", tuple(UPDATERS), "method")
    _after_stale = not_below("lost_after_s", "stale_after_s")
