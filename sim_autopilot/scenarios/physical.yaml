# The paper's world made physical: the UAV flies 120 m above the road (the radar measures
# the slant range; the reported position carries GNSS error) with ArduPlane's
# roll controller and TECS-like airspeed response (uav.response: arduplane), in a 5 m/s
# wind with gusts, and cannot fly as slowly as the target (AIRSPEED_MIN 18 m/s against
# the target's 15 m/s). The target drives a road east, then turns north-east at a bend;
# one no-fly zone sits astride the road after the bend, so a tracker that ignores it
# flies into it.
name: physical
description: ArduPlane-like roll and speed response, 5 m/s wind, 120 m altitude, UAV faster than its target, a zone astride the road after a bend.
duration_s: 150
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
uav:
  north: -150
  east: -250
  speed: 20
  heading_deg: 90
  altitude_m: 120
  limits: {speed_min: 18, speed_max: 30, accel_max: 2, bank_max_deg: 35}
  dynamics: kinematic
  response: arduplane
target:
  path: [[0, 0], [0, 1000], [700, 1700], [700, 3200]]
  speed: 15
radar: {sigma_r: 0.01, sigma_phi: 0.0001, period_s: 1.0, geometry: slant}
navigation: {white_std_m: 1.0, bias_std_m: 1.5, bias_tau_s: 60}
wind: {speed_mps: 5, from_deg: 240, gust_std_mps: 0.5}
obstacle_detection_range_m: 500
obstacles:
  - {north: 350, east: 1350, r_nofly: 60, r_danger: 120}
randomize:
  uav_position_std_m: 50
  obstacle_position_std_m: 20
# ArduPlane's parameters for this airframe: the airspeed envelope and roll limit of
# uav.limits; cruise at the start airspeed; stall prevention on (ArduPlane's default:
# the bank is capped by the load factor near AIRSPEED_MIN). Roll: RLL2SRV_TCONST at
# ArduPlane's 0.5 s, and a 45 deg/s roll-rate limit (ArduPlane's default RLL2SRV_RMAX is
# 0, no limit; a large airframe rolls no faster). TECS at its defaults.
autopilot_params:
  AIRSPEED_MIN: 18
  AIRSPEED_MAX: 30
  AIRSPEED_CRUISE: 20
  ROLL_LIMIT_DEG: 35
  STALL_PREVENTION: 1
  RLL2SRV_TCONST: 0.5
  RLL2SRV_RMAX: 45
  TECS_TIME_CONST: 5
  TECS_CLMB_MAX: 5
  TECS_SINK_MIN: 2
  WP_LOITER_RAD: 80  # ArduPlane SITL plane.parm; the firmware default is 60
