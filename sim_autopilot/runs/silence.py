"""The companion-silence sweep: what ArduPlane does with the aircraft when the companion
dies at an instant of the run, and how often that ends in a zone.

A silent run flies seed ``s`` exactly as the normal run does up to the silence instant
``t_s`` (common random numbers: the same code, the same draws; :func:`pre_silence_matches`
checks it against the normal run), then the companion sends nothing more: no
SET_ATTITUDE_TARGET, no GUIDED_CHANGE_SPEED, no DO_REPOSITION. The sim's GUIDED mode
machine flies what ArduPlane flies then (:mod:`sim_autopilot.autopilot.modes`): the last
forced roll for ``GUIDED_FORCED_ROLL_TIMEOUT_S`` (3 s, ``ModeGuided::update()``), then
``calc_nav_roll()`` -> ``Plane::update_loiter()`` about the last guided waypoint (the last
DO_REPOSITION point, ``GCS_MAVLINK_Plane::handle_command_int_do_reposition()``).

It flies until the scenario's end or until one full orbit of that loiter after capture,
whichever is later (:func:`fly_silent`). Capture is the first closest approach to the
loiter centre after the forced roll has lapsed (the distance, having shrunk, stops
shrinking: the aircraft has arrived and circles); the orbit is a net winding of 2 pi
about the centre from there (an aircraft that swings through the centre and out again
has not orbited). The clearances are the continuous ones (every physics
step) along the path flown after ``t_s``.

The per-policy summary counts a (seed, instant) pair as a run; those pairs are not
independent within a seed, so the summary also counts seeds with any instant entering.
The one-sided 95 % Clopper-Pearson upper bound (:func:`clopper_pearson_upper`) is given
for both.
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.maths.angles import wrap_pi
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.autopilot.navigation import NAV_PERIOD_S
from sim_autopilot.runs.statistics import clopper_pearson_upper
from sim_autopilot.world.airframe import GuidedAirframe
from sim_autopilot.world.world import World

__all__ = ["SILENCE_CSV_KEYS", "SILENCE_MAX_S", "SilenceOutcome", "SilenceRow",
           "fly_silent", "parse_silence_at", "pre_silence_matches",
           "silence_summary", "write_silence_csv"]

log = logging.getLogger(__name__)

#: A silent run stops this long after the silence instant even without a full orbit
#: (an aircraft that never settles on the circle); ``orbit_completed`` then says so.
SILENCE_MAX_S = 600.0
_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class SilenceOutcome:
    """What the aircraft did after the companion fell silent at ``silence_at_s``.

    Clearances (m, negative inside) are the continuous minima after the silence;
    ``pre_*`` the minima before it. ``capture_s`` is NaN when the aircraft never
    arrived at the loiter point."""

    silence_at_s: float
    last_command_s: float  # the last command the autopilot received (NaN: none)
    min_danger_clearance_m: float
    min_nofly_clearance_m: float
    pre_min_danger_clearance_m: float
    pre_min_nofly_clearance_m: float
    loiter_radius_m: float  # the radius the autopilot was asked to circle at
    zones_detected: int  # zones the obstacle sensor had reported by the silence
    capture_s: float
    end_s: float
    orbit_completed: bool

    @property
    def entered_danger(self) -> bool:
        return self.min_danger_clearance_m < 0.0

    @property
    def entered_nofly(self) -> bool:
        return self.min_nofly_clearance_m < 0.0


def parse_silence_at(text: str) -> list[float]:
    """``START:STOP:STEP`` (s of sim time) as the instants START, START + STEP, ... up to
    and including STOP; ValueError on a malformed or empty range."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ValueError(f"expected START:STOP:STEP, got {text!r}")
    start, stop, step = (float(p) for p in parts)
    if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0.0:
        raise ValueError(f"STEP must be > 0 and all finite, got {text!r}")
    if start < 0.0 or stop < start:
        raise ValueError(f"need 0 <= START <= STOP, got {text!r}")
    n = math.floor((stop - start) / step + _EPS)
    return [round(start + k * step, 9) for k in range(n + 1)]


