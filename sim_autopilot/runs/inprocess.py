"""One run of the closed loop in-process: the sim's world and GUIDED autopilot driven by
the companion's own decision loop, through :class:`SimVehicle`, a vehicle port that
rounds every value as the wire does (degE7, mm, cm/s, float32) by passing it through
the same MAVLink encoders and decoders, so an in-process run and a lockstep MAVLink
run of the same seed agree.

Per decision step the :class:`~sim_autopilot.runs.schedule.DecisionSchedule` publishes the
radar, the zones and the position; :class:`~companion.loop.DecisionLoop` decides and
commands; the setpoints are applied with ArduPlane GUIDED semantics (airspeed ramp,
forced roll) while the world advances T.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from companion.decision_log import DecisionRecord, zone_to_json
from companion.guidance import GuidanceConfig
from companion.guidance.backup import BackupModel, RollModel
from companion.guidance.fallback import FallbackSettings
from companion.guidance.shield import FELL_BACK, OVERRIDDEN
from companion.loop import DecisionLoop
from companion.mavlink import constants as mc
from companion.mavlink.beacon import BeaconFixes
from companion.mavlink.messages import (
    attitude_target_fields,
    change_speed_params,
    follow_target_fields,
    follow_target_position,
    global_position_int,
    no_fly_zone,
    radar_from_fields,
    radar_target_measurement,
    uav_state_from_global_position,
    wind_vector,
    zone_from_fields,
)
from companion.mavlink.outbox import reposition_params
from companion.step import DecisionStep
from companion.types import RadarMeasurement, TargetEstimate, UAVState, VehicleLimits, Zone
from companion.vehicle.fixes import Fix, merge_fixes
from companion.vehicle.history import StateSample
from companion.vehicle.port import Authority, Severity, Snapshot, VehiclePort
from companion.vehicle.radar import RadarFix
from sim_autopilot.autopilot.modes import LOITER_RADIUS_DEFAULT, GuidedModeMachine
from sim_autopilot.autopilot.params import autopilot_params
from sim_autopilot.mavlink.autopilot_reports import wind_fields
from sim_autopilot.runs.schedule import DecisionSchedule
from sim_autopilot.runs.silence import SilenceOutcome, fly_silent
from sim_autopilot.world.airframe import GuidedAirframe, mode_machine_for
from sim_autopilot.world.beacon import BeaconPlayer, target_settings
from sim_autopilot.world.nav_error import radar_model_for
from sim_autopilot.world.scenario import Scenario
from sim_autopilot.world.scoring import NEES_AFTER_S, bank_reversals, position_nees
from sim_autopilot.world.world import World

__all__ = ["RunResult", "SimVehicle", "backup_model_for", "guidance_config_for",
           "metrics_close", "run_one"]


def guidance_config_for(
    scenario: Scenario, policy: str, base: GuidanceConfig | None = None
) -> GuidanceConfig:
    """The guidance config a campaign run uses: ``base`` (a field config's, or the
    defaults) with the scenario's vehicle limits and radar model (the sensor the sim
    plays, its navigation error included: as the MAVLink runs' scenario overrides
    give it), the given policy, and — when no base is given — the scenario's obstacle
    sensor range and its autopilot's WP_LOITER_RAD as the fallback's loiter radius (the
    radius ArduPlane 4.1 circles the loiter point at, whatever DO_REPOSITION says)."""
    if base is None:
        base = GuidanceConfig().with_guidance(
            sensor_range_m=scenario.obstacle_detection_range_m)
        radius = abs(autopilot_params(scenario.autopilot_overrides()).value("WP_LOITER_RAD"))
        base = replace(base, fallback=replace(
            base.fallback, loiter_radius_m=radius if radius > 1.0 else LOITER_RADIUS_DEFAULT))
    return replace(base.with_guidance(policy=policy), limits=scenario.uav.limits.to_limits(),
                   radar=radar_model_for(scenario))


class SimVehicle(VehiclePort):
    """The vehicle port over the simulated world, quantised like the wire.

    The sim side publishes into it (:class:`~sim_autopilot.runs.schedule.Publisher`); the
    decision loop reads it and commands the world's GUIDED mode machine.
    """

    def __init__(self, world: World, modes: GuidedModeMachine, *,
                 loiter_radius_m: float = FallbackSettings().loiter_radius_m) -> None:
        self.world = world
        self.modes = modes
        self.frame = world.scenario.origin.frame
        self.altitude = world.scenario.uav.altitude_m
        self.loiter_radius_m = loiter_radius_m  # sent with each loiter point, as the wire
        self._fixes: list[RadarFix] = []
        self._zones: tuple[Zone, ...] = ()
        self._sample: StateSample | None = None
        self.estimates: list[tuple[float, float, float]] = []  # (t, north, east) reported
        #: (sim time, message) of every command the autopilot received from the companion.
        self.commands: list[tuple[float, str]] = []
        self.status: list[str] = []
        spec = world.scenario.target.beacon
        self._beacon = None if spec is None else (BeaconPlayer(world, spec),
                                                  BeaconFixes(target_settings(spec)))
        self._radar_on = spec is None or spec.radar

    # -- the quantising adapter -------------------------------------------------------

    def _ms(self) -> int:
        return round(self.world.time * 1000.0)

    def _uav(self) -> UAVState:
        """The position as GLOBAL_POSITION_INT reports it: with the navigation error."""
        fields = global_position_int(self.world.reported_uav, self.frame, self._ms(),
                                     self.altitude)
        return uav_state_from_global_position(fields, self.frame)[1]

    # -- the sim side -----------------------------------------------------------------

    def publish_radar(self, measurement: RadarMeasurement) -> None:
        if not self._radar_on:
            return  # a beacon-only scenario: the radar is silent
        fields = radar_target_measurement(measurement)
        meas = radar_from_fields(fields)
        if meas.slant:  # the height above the target's ground, as RadarQueue.take adds it
            meas = replace(meas, height=self.altitude)
        self._fixes.append(RadarFix(int(fields["time_usec"]), meas, self._uav()))

    def publish_zones(self, zones: Sequence[Zone]) -> None:
        t = self.world.time
        self._zones = (*(zone_from_fields(no_fly_zone(z, self.frame, t), self.frame)[0]
                         for z in zones), *self.world.fence_polygons())

    def publish_position(self) -> None:
        self._publish_beacon()
        self._sample = StateSample(self._ms(), self._uav(), self.altitude)

    def _publish_beacon(self) -> None:
        """The beacon's report due now, decoded and stamped as the MAVLink vehicle does
        it, then this step's position for the beacon clock (a lockstep run's order)."""
        if self._beacon is None:
            return
        player, fixes = self._beacon
        fields = player.due()
        if fields is not None:
            fixes.report("GLOBAL_POSITION_INT", fields, self.frame, self.world.time)
        fixes.on_autopilot(self._ms(), self.world.time)

    @property
    def sample(self) -> StateSample:
        assert self._sample is not None, "publish_position first"
        return self._sample

    # -- the port: state and sensors --------------------------------------------------

    async def next_decision_state(self) -> StateSample:
        return self.sample

    @property
    def epoch(self) -> int:
        return 0

    def authority(self) -> Authority:
        m = self.modes
        if not m.armed:
            return Authority(False, "not armed")
        if m.mode != mc.PLANE_MODE_GUIDED:
            return Authority(False, f"not GUIDED ({m.mode_name})")
        return Authority(True)

    def snapshot(self, sample: StateSample) -> Snapshot:
        return Snapshot(sample, self._zones, self._wind(), self.authority())

    def _wind(self) -> tuple[float, float]:
        """The wind as the companion decodes ArduPlane's WIND message (calm: none)."""
        if not self.world.wind.active:
            return 0.0, 0.0
        fields = wind_fields(self.world)
        return wind_vector(fields["direction"], fields["speed"])

    def take_radar(self, t_us: int) -> list[Fix]:
        due = [f for f in self._fixes if f.t_us <= t_us]
        self._fixes = [f for f in self._fixes if f.t_us > t_us]
        return merge_fixes(due, self._beacon[1].take(t_us) if self._beacon else [])

    # -- the port: commands -----------------------------------------------------------

    def set_airspeed(self, airspeed: float, ramp: float) -> None:
        self.commands.append((self.world.time, "GUIDED_CHANGE_SPEED"))
        self.modes.command(mc.MAV_CMD_GUIDED_CHANGE_SPEED, change_speed_params(airspeed, ramp),
                           self.world.time)

    def set_bank(self, bank: float, stamp_ms: int) -> None:
        self.commands.append((self.world.time, "SET_ATTITUDE_TARGET"))
        self.modes.set_attitude_target(attitude_target_fields(bank, stamp_ms), self.world.time)

    def release(self) -> None:
        """Nothing to stop: the forced roll lapses after ArduPlane's 3 s by itself."""

    def reposition(self, north: float, east: float, altitude_m: float) -> None:
        """MAV_CMD_DO_REPOSITION as the companion's COMMAND_INT carries it (degE7, GLOBAL_INT
        altitude AMSL, the fallback's loiter radius)."""
        self.commands.append((self.world.time, "DO_REPOSITION"))
        self.modes.command(mc.MAV_CMD_DO_REPOSITION,
                           reposition_params(north, east, altitude_m + self.frame.alt_m,
                                             self.frame,
                                             self.loiter_radius_m),
                           self.world.time, mc.MAV_FRAME_GLOBAL_INT)

    # -- the port: reports ------------------------------------------------------------

    def report_estimate(self, estimate: TargetEstimate, stamp_ms: int) -> None:
        fields = follow_target_fields(estimate, self.frame, stamp_ms, 0.0)
        t, north, east = follow_target_position(fields, self.frame)
        self.world.record_estimate(t, north, east)
        self.estimates.append((t, north, east))

    def report_decision(self, decision_time_s: float, info_gain: float, stamp_ms: int) -> None:
        self.world.metrics.decision_times.append(decision_time_s)

    def report_status(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.status.append(text)

    def report_policy(self, name: str) -> None:
        self.status.append(f"{mc.STATUSTEXT_POLICY_PREFIX}{name}")

    # -- the port: limits -------------------------------------------------------------

    def within_limits(self, limits: VehicleLimits) -> VehicleLimits:
        """The scenario's limits are the guidance's: the sim has no others."""
        return limits

    def take_limits_changed(self) -> bool:
        return False


@dataclass
class RunResult:
    """Per-run metrics (docs/conventions.md, Output schemas) and the traces the plots draw.

    ``metrics`` holds the world's (:meth:`~sim_autopilot.world.scoring.RunMetrics.per_run`)
    and the decision loop's: ``mode_switches`` (the announcer's count of mode changes
    after the first announcement), ``bank_reversals``
    (:func:`~sim_autopilot.world.scoring.bank_reversals` of the commanded banks) and
    ``position_nees_mean`` (:func:`~sim_autopilot.world.scoring.position_nees` of the
    companion's estimate against the truth, averaged over the decisions from
    :data:`~sim_autopilot.world.scoring.NEES_AFTER_S` on; NaN if there are none).
    """

    run: int
    seed: int
    policy: str
    metrics: dict[str, float | int]
    times: list[float] = field(default_factory=list)
    distance_errors: list[float] = field(default_factory=list)
    decision_times: list[float] = field(default_factory=list)
    waypoints: list[tuple[float, float]] = field(default_factory=list)
    waypoint_times: list[float] = field(default_factory=list)
    targets: list[tuple[float, float]] = field(default_factory=list)
    estimates: list[tuple[float, float]] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    banks: list[float] = field(default_factory=list)  # commanded, rad; nan = none sent
    zones: list[dict[str, Any]] = field(default_factory=list)
    commands: list[tuple[float, str]] = field(default_factory=list)  # SimVehicle.commands
    silence: SilenceOutcome | None = None  # a silent run's fallback flight


def backup_model_for(modes: GuidedModeMachine) -> BackupModel:
    """The shield's autopilot model from the sim autopilot's parameters, as the service
    would read them: the roll response RLL2SRV_TCONST and RLL2SRV_RMAX (0 = no limit)."""
    roll = RollModel(tau_s=max(modes.p("RLL2SRV_TCONST"), 0.05),
                     rate_max=math.radians(max(modes.p("RLL2SRV_RMAX"), 0.0)))
    return BackupModel(roll=roll)


def run_one(
    scenario: Scenario,
    policy: str,
    seed: int,
    config: GuidanceConfig | None = None,
    *,
    run: int = 0,
    physics_rate_hz: float = 50.0,
    silence_at: float | None = None,
) -> RunResult:
    """Fly one run of ``scenario`` with ``policy`` from ``seed``.

    With ``silence_at`` (s), the companion decides at every instant before it and never
    again: the run then flies ArduPlane's fallback (:func:`~sim_autopilot.runs.silence.
    fly_silent`) and its result carries the :class:`~sim_autopilot.runs.silence.
    SilenceOutcome`."""
    cfg = guidance_config_for(scenario, policy, config)
    world = World(scenario, seed, physics_rate_hz)
    modes = mode_machine_for(world, scenario.uav.speed)
    airframe = GuidedAirframe(world, modes)
    vehicle = SimVehicle(world, modes, loiter_radius_m=cfg.fallback.loiter_radius_m)
    records: list[DecisionRecord] = []
    step = DecisionStep(cfg, backup=backup_model_for(modes))
    loop = DecisionLoop(step, vehicle, sinks=(records.append,))
    schedule = DecisionSchedule(world, cfg.guidance.decision_period_s)
    vehicle.report_policy(step.policy_name)
    nees: list[float] = []
    for t in schedule.instants():
        if silence_at is not None and t >= silence_at - 1e-9:
            break
        schedule.publish(t, vehicle)
        record = loop.cycle(vehicle.sample)
        est = record.estimate
        if est is not None and record.time >= NEES_AFTER_S - 1e-9:
            nees.append(position_nees(est.mean, est.cov, world.target.position))
        t_next = round(t + schedule.period, 9)
        if silence_at is not None and t < silence_at < t_next:
            t_next = silence_at  # the companion dies between two decisions
        airframe.advance_to(t_next)
    silence = None
    if silence_at is not None:
        if world.time < silence_at - 1e-9:
            airframe.advance_to(silence_at)
        last = vehicle.commands[-1][0] if vehicle.commands else float("nan")
        silence = fly_silent(world, airframe, modes, silence_at, last)
    m = world.metrics
    banks = [r.control.bank if r.commanded else float("nan") for r in records]
    metrics = {
        **m.per_run(),
        "mode_switches": max(0, loop.announcer.changes - 1),
        "bank_reversals": bank_reversals([b for b in banks if not np.isnan(b)]),
        "position_nees_mean": float(np.mean(nees)) if nees else float("nan"),
        "shield_overridden": sum(r.shield == OVERRIDDEN for r in records),
        "shield_fell_back": sum(r.shield == FELL_BACK for r in records),
    }
    return RunResult(
        run, seed, policy, metrics,
        times=[t for t, _, _ in vehicle.estimates],
        distance_errors=list(m.distance_errors),
        decision_times=list(m.decision_times),
        waypoints=[(n, e) for _, n, e in m.waypoints],
        waypoint_times=[t for t, _, _ in m.waypoints],
        targets=[(n, e) for _, n, e in m.targets],
        estimates=[(n, e) for _, n, e in vehicle.estimates],
        modes=[r.policy_mode for r in records],
        banks=banks,
        zones=[zone_to_json(z) for z in world.zones],
        commands=list(vehicle.commands),
        silence=silence,
    )


def metrics_close(a: dict[str, float | int], b: dict[str, float | int], tol: float = 1e-6) -> bool:
    """Per-run metrics equal (decision times aside) within ``tol`` (relative on floats)."""
    for key in ("mean_distance_error_m", "danger_waypoints", "nofly_waypoints",
                "min_nofly_clearance_m", "min_danger_clearance_m"):
        x, y = float(a[key]), float(b[key])
        if not np.isclose(x, y, rtol=tol, atol=tol):
            return False
    return True
