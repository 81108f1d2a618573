"""Tuning sweep of the penalty policy (15)-(16): alpha, the length scale L and C2.

The paper's point is that the penalty method's tuning is fragile; ours is to compare
fairly, so the default PenaltyParams are the best of this grid on the reference
scenario (fewest danger waypoints, then lowest error). Prints one line per setting.

    python benchmarks/penalty_sweep.py [--scenario reference] [--runs 10] [--workers 2]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from companion import limit_blas_threads
from companion.guidance import PenaltyParams
from sim_autopilot.runs.campaign import Task, run_tasks
from sim_autopilot.runs.inprocess import guidance_config_for
from sim_autopilot.world.scenario import load_scenario


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="reference")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--alphas", default="1,4,16")
    ap.add_argument("--scales", default="100,150,250")
    ap.add_argument("--c2s", default="4,20")
    args = ap.parse_args()
    limit_blas_threads()
    scenario = load_scenario(args.scenario)
    base = guidance_config_for(scenario, "penalty")
    grid = list(itertools.product(*(map(float, s.split(","))
                                    for s in (args.alphas, args.scales, args.c2s))))
    tasks = []
    for alpha, scale, c2 in grid:
        cfg = base.with_params(PenaltyParams(alpha=alpha, c1=1.0, c2=c2, scale=scale))
        tasks += [Task(scenario, "penalty", i, args.seed + i, cfg) for i in range(args.runs)]
    results = run_tasks(tasks, workers=args.workers)
    print(f"penalty sweep on {scenario.name}: {args.runs} runs from seed {args.seed} per setting")
    print(f"{'alpha':>6}{'L (m)':>7}{'C2':>5}{'danger':>8}{'no-fly':>8}{'runs nf':>8}"
          f"{'error (m)':>10}")
    for k, (alpha, scale, c2) in enumerate(grid):
        rs = results[k * args.runs:(k + 1) * args.runs]
        danger = sum(int(r.metrics["danger_waypoints"]) for r in rs)
        nofly = sum(int(r.metrics["nofly_waypoints"]) for r in rs)
        runs_nf = sum(1 for r in rs if r.metrics["nofly_waypoints"] > 0)
        err = float(np.mean([r.metrics["mean_distance_error_m"] for r in rs]))
        print(f"{alpha:>6g}{scale:>7g}{c2:>5g}{danger:>8d}{nofly:>8d}{runs_nf:>8d}{err:>10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
