# Field configuration of the companion (`companion --mavlink URL --config field-config.yaml`).
# Every key is optional: the values below are the defaults. Unknown keys are errors.
# Units: SI (m, s, m/s, rad) except where a key ends in _deg. See docs/field-config.md.

mavlink:
  url: null                  # link to the autopilot, as pymavlink spells it:
                             # udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT,
                             # /dev/ttyAMA0,921600. The --mavlink flag overrides it.
  system_id: null            # the vehicle's system id (the companion speaks as the same
                             # system); null = learn it from the autopilot's stream. Pin it
                             # in the field (docs/reliability.md, threat model)
  peer: null                 # udpin only: HOST:PORT of the autopilot or router, the only
                             # address listened to and answered; null = the autopilot's
  component_id: 191          # our component id (MAV_COMP_ID_ONBOARD_COMPUTER)
  autopilot_component: 1     # the autopilot's component id within the vehicle's system
  signing:
    key_file: null           # MAVLink 2 signing key: one line, 64 hex digits or a passphrase
                             # (SHA-256 hashed, as MAVProxy's `signing setup`); chmod 600
    require: false           # reject unsigned / wrongly signed input (needs key_file)
  stream_rate_hz: 10.0       # rate requested (MAV_CMD_SET_MESSAGE_INTERVAL) for
                             # GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD and WIND
  link_timeout_s: 3.0        # no autopilot HEARTBEAT for this long: the link is lost and
                             # nothing is commanded until it is back
  home_wait_s: 2.0           # without `origin`, wait this long for HOME_POSITION before
                             # taking the first position as the local origin

vehicle:                     # bounds of the kinematic model; every command is clamped to them
  speed_min: 12.0            # m/s ground speed
  speed_max: 30.0            # m/s ground speed
  accel_max: 3.0             # m/s^2 forward acceleration
  bank_max_deg: 35.0         # deg; keep at or below the autopilot's ROLL_LIMIT_DEG

radar:                       # radar model (eq. 6): std proportional to range
  sigma_r: 0.01              # range std per metre of range
  sigma_phi: 0.0001          # bearing std (rad) per metre of range
  r_floor: 5.0               # m, range floor of the Fisher information (UAV above the target)
  uav_position_std_m: 0.2    # m, GNSS noise of our own position between radar fixes (in R)
  uav_position_bias_std_m: 0.0  # m, GNSS bias (in every estimate); 0: navigation frame
  uav_height_std_m: 1.0      # m, height above the target's ground (slant ranges)

guidance:
  policy: hierarchical       # none | penalty | hierarchical | constrained
  decision_period_s: 1.0     # T, s (autopilot clock; a whole number of ms)
  horizon: 5                 # H, decisions looked ahead
  sensor_range_m: 500.0      # r^D: zones farther than this are ignored by the policy
  starts: 2                  # optimiser starts per decision (warm start + primitives)
  max_iter: 30               # optimiser iterations per start
  margin_m: 15.0             # m added to every danger boundary by every avoidance policy
                             # (penalty, hierarchical, constrained); 0 = the paper's
  shield: true               # check every bank against ArduPlane's own fallback first
  backup_margin_m: 25.0      # m, the checked fallback stays this far out of danger
  objective: d-optimal       # d-optimal (12) | a-optimal (-log sum tr G^-1) | belief
                             # ((12) from G_0 = P^-1, the belief's position information)
  model: exact               # exact (bank and acceleration held over each step) | paper
                             # (model (1) as printed: a bank acts one step late)
  solver: compiled           # compiled (numba; slsqp without it) | slsqp (scipy) | box-sqp
  penalty:                   # penalty policy (15)-(16)
    alpha: 16.0              # weight of the obstacle penalty against log f_tracking
    c1: 1.0                  # penalty while the velocity is in the collision cone near a zone
    c2: 4.0                  # penalty inside a danger zone
    scale: 100.0             # m, distance scale of the penalty
  hierarchical:              # hierarchical policy (17)-(19)
    escape: two-step         # two-step (the paper's (19)) | look-ahead (max-min clearance)
    hysteresis_s: 4.0        # s the cone must be clear before tracking resumes (meanwhile
                             # only tracking controls that stay out of the cones); 0 = paper
  constrained:               # constrained policy
    subpoints: 4             # points constrained on the arc flown over each step; 0 = none
    escape: look-ahead       # when infeasible or inside a zone: look-ahead | two-step

