"""The shield: every command backed by a checked fallback (gatekeeper / safe receding
horizon: Schouwenaars, How, Feron, ACC 2004).

Before a bank goes out, :class:`Shield` simulates what ArduPlane would fly if that were
the companion's last word (:func:`companion.guidance.backup.simulate_backup`): the bank
for the decision period, held 3 s more, then the L1 loiter about the guided waypoint C,
for one orbit after capture, with the zones moving at their reported velocity. The
command passes when that backup stays outside every danger zone grown by
``guidance.backup_margin_m``; it goes out with DO_REPOSITION(C). Otherwise another bank
(the last backup's, full bank either way, level) is tried with the same check, and if
none passes the bank is released: ArduPlane then flies the last verified backup itself,
since C is unchanged. An unverified bank is never sent.

Both lapse times are checked: the forced roll ends 3 s after the setpoint sent at the
decision (the companion dies at once, or sends nothing more) or 3 s after the last
re-send, one period later. The bank at the decision instant is not in the snapshot: it
is taken from the last verified backup at the time elapsed (the roll model applied to
the commands sent), 0 before the first.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from companion.guidance.backup import (
    FORCED_ROLL_HOLD_S,
    Backup,
    BackupModel,
    effective_radius,
    simulate_backup,
)
from companion.guidance.fallback import safe_point
from companion.types import FloatArray, UAVState, VehicleLimits, Zone
from companion.zones import danger_shape

__all__ = ["FELL_BACK", "OVERRIDDEN", "VERIFIED", "Shield", "ShieldOutcome", "Verified",
           "backup_clearance", "stall_bank_cap"]

log = logging.getLogger(__name__)

VERIFIED, OVERRIDDEN, FELL_BACK = "verified", "overridden", "fell back"
#: ``update_load_factor()``'s floor: 25 deg of bank are always allowed.
_STALL_MIN_BANK = math.radians(25.0)
#: Backup samples checked against the zones: every this many simulation steps.
_CHECK_EVERY = 2
#: Candidate loiter points around the UAV: bearings from its course (rad) and distances
#: in effective radii.
_RING_BEARINGS = (0.5 * math.pi, -0.5 * math.pi, math.pi, 0.25 * math.pi, -0.25 * math.pi,
                  0.75 * math.pi, -0.75 * math.pi)
_RING_RADII = (1.2, 2.5)
_SLACK_M = 5.0


@dataclass(frozen=True, slots=True)
class ShieldOutcome:
    """What may go out: the bank (None: release it, ArduPlane flies the last verified
    backup), the loiter point C, whether C is new (send DO_REPOSITION), the verdict, and
    the verified backup's smallest clearance to the grown danger boundaries (m)."""

    bank: float | None
    centre: tuple[float, float] | None
    moved: bool
    status: str
    clearance_m: float


def stall_bank_cap(airspeed: float, limits: VehicleLimits) -> float:
    """The bank cap ArduPlane applies: ROLL_LIMIT_DEG (``limits.bank_max``) and
    ``Plane::update_load_factor()`` with AIRSPEED_MIN as ``limits.speed_min``."""
    ratio = airspeed / max(limits.speed_min, 1.0)
    if ratio <= 1.0:
        return min(limits.bank_max, _STALL_MIN_BANK)
    return min(limits.bank_max, max(math.acos(min(1.0, ratio ** -2)), _STALL_MIN_BANK))


def _nearest_first(xy: FloatArray, ts: FloatArray, zones: Sequence[Zone], t: float,
                   margin_m: float) -> list[tuple[float, Zone]]:
    """The zones with a lower bound of their clearance to the path, smallest first: the
    gap between the path's bounding box and the box the zone's centre sweeps over the
    path's time, less the zone's circumradius (r_danger + margin for every shape). An
    inclusion fence (inside is safe) is bounded by nothing and comes first. A flood of
    zones far from the path then costs one box test each, not a check of every point."""
    if len(ts) == 0:
        return []
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    out: list[tuple[float, Zone]] = []
    for zone in zones:
        if zone.inclusion:
            out.append((-math.inf, zone))
            continue
        vel = np.array([zone.vel_north, zone.vel_east])
        start = zone.centre_at(t) + vel * ts[0]
        end = zone.centre_at(t) + vel * ts[-1]
        gap = np.maximum(0.0, np.maximum(np.minimum(start, end) - hi,
                                         lo - np.maximum(start, end)))
        out.append((float(np.hypot(gap[0], gap[1])) - (zone.r_danger + margin_m), zone))
    out.sort(key=lambda pair: pair[0])
    return out


def backup_clearance(backup: Backup, zones: Sequence[Zone], t: float,
                     margin_m: float) -> float:
    """Smallest signed distance (m) of the backup's path to the danger boundaries grown
    by ``margin_m``, each zone at its predicted position along the path."""
    ts = backup.t[::_CHECK_EVERY]
    xy = backup.xy[::_CHECK_EVERY]
    best = math.inf
    for bound_m, zone in _nearest_first(xy, ts, zones, t, margin_m):
        if bound_m >= best or best < 0.0:
            break  # no farther zone can come closer; a failed backup fails already
        vel = np.array([zone.vel_north, zone.vel_east])
        rel = xy - (zone.centre_at(t) + np.outer(ts, vel))
        shape = danger_shape(zone).grown(margin_m)
        if zone.inclusion:  # a fence: inside is safe, check every point exactly
            inside = rel
        else:
            # Outside the boundary's circumcircle (radius r_danger + margin for every
            # shape) the circle's distance is a lower bound; exact inside it.
            bound = np.hypot(rel[:, 0], rel[:, 1]) - (zone.r_danger + margin_m)
            best = min(best, float(bound.min()) if shape.kind == "circle"
                       else float(bound[bound >= 0.0].min(initial=math.inf)))
            if shape.kind == "circle":
                continue
            inside = rel[bound < 0.0]
        for rx, ry in inside:
            best = min(best, shape.signed_distance_xy(float(rx), float(ry)))
    return best


