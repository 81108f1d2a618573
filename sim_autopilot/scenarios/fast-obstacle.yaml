# A fast obstacle (traffic given a protection radius, say): a zone flies west along the
# target's road at 70 m/s, head-on to the UAV that shadows the target eastwards. Once
# it is in sensor range it is seconds away: the test of an escape that looks ahead.
# Closing at about 85 m/s, its danger boundary (150 m) reaches the UAV about 4 s after
# detection (500 m), too soon to get out of its way, but the no-fly zone (80 m) can be
# dodged: judge a policy by its continuous clearances, since the zone crosses the UAV
# between two waypoints.
name: fast-obstacle
description: A zone closes head-on on the UAV at 70 m/s along the target's road.
duration_s: 80
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
uav:
  north: -200
  east: -100
  speed: 20
  heading_deg: 90
  altitude_m: 120
  limits: {speed_min: 12, speed_max: 30, accel_max: 3, bank_max_deg: 35}
target:
  north: 0
  east: 0
  vel_north: 0
  vel_east: 15
  accel_noise_std: 0.05
radar: {sigma_r: 0.01, sigma_phi: 0.0001, period_s: 1.0}
obstacle_detection_range_m: 500
obstacles:
  # at 70 m/s west it meets the target (and the UAV over it) at about t = 40 s
  - {north: 0, east: 3400, r_nofly: 80, r_danger: 150, vel_north: 0, vel_east: -70}
randomize:
  uav_position_std_m: 50
  obstacle_position_std_m: 40
# The sim autopilot's ArduPlane parameters, matching the vehicle above (paper model (1)):
# the airspeed envelope is uav.limits.speed_min..speed_max, the roll limit bank_max_deg,
# the cruise airspeed the start speed. STALL_PREVENTION is 0 because model (1) has no
# stall prevention: with ArduPlane's default (1) the bank would be capped by the load
# factor at low airspeed, which the paper's vehicle never is.
autopilot_params:
  AIRSPEED_MIN: 12
  AIRSPEED_MAX: 30
  AIRSPEED_CRUISE: 20
  ROLL_LIMIT_DEG: 35
  STALL_PREVENTION: 0
