"""The shield's model error: its backup simulator against the fallback the sim flies.

For each seed and each silence instant, the campaign's in-process run is flown with the
shield on up to that decision; then the companion falls silent. The sim's ArduPlane
holds the last bank 3 s and loiters about the guided waypoint the shield verified. The
backup the shield verified at that decision is re-simulated with the in-process lapse
(3 s after the one setpoint) and compared, every 0.5 s for as long as it runs, with the
true position the sim flies (so the error includes the reported position's GNSS error,
the gusts, the roll-rate limit and TECS, none of which the backup models). The
distance to the backup's path (a tube around it: what the zone check relies on for
zones that move little over the orbit) is what ``guidance.backup_margin_m`` must cover;
the time-matched distance, mostly a phase lag along the orbit, is printed beside it.

    python benchmarks/backup_error.py [--scenario physical] [--seeds 10] [--policy constrained]
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from companion.guidance.backup import FORCED_ROLL_HOLD_S, simulate_backup
from companion.loop import DecisionLoop
from companion.step import DecisionStep
from sim_autopilot.runs.inprocess import SimVehicle, backup_model_for, guidance_config_for
from sim_autopilot.runs.schedule import DecisionSchedule
from sim_autopilot.world.airframe import GuidedAirframe, mode_machine_for
from sim_autopilot.world.scenario import load_scenario
from sim_autopilot.world.world import World

log = logging.getLogger("backup_error")


def errors_after_silence(scenario_name: str, policy: str, seed: int,
                         mute_s: float) -> list[tuple[float, float]]:
    """(time-matched distance, distance to the backup's path) in m, between the last
    verified backup and the flown fallback, every 0.5 s."""
    scenario = load_scenario(scenario_name)
    cfg = guidance_config_for(scenario, policy)
    world = World(scenario, seed)
    modes = mode_machine_for(world, scenario.uav.speed)
    airframe = GuidedAirframe(world, modes)
    vehicle = SimVehicle(world, modes, loiter_radius_m=cfg.fallback.loiter_radius_m)
    step = DecisionStep(cfg, backup=backup_model_for(modes))
    loop = DecisionLoop(step, vehicle)
    schedule = DecisionSchedule(world, cfg.guidance.decision_period_s)
    last_t = 0.0
    for t in schedule.instants():
        if t > mute_s + 1e-9:
            break
        schedule.publish(t, vehicle)
        loop.cycle(vehicle.sample)
        last_t = t
        airframe.advance_to(round(t + schedule.period, 9))
    shield = step.shield
    v = None if shield is None else shield.last
    if v is None or abs(v.t - last_t) > 1e-6:
        return []  # this decision fell back: the flown fallback began earlier
    backup = simulate_backup(v.uav, v.bank0, v.airspeed, v.wind, v.bank, FORCED_ROLL_HOLD_S,
                             v.centre, cfg.fallback.loiter_radius_m, v.cap, shield.model)
    out = []
    for tau, (n, e) in zip(backup.t[::5], backup.xy[::5], strict=True):
        if tau < schedule.period - 1e-9:
            continue
        airframe.advance_to(round(v.t + tau, 9))
        here = world.vehicle.state
        to_path = np.hypot(backup.xy[:, 0] - here.north, backup.xy[:, 1] - here.east)
        out.append((float(np.hypot(here.north - n, here.east - e)), float(to_path.min())))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="physical")
    p.add_argument("--policy", default="constrained")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--mute", default="40:120:20", help="START:STOP:STEP silence instants (s)")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    start, stop, step = (float(x) for x in args.mute.split(":"))
    errors: list[tuple[float, float]] = []
    cases = 0
    for seed in range(args.seeds):
        for mute in np.arange(start, stop + 1e-9, step):
            got = errors_after_silence(args.scenario, args.policy, seed, float(mute))
            cases += bool(got)
            errors += got
    arr = np.asarray(errors)
    for col, what in ((0, "at the same time"), (1, "to the backup's path")):
        q = np.percentile(arr[:, col], [50, 95, 99, 99.9])
        log.info("%s %s: %d silences, %d samples; flown vs backup %s: p50 %.1f m, "
                 "p95 %.1f m, p99 %.1f m, p99.9 %.1f m, max %.1f m", args.scenario,
                 args.policy, cases, len(arr), what, *q, arr[:, col].max())


if __name__ == "__main__":
    main()