@dataclass(frozen=True, slots=True)
class Verified:
    """The inputs of the last verified backup (to re-fly it, e.g. against the sim)."""

    t: float
    uav: UAVState
    bank0: float
    airspeed: float
    wind: tuple[float, float]
    bank: float
    centre: tuple[float, float]
    cap: float


class Shield:
    """The gatekeeper over any policy's bank (see the module docstring)."""

    def __init__(self, limits: VehicleLimits, loiter_radius_m: float, margin_m: float,
                 period_s: float, model: BackupModel | None = None) -> None:
        self.limits = limits
        self.loiter_radius_m = loiter_radius_m
        self.margin_m = margin_m
        self.period_s = period_s
        self.model = model if model is not None else BackupModel()
        self.centre: tuple[float, float] | None = None  # C, as the autopilot has it
        self._backup: Backup | None = None  # the last verified backup, from _backup_t
        self._backup_t = 0.0
        self.last: Verified | None = None

    def forget(self) -> None:
        """The autopilot's guided waypoint is not ours any more (a new GUIDED entry)."""
        self.centre = None
        self._backup = None

    def bank_now(self, t: float) -> float:
        """The modelled bank at ``t``: the last verified backup's at the time elapsed."""
        if self._backup is None:
            return 0.0
        return self._backup.bank_at(t - self._backup_t)

    def _verify(self, t: float, uav: UAVState, bank: float, airspeed: float,
                wind: tuple[float, float], command: float, centre: tuple[float, float],
                zones: Sequence[Zone], cap: float) -> tuple[float, Backup | None]:
        """(smallest clearance over both lapse times, the long backup if it passed)."""
        worst, kept = math.inf, None
        for hold in (self.period_s + FORCED_ROLL_HOLD_S, FORCED_ROLL_HOLD_S):
            backup = simulate_backup(uav, bank, airspeed, wind, command, hold, centre,
                                     self.loiter_radius_m, cap, self.model)
            if not backup.complete:
                return -math.inf, None
            clear = backup_clearance(backup, zones, t, self.margin_m)
            worst = min(worst, clear)
            if clear < 0.0:
                return worst, None
            kept = backup if kept is None else kept
        return worst, kept

    def _centres(self, near: tuple[float, float], uav: UAVState, zones: Sequence[Zone],
                 t: float, radius: float) -> list[tuple[float, float]]:
        """Candidate loiter points, best for tracking first: the safe point near the
        target (kept at the current C when that is within half a radius of it), the
        current C, then points around the UAV, each clear of the zones by the radius."""
        clearance = radius + self.margin_m + _SLACK_M
        wanted = safe_point(near, zones, t, clearance)
        out: list[tuple[float, float]] = []
        if self.centre is not None:
            if math.dist(wanted, self.centre) <= 0.5 * self.loiter_radius_m:
                out.append(self.centre)
            else:
                out += [wanted, self.centre]
        else:
            out.append(wanted)
        shapes = [danger_shape(z).grown(clearance) for z in zones]
        for k in _RING_RADII:
            for b in _RING_BEARINGS:
                a = uav.course + b
                c = (uav.north + k * radius * math.cos(a), uav.east + k * radius * math.sin(a))
                if all(s.signed_distance_xy(c[0] - s.centre_at(t)[0],
                                            c[1] - s.centre_at(t)[1]) >= 0.0 for s in shapes):
                    out.append(c)
        return out

    def check(self, t: float, uav: UAVState, wind: tuple[float, float],
              zones: Sequence[Zone], bank: float, airspeed: float,
              near: tuple[float, float]) -> ShieldOutcome:
        """The verdict on the policy's ``bank`` at ``airspeed`` for the UAV ``uav`` at
        ``t``, ``near`` the point the loiter should stay close to (the estimate)."""
        bank0 = self.bank_now(t)
        cap = stall_bank_cap(min(airspeed, max(uav.speed, 1.0)), self.limits)
        radius = effective_radius(self.loiter_radius_m, airspeed, wind, cap)
        centres = self._centres(near, uav, zones, t, radius)
        for centre in centres:
            clear, backup = self._verify(t, uav, bank0, airspeed, wind, bank, centre, zones,
                                         cap)
            if backup is not None:
                self.last = Verified(t, uav, bank0, airspeed, wind, bank, centre, cap)
                return self._accept(t, bank, centre, backup, VERIFIED, clear)
        fallback_centres = centres[:2] if self.centre is None else [self.centre]
        for alt in (bank0, cap, -cap, 0.0):
            for centre in fallback_centres:
                clear, backup = self._verify(t, uav, bank0, airspeed, wind, alt, centre,
                                             zones, cap)
                if backup is not None:
                    self.last = Verified(t, uav, bank0, airspeed, wind, alt, centre, cap)
                    return self._accept(t, alt, centre, backup, OVERRIDDEN, clear)
        return ShieldOutcome(None, self.centre, False, FELL_BACK, -math.inf)

    def _accept(self, t: float, bank: float, centre: tuple[float, float], backup: Backup,
                status: str, clear: float) -> ShieldOutcome:
        moved = centre != self.centre
        self.centre, self._backup, self._backup_t = centre, backup, t
        return ShieldOutcome(bank, centre, moved, status, clear)