def fly_silent(world: World, airframe: GuidedAirframe, modes: GuidedModeMachine,
               silence_at: float, last_command_s: float,
               max_after_s: float = SILENCE_MAX_S) -> SilenceOutcome:
    """Fly ArduPlane's fallback from now (the silence instant) with no more commands:
    to the scenario's end or one loiter orbit after capture, whichever is later."""
    pre_danger, pre_nofly = world.restart_clearance()
    detected = len(world.reported_zones())
    duration = world.scenario.duration_s
    stop = world.time + max_after_s
    point = modes.loiter_point()
    radius = point.radius if point is not None else math.nan
    capture = math.nan
    last_dist = math.inf
    approaching = False
    last_bearing = 0.0
    swept = 0.0
    orbit = False
    while world.time < stop - _EPS:
        airframe.advance_to(round(world.time + NAV_PERIOD_S, 9))
        point = modes.loiter_point()
        if point is not None and not modes.forced_roll_active:
            dn, de = world.vehicle.north - point.north, world.vehicle.east - point.east
            dist, bearing = math.hypot(dn, de), math.atan2(de, dn)
            if math.isnan(capture):
                if approaching and dist >= last_dist:  # the closest approach: arrived
                    capture = world.time
                approaching = math.isfinite(last_dist) and dist < last_dist
                last_dist = dist
            else:
                swept += wrap_pi(bearing - last_bearing)  # the net winding about it
                orbit = orbit or abs(swept) >= 2.0 * math.pi
            last_bearing = bearing
        if orbit and world.time >= duration - _EPS:
            break
    m = world.metrics
    return SilenceOutcome(silence_at, last_command_s, m.min_danger_clearance,
                          m.min_nofly_clearance, pre_danger, pre_nofly, radius, detected,
                          capture, world.time, orbit)


def pre_silence_matches(silent_waypoints: Sequence[tuple[float, float]],
                        silent_banks: Sequence[float],
                        normal_waypoints: Sequence[tuple[float, float]],
                        normal_banks: Sequence[float]) -> bool:
    """The silent run's waypoints and commanded banks (every decision before the
    silence) equal the normal run's first ones exactly: the same seed flew the same
    run up to the silence (NaN banks, no command, equal to each other)."""
    k = len(silent_waypoints)
    if k > len(normal_waypoints) or len(silent_banks) != k:
        return False
    return (list(silent_waypoints) == list(normal_waypoints[:k])
            and bool(np.array_equal(np.asarray(silent_banks, dtype=float),
                                    np.asarray(normal_banks[:k], dtype=float),
                                    equal_nan=True)))


#: The columns of silence.csv, after policy, run and seed.
SILENCE_CSV_KEYS = ("silence_at_s", "last_command_s", "min_danger_clearance_m",
                    "min_nofly_clearance_m", "entered_danger", "entered_nofly",
                    "pre_min_danger_clearance_m", "pre_min_nofly_clearance_m",
                    "loiter_radius_m", "zones_detected", "capture_s", "end_s",
                    "orbit_completed", "matches_normal_run")


@dataclass(frozen=True, slots=True)
class SilenceRow:
    """One (policy, seed, instant) of the sweep, checked against its normal run."""

    policy: str
    run: int
    seed: int
    outcome: SilenceOutcome
    matches_normal_run: bool

    def as_dict(self) -> dict[str, Any]:
        o = self.outcome
        return {"policy": self.policy, "run": self.run, "seed": self.seed, **asdict(o),
                "entered_danger": o.entered_danger, "entered_nofly": o.entered_nofly,
                "matches_normal_run": self.matches_normal_run}


def silence_summary(rows: Sequence[SilenceRow]) -> dict[str, Any]:
    """summary.json's ``silence`` block of one policy (docs/conventions.md)."""
    n = len(rows)
    danger = sum(1 for r in rows if r.outcome.entered_danger)
    nofly = sum(1 for r in rows if r.outcome.entered_nofly)
    seeds = sorted({r.seed for r in rows})
    seeds_danger = {r.seed for r in rows if r.outcome.entered_danger}
    seeds_nofly = {r.seed for r in rows if r.outcome.entered_nofly}
    outcomes = [r.outcome for r in rows]
    return {
        "runs": n,
        "runs_entering_danger": danger,
        "runs_entering_nofly": nofly,
        "p_enter_danger_upper95": clopper_pearson_upper(danger, n),
        "p_enter_nofly_upper95": clopper_pearson_upper(nofly, n),
        "min_danger_clearance_m": min((o.min_danger_clearance_m for o in outcomes),
                                      default=math.nan),
        "min_nofly_clearance_m": min((o.min_nofly_clearance_m for o in outcomes),
                                     default=math.nan),
        "seeds": len(seeds),
        "seeds_entering_danger": len(seeds_danger),
        "seeds_entering_nofly": len(seeds_nofly),
        "p_seed_enter_danger_upper95": clopper_pearson_upper(len(seeds_danger), len(seeds)),
        "p_seed_enter_nofly_upper95": clopper_pearson_upper(len(seeds_nofly), len(seeds)),
        "instants_s": sorted({r.outcome.silence_at_s for r in rows}),
        "orbits_not_completed": sum(1 for r in rows if not r.outcome.orbit_completed),
        "pre_silence_mismatches": sum(1 for r in rows if not r.matches_normal_run),
    }


def write_silence_csv(path: Path, rows: Sequence[SilenceRow]) -> None:
    """One line per (policy, seed, instant), for plotting the sweep."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "run", "seed", *SILENCE_CSV_KEYS])
        for r in sorted(rows, key=lambda r: (r.policy, r.run, r.outcome.silence_at_s)):
            d = r.as_dict()
            w.writerow([r.policy, r.run, r.seed, *(d[k] for k in SILENCE_CSV_KEYS)])
