# The UAV starts inside a danger zone (but outside its no-fly zone), between itself and
# the target: the first decisions must get it out before tracking resumes. The start
# is 100 m from the centre, so every randomized start (relative std about 14 m) lies
# between the no-fly (50 m) and the danger (170 m) boundaries.
name: start-inside
description: The UAV starts inside a danger zone, outside its no-fly zone.
duration_s: 90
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
  - {north: -120, east: -40, r_nofly: 50, r_danger: 170}
randomize:
  uav_position_std_m: 10
  obstacle_position_std_m: 10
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
