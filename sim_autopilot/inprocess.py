"""One run of the closed loop in-process: the sim's world and vehicle driven by the
companion's own guidance core, with every value passed through the same wire
encoders and decoders a MAVLink run uses (so the two agree for the same seed).

Per decision step k (autopilot time t = k T), in the order the lockstep sim
publishes: radar measurements due by t, zones in sensor range, the UAV position;
then the decision, the estimate (FOLLOW_TARGET) and the setpoints, applied with
ArduPlane GUIDED semantics (airspeed ramp, forced roll) while the world advances T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.guidance import GuidanceConfig, GuidanceCore
from companion.link.constants import MAV_CMD_GUIDED_CHANGE_SPEED
from companion.maths.models import clamp_control
from companion.telemetry import (
    airspeed_setpoint,
    attitude_target_fields,
    change_speed_params,
    follow_target_fields,
    follow_target_position,
    radar_from_fields,
    uav_state_from_global_position,
    zone_from_fields,
)
from sim_autopilot import telemetry as wire
from sim_autopilot.airframe import GuidedAirframe, mode_machine_for
from sim_autopilot.scenario import Scenario
from sim_autopilot.world import World


def guidance_config_for(
    scenario: Scenario, policy: str, base: GuidanceConfig | None = None
) -> GuidanceConfig:
    """The guidance config a campaign run uses: ``base`` (a field config's, or the
    defaults) with the scenario's vehicle limits, the given policy, and — when no
    base is given — the scenario's radar model and obstacle sensor range."""
    from dataclasses import replace

    from companion.guidance import RadarModel

    if base is None:
        base = GuidanceConfig(
            radar=RadarModel(scenario.radar.sigma_r, scenario.radar.sigma_phi),
            sensor_range=scenario.obstacle_detection_range_m,
        )
    return replace(base, policy=policy, limits=scenario.uav.limits.to_limits())


@dataclass
class RunResult:
    """Per-run metrics (design section 7) and the traces the plots draw."""

    run: int
    seed: int
    policy: str
    metrics: dict[str, float | int]
    times: list[float] = field(default_factory=list)
    distance_errors: list[float] = field(default_factory=list)
    decision_times: list[float] = field(default_factory=list)
    waypoints: list[tuple[float, float]] = field(default_factory=list)
    targets: list[tuple[float, float]] = field(default_factory=list)
    estimates: list[tuple[float, float]] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    zones: list[dict[str, Any]] = field(default_factory=list)


def run_one(
    scenario: Scenario,
    policy: str,
    seed: int,
    config: GuidanceConfig | None = None,
    *,
    run: int = 0,
    physics_rate_hz: float = 50.0,
) -> RunResult:
    """Fly one run of ``scenario`` with ``policy`` from ``seed``."""
    cfg = guidance_config_for(scenario, policy, config)
    world = World(scenario, seed, physics_rate_hz)
    modes = mode_machine_for(world, scenario.uav.speed)
    airframe = GuidedAirframe(world, modes)
    core = GuidanceCore(cfg)
    frame = scenario.origin.frame
    alt = scenario.uav.altitude_m
    period = cfg.decision_period
    radar_period = scenario.radar.period_s
    n_steps = math.floor(scenario.duration_s / period + 1e-9)
    next_radar = 0.0
    lim = cfg.limits
    res = RunResult(run, seed, policy, {})
    for k in range(n_steps):
        t = round(k * period, 9)
        ms = round(t * 1000)
        # Radar measurements due by t (taken at their own instants within the last step).
        while next_radar <= t + 1e-9:
            if next_radar < t - 1e-9:
                next_radar = t  # (radar slower than physics start-up: align)
            meas = radar_from_fields(wire.radar_target_measurement(world.radar_measurement()))
            _, uav_m, _ = uav_state_from_global_position(
                wire.global_position_int(world.uav, frame, ms, alt), frame
            )
            core.on_radar(meas, uav_m)
            next_radar = round(next_radar + radar_period, 9)
        zones = [zone_from_fields(wire.no_fly_zone(z, frame, t), frame)[0]
                 for z in world.reported_zones()]
        _, uav, _ = uav_state_from_global_position(
            wire.global_position_int(world.uav, frame, ms, alt), frame
        )
        world.record_waypoint()
        decision = core.decide(t, uav, zones)
        estimate = core.estimate(t)
        if estimate is not None:
            ft = follow_target_fields(estimate, frame, ms, 0.0)
            _, en, ee = follow_target_position(ft, frame)
            world.record_estimate(t, en, ee)
            res.estimates.append((en, ee))
            res.times.append(t)
        world.metrics.decision_times.append(decision.solve_time)
        res.modes.append(decision.mode)
        # Setpoints as the companion sends them, handled by the sim's GUIDED mode.
        control = clamp_control(decision.control, lim)
        params = change_speed_params(
            airspeed_setpoint(uav, control.accel, lim, period), control.accel
        )
        modes.command(MAV_CMD_GUIDED_CHANGE_SPEED, params, t)
        modes.set_attitude_target(attitude_target_fields(control.bank, ms), t)
        airframe.advance_to(round(t + period, 9))
    m = world.metrics
    res.metrics = m.per_run()
    res.distance_errors = list(m.distance_errors)
    res.decision_times = list(m.decision_times)
    res.waypoints = [(n, e) for _, n, e in m.waypoints]
    res.targets = [(n, e) for _, n, e in m.targets]
    res.zones = [
        {"north": z.north, "east": z.east, "r_nofly": z.r_nofly, "r_danger": z.r_danger,
         "vel_north": z.vel_north, "vel_east": z.vel_east, "minor_ratio": z.minor_ratio,
         "orientation": z.orientation}
        for z in world.zones
    ]
    return res


def metrics_close(a: dict[str, float | int], b: dict[str, float | int], tol: float = 1e-6) -> bool:
    """Per-run metrics equal (decision times aside) within ``tol`` (relative on floats)."""
    for key in ("mean_distance_error_m", "danger_waypoints", "nofly_waypoints",
                "min_nofly_clearance_m"):
        x, y = float(a[key]), float(b[key])
        if not np.isclose(x, y, rtol=tol, atol=tol):
            return False
    return True
