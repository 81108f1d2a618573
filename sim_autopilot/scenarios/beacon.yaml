# The reference scenario with a GPS beacon on the target instead of the radar: the
# target sends its own GNSS position (GLOBAL_POSITION_INT from system 42, as a
# target of ArduPilot's Follow mode does) once a second with 5 m of white noise per
# axis, on a clock that booted an hour before the autopilot's; the radar is silent.
# The companion runs with target.source: beacon. A position fix of constant noise
# carries the same information wherever the UAV is, so the guidance steers by the
# radar model's Fisher information (docs/algorithm.md, "Tracking from a GPS beacon").
name: beacon
description: Ground target with a GPS beacon (5 m, 1 Hz; no radar) drives east at 15 m/s under a no-fly zone astride its road.
duration_s: 150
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
  beacon: {sysid: 42, rate_hz: 1.0, std_m: 5.0, clock_offset_s: 3600.25, radar: false}
radar:                 # the guidance's sensor model (the radar itself is silent)
  sigma_r: 0.01
  sigma_phi: 0.0001
  period_s: 1.0
obstacle_detection_range_m: 500
obstacles:
  - {north: 0, east: 1200, r_nofly: 80, r_danger: 150}
randomize:
  uav_position_std_m: 50
  obstacle_position_std_m: 60
# The sim autopilot's ArduPlane parameters, matching the vehicle above (as reference.yaml).
autopilot_params:
  AIRSPEED_MIN: 12
  AIRSPEED_MAX: 30
  AIRSPEED_CRUISE: 20
  ROLL_LIMIT_DEG: 35
  STALL_PREVENTION: 0