tracker:                     # target filter
  accel_noise: 0.5           # m/s^2, white-acceleration process noise q
  init_speed_std: 20.0       # m/s, velocity prior at the first measurement
  stale_after_s: 5.0         # radar silent this long: mode COAST (steers on the prediction)
  lost_after_s: 15.0         # radar silent this long: mode IDLE, wings level at speed
  method: converted          # converted (linear Kalman filter on converted measurements)
                             # | ekf (extended Kalman filter on range/bearing)
  min_std_range: 0.05        # m, floor on a measurement's range std
  min_std_bearing: 0.0001    # rad, floor on a measurement's bearing std

obstacles:
  adsb_protection_radius_m: 150.0  # no-fly radius around ADS-B traffic
  adsb_danger_radius_m: 300.0      # danger radius around ADS-B traffic
  use_adsb: true             # treat ADSB_VEHICLE reports as moving zones
  use_fence: true            # download the fence: exclusion circles and polygons become
                             # static no-fly zones, inclusion polygons/circles a boundary
  fence_danger_buffer_m: 70.0  # m, danger band of a fence zone (exclusions grown by it,
                             # an inclusion fence's band this far inside its edge)
  adsb_vertical_band_m: null # m: ignore ADS-B traffic further above/below us (null: all)
  adsb_receiver_sysids: []   # system ids of ADS-B receivers taken besides the vehicle's
  zone_timeout_s: 5.0        # a reported zone (NO_FLY_ZONE, ADS-B) not refreshed this long
                             # is unseen: predicted, grown, dropped only out of reach
  unseen_growth_mps: 3.0     # m/s an unseen zone's boundaries grow since its last report

setpoints:
  bank_resend_hz: 10.0       # re-send the bank setpoint this often between decisions (>= 5;
                             # ArduPlane drops a forced roll after 3 s)
  max_hold_s: 2.5            # stop re-sending a setpoint this long after the next decision
                             # was due (then the autopilot's own timeout takes over)

fallback:
  reposition: true           # keep ArduPlane's guided waypoint (DO_REPOSITION) on a safe
                             # loiter point near the target, clear of every danger zone;
                             # on target lost, release the bank and loiter there
  loiter_radius_m: 80.0      # the autopilot's WP_LOITER_RAD (4.1 ignores DO_REPOSITION's)
  altitude_m: null           # AMSL m every loiter point carries; null = the altitude
                             # at the GUIDED hand-over, held (never the current one)

origin: null                 # local NED origin {lat_deg, lon_deg, alt_m}; null = the
                             # autopilot's HOME_POSITION, else its first position
# origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}

logging:
  dir: logs                  # run logs go to <dir>/<UTC timestamp>/ (relative to the cwd)
  level: INFO                # DEBUG | INFO | WARNING | ERROR (-v forces DEBUG)
  tlog: true                 # write the MAVLink traffic as <run>/mavlink.tlog
  decisions: true            # write <run>/decisions.jsonl, one line per decision
  status_interval_s: 5.0     # without a terminal, log the status line this often

target:
  source: radar              # radar | beacon: also fuse the target's own GPS position,
                             # GLOBAL_POSITION_INT or FOLLOW_TARGET from beacon_system_id
                             # (as ArduPilot's Follow mode takes it; radar still fused)
  beacon_system_id: null     # the beacon's MAVLink system id (FOLL_SYSID); needed with
                             # source: beacon, never the vehicle's own
  beacon_component: null     # the beacon's component id; null = any
  beacon_std_m: 5.0          # m, std of its position per axis (the messages carry none)
  beacon_declared_cov: false # take FOLLOW_TARGET position_cov[0:2] as north/east variances
