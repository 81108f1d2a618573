"""The decision step: fuse, decide, apply the safety rules. No asyncio, no wire protocol.

Every runner calls this one step through :class:`companion.loop.DecisionLoop`: the
companion service over MAVLink, the in-process campaign over the simulated world, and
so the lockstep sim through the service. For the UAV state of decision instant k*T:

1. every radar measurement up to that time is fused, each with the UAV state at its own
   time, and every GPS-beacon fix (``target.source: beacon``) in the same time order
   (:meth:`DecisionStep.fuse`);
2. the policy decides (:meth:`DecisionStep.decide`, the expensive part, which a service
   may run in a worker thread);
3. the safety rules make it a command (:meth:`DecisionStep.conclude`).

Safety rules, all here:

* Controls are clamped to the vehicle limits, a non-finite control becomes wings level
  at the current speed, and the airspeed setpoint is kept within the speed limits.
* Nothing is commanded unless the port says the autopilot hands over control (heard,
  armed, GUIDED): mode IDLE, still estimating and reporting.
* Without a track yet, or with a stale one, the policy's COAST applies (level, or
  steering on the prediction).
* When the radar has been silent past ``tracker.lost_after_s`` the estimate no longer steers:
  the collision-cone escape (17)-(19) still runs (AVOID, "target lost"), else the bank
  is released and the autopilot circles the safe point of the last estimate (IDLE,
  "target lost, loitering"); with ``fallback.reposition`` off, wings level (IDLE,
  "target lost, wings level").
* The fallback (:mod:`companion.guidance.fallback`): while commanding, the autopilot's
  guided waypoint is kept on a safe loiter point near the target estimate (the UAV
  before a track), outside every danger zone by the loiter radius plus the margin, in
  :attr:`StepResult.reposition` whenever it moved materially: the companion falling
  silent leaves the aircraft circling there, not at the GUIDED entry point.
* The shield (``guidance.shield``, :mod:`companion.guidance.shield`): every bank is sent
  only once ArduPlane's own fallback from it (the bank held 3 s, then the loiter about
  the guided waypoint C) is verified clear of the grown danger zones, together with
  DO_REPOSITION(C) when C moved; else a verified substitute bank ("overridden"), else
  the bank is released so ArduPlane flies the last verified backup ("fell back"). The
  decision record says which (``shield``). C then comes from the shield, not from the
  fallback's own point. Not for ``none``, the tracking-only baseline.
* A solver failure never stops the loop: wings level, mode IDLE, one FAULT status.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from companion.decision_log import DecisionRecord
from companion.guidance import GuidanceConfig, GuidanceCore
from companion.guidance.backup import BackupModel
from companion.guidance.fallback import FallbackPoint
from companion.guidance.shield import FELL_BACK, Shield
from companion.maths.airspeed import airspeed_setpoint
from companion.maths.models import clamp_control
from companion.stats import ServiceStats
from companion.types import Control, Decision, Mode, TargetEstimate
from companion.vehicle.fixes import Fix, PositionFix
from companion.vehicle.port import Authority, Snapshot

log = logging.getLogger(__name__)

__all__ = ["Command", "DecisionStep", "Proposal", "StepResult"]


@dataclass(frozen=True, slots=True)
class Command:
    """Setpoints for the autopilot: bank (rad) and airspeed (m/s) reached at ``ramp``."""

    bank: float
    airspeed: float
    ramp: float


@dataclass(frozen=True, slots=True)
class Proposal:
    """What :meth:`DecisionStep.decide` found, before the authority rules."""

    snapshot: Snapshot
    decision: Decision
    lost: bool
    notes: tuple[str, ...]
    fault: str | None


@dataclass(frozen=True, slots=True)
class StepResult:
    """One step's outcome: the command (None: command nothing), what to report, the
    mode to announce with its reason, a fault to report, and the decision record."""

    command: Command | None
    estimate: TargetEstimate | None
    mode: Mode
    reason: str
    fault: str | None
    lost: bool
    record: DecisionRecord
    #: A new loiter point for the autopilot (north, east m; altitude AMSL m: the one at the
    #: hand-over, or ``fallback.altitude_m``).
    reposition: tuple[float, float, float] | None = None


class DecisionStep:
    """The guidance core plus the rules around it (see the module docstring)."""

    def __init__(self, config: GuidanceConfig, *, stats: ServiceStats | None = None,
                 backup: BackupModel | None = None) -> None:
        """The step ``config`` describes: the service's and the campaign's alike, each from
        :meth:`companion.config.FieldConfig.guidance_config` (or the defaults); ``backup``
        the shield's model of the autopilot (its roll response: RLL2SRV_TCONST and
        RLL2SRV_RMAX; None = ArduPlane's defaults)."""
        self.config = config
        self.fallback = FallbackPoint(config.fallback)
        self.backup = backup if backup is not None else BackupModel()
        self.shield = self._shield_for(config, self.backup)
        self._near: tuple[float, float] | None = None  # the last estimate's position
        self.core = GuidanceCore(config)
        self.lost_after_s = config.tracker.lost_after_s
        self.stats = stats if stats is not None else ServiceStats()
        self._last_fused_us: int | None = None
        self._notes: tuple[str, ...] = ()  # for the next decision's record

    @staticmethod
    def _shield_for(config: GuidanceConfig, backup: BackupModel) -> Shield | None:
        """The shield ``config`` asks for: it needs the loiter point (``fallback.reposition``),
        and it does not guard ``none``, the baseline that ignores the zones by design."""
        g = config.guidance
        if not (g.shield and config.fallback.reposition) or g.policy == "none":
            return None
        return Shield(config.limits, config.fallback.loiter_radius_m, g.backup_margin_m,
                      g.decision_period_s, backup)

    @property
    def policy_name(self) -> str:
        return self.core.policy_name

    def reset(self) -> None:
        """Forget the track (the autopilot clock restarted)."""
        self.core.reset()
        self._last_fused_us = None
        self._near = None
        if self.shield is not None:
            self.shield.forget()

    def reconfigure(self, config: GuidanceConfig, notes: Sequence[str] = ()) -> None:
        """Decide with ``config`` (policy, horizon, margins...) from the next decision on,
        keeping the track (the plan's warm start restarts); ``notes`` go in that
        decision's record. Call it between decisions."""
        self._notes += tuple(notes)
        if config == self.config:
            return
        tracker = self.core.tracker
        self.core = GuidanceCore(config)
        self.core.tracker = tracker
        shield = self._shield_for(config, self.backup)
        if shield is not None and self.shield is not None:  # C stays the autopilot's
            shield.centre = self.shield.centre
        self.shield = shield
        self.config = config
        self.lost_after_s = config.tracker.lost_after_s

    def commanded(self) -> None:
        """Count a result whose command went to the autopilot (the loop sent it)."""
        self.stats.commands += 1

    def __call__(self, snapshot: Snapshot, fixes: Sequence[Fix]) -> StepResult:
        """The whole step with the snapshot's authority (the in-process path)."""
        self.fuse(fixes)
        return self.conclude(self.decide(snapshot), snapshot.authority)

    # -- 1. fuse ----------------------------------------------------------------------

    def fuse(self, fixes: Sequence[Fix]) -> None:
        """Fuse measurements in time order. One stamped like the last one fused is a
        duplicate (the link repeated it) and is dropped; a filter failure costs the
        measurement, never the loop. A beacon fix is a position update of the same
        belief (``beacon_rejected_by_filter`` counts the ones refused)."""
        for fix in fixes:
            if isinstance(fix, PositionFix):
                if not self.core.on_position(fix.t_us * 1e-6, fix.position, fix.cov):
                    self.stats.reject("beacon_rejected_by_filter")
                continue
            if fix.t_us == self._last_fused_us:
                self.stats.reject("radar_duplicate")
                continue
            try:
                fused = self.core.on_radar(fix.measurement, fix.uav)
            except Exception:
                first = not self.stats.rejected["radar_filter_error"]
                log.log(logging.ERROR if first else logging.DEBUG,
                        "radar measurement at t=%.3f s could not be fused",
                        fix.measurement.time, exc_info=True)
                self.stats.reject("radar_filter_error")
                continue
            if fused:
                self.stats.radar_fused += 1
                self._last_fused_us = fix.t_us
            else:
                self.stats.reject("radar_rejected_by_filter")

    # -- 2. decide --------------------------------------------------------------------

    def _level(self) -> Decision:
        return Decision(Control(0.0, 0.0), Mode.IDLE, math.nan,
                        np.zeros((2, self.config.guidance.horizon)))

    def track_lost(self, t: float) -> bool:
        """Whether the radar has been silent past ``lost_after_s`` on a track we had."""
        tracker = self.core.tracker
        return tracker.initialised and t - tracker.last_measurement_time > self.lost_after_s

    def decide(self, snapshot: Snapshot) -> Proposal:
        """Run the policy on ``snapshot`` (or the lost-target escape); never raises."""
        proposal = self._decide(snapshot)
        if self._notes:
            proposal = replace(proposal, notes=(*self._notes, *proposal.notes))
            self._notes = ()
        return proposal

    def _decide(self, snapshot: Snapshot) -> Proposal:
        t = snapshot.time
        state, zones = snapshot.sample.state, snapshot.zones
        self.stats.decisions += 1
        self.core.on_vehicle(snapshot.sample.altitude_m, snapshot.wind)
        if self.track_lost(t):
            escape = self.core.avoid_only(t, state, zones)
            note = "target lost: " + ("avoiding" if escape is not None else
                                      "loitering" if self.fallback.settings.reposition
                                      else "wings level")
            return Proposal(snapshot, escape if escape is not None else self._level(), True,
                            (note,), None)
        try:
            decision = self.core.decide(t, state, zones)
        except Exception as exc:  # the loop must survive any solver failure
            self.stats.faults += 1
            log.exception("decision failed at t=%.3f", t)
            return Proposal(snapshot, self._level(), False, ("fault: wings level",),
                            f"decision failed: {type(exc).__name__}")
        return Proposal(snapshot, decision, False, (), None)

    # -- 3. conclude ------------------------------------------------------------------

    def conclude(self, proposal: Proposal, authority: Authority) -> StepResult:
        """Clamp, convert to airspeed, and apply the authority and mode rules.

        ``authority`` is taken again after :meth:`decide`: a hand-back to the pilot while
        the policy ran must stop the command it produced.
        """
        snap, decision = proposal.snapshot, proposal.decision
        t, uav = snap.time, snap.sample.state
        lim = self.config.limits
        control = clamp_control(decision.control, lim)
        airspeed = airspeed_setpoint(uav, control.accel, lim,
                                     self.config.guidance.decision_period_s,
                                     snap.wind)
        estimate = self.core.estimate(t)
        loiter = (proposal.lost and decision.mode != Mode.AVOID
                  and self.fallback.settings.reposition)
        mode, reason = self._mode(decision, authority, proposal.lost, estimate is None)
        if loiter and authority.may_command:
            reason = "target lost, loitering"
        command = (Command(control.bank, airspeed, abs(control.accel))
                   if authority.may_command and not loiter else None)
        known = estimate if not proposal.lost else None
        verdict, shield_s = "", 0.0
        if self.shield is not None and authority.may_command:
            started = time.perf_counter()
            command, point, verdict = self._shielded(snap, command, known)
            shield_s = time.perf_counter() - started
            if command is not None:
                control = Control(control.accel, command.bank)
            reposition = self._reposition(snap, known, True, point)
            if verdict == FELL_BACK:
                reason = "shield: flying the last verified backup"
        else:
            if self.shield is not None:
                self.shield.forget()
            reposition = self._reposition(snap, known, authority.may_command)
        record = DecisionRecord(
            time=t, mode=mode, policy_mode=decision.mode, commanded=command is not None,
            uav=uav, altitude_m=snap.sample.altitude_m, estimate=estimate, zones=snap.zones,
            control=control, airspeed_cmd=airspeed, objective=decision.objective,
            info_gain=decision.info_gain,
            decision_time_s=decision.solve_time + shield_s,
            threats=decision.threats, notes=proposal.notes, shield=verdict,
        )
        return StepResult(command, estimate, mode, reason, proposal.fault, proposal.lost, record,
                          reposition)

    def _shielded(self, snap: Snapshot, command: Command | None,
                  estimate: TargetEstimate | None,
                  ) -> tuple[Command | None, tuple[float, float] | None, str]:
        """The shield's verdict on ``command``: (what may go out, a new C or None, the
        verdict). No command (a lost target's loiter) keeps C where it is."""
        shield = self.shield
        assert shield is not None
        if estimate is not None:
            self._near = (float(estimate.position[0]), float(estimate.position[1]))
        uav = snap.sample.state
        near = self._near if self._near is not None else (uav.north, uav.east)
        if command is None:
            return None, None, "released"
        out = shield.check(snap.time, uav, snap.wind, snap.zones, command.bank,
                           command.airspeed, near)
        if out.bank is None:
            return None, None, out.status
        if out.bank != command.bank:
            command = Command(out.bank, command.airspeed, command.ramp)
        return command, out.centre if out.moved else None, out.status

    def _reposition(self, snap: Snapshot, estimate: TargetEstimate | None,
                    may_command: bool, chosen: tuple[float, float] | None = None,
                    ) -> tuple[float, float, float] | None:
        """The fallback loiter point to send now, if any (see the module docstring);
        with the shield on, its ``chosen`` point C (None: none to send)."""
        if estimate is not None:
            self._near = (float(estimate.position[0]), float(estimate.position[1]))
        if not may_command:
            self.fallback.forget()  # a new GUIDED entry moves the autopilot's point
            return None
        uav = snap.sample.state
        near = self._near if self._near is not None else (uav.north, uav.east)
        altitude = self.fallback.altitude(snap.sample.altitude_m)  # the hand-over's, held
        if self.shield is not None:
            point = chosen
        else:
            point = self.fallback.update(near, snap.zones, snap.time,
                                         self.config.guidance.margin_m)
        return None if point is None else (*point, altitude)

    @staticmethod
    def _mode(decision: Decision, authority: Authority, lost: bool,
              no_track: bool) -> tuple[Mode, str]:
        """(mode, reason) to announce for this step."""
        if not authority.may_command:
            return Mode.IDLE, authority.reason
        if lost:
            if decision.mode == Mode.AVOID:
                return Mode.AVOID, "target lost"
            return Mode.IDLE, "target lost, wings level"
        if decision.mode == Mode.IDLE:
            return Mode.IDLE, "fault, wings level"
        if decision.mode == Mode.COAST:
            return Mode.COAST, "no track yet" if no_track else "radar stale"
        return Mode(decision.mode), ""

