# A fence-polygon scenario: the target's road runs through an exclusion polygon (a
# no-fly area as a ground station draws one), and an inclusion polygon (the flying
# area) fences the whole encounter in. Local NED metres from the origin (north, east).
# With --fence the sim serves both as fence polygons (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*);
# the campaign uses them directly. The obstacle sensor never reports polygons.
name: polygon
description: Target drives a road through an exclusion polygon inside an inclusion fence.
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
  path: [[0, 0], [0, 1500], [150, 2400]]
  speed: 15
radar: {sigma_r: 0.01, sigma_phi: 0.0001, period_s: 1.0}
obstacle_detection_range_m: 500
obstacles:
  # The no-fly polygon astride the road; its danger zone is it grown by 60 m.
  - polygon: [[-140, 1050], [90, 980], [160, 1240], [-20, 1380], [-170, 1230]]
    danger_margin_m: 60
  # The flying area: outside is no-fly; the danger band is the 50 m inside its edge.
  # Its south corner leaves a narrow way round the polygon's south side.
  - polygon: [[-420, -450], [420, -450], [440, 1200], [600, 2700], [-300, 2700],
              [-340, 1200]]
    danger_margin_m: 50
    inclusion: true
randomize:
  uav_position_std_m: 40
  obstacle_position_std_m: 30
# The sim autopilot's ArduPlane parameters, matching the vehicle above (paper model (1)):
# the airspeed envelope is uav.limits.speed_min..speed_max, the roll limit bank_max_deg,
# the cruise airspeed the start speed, no stall prevention (model (1) has none). The
# fence stays disabled (ArduPlane's FENCE_ENABLE default, 0): the polygons are served for
# the companion to keep out of, and no fence action takes the aircraft away from it.
autopilot_params:
  AIRSPEED_MIN: 12
  AIRSPEED_MAX: 30
  AIRSPEED_CRUISE: 20
  ROLL_LIMIT_DEG: 35
  STALL_PREVENTION: 0
