"""Decision-time benchmark: our solvers against the paper's way, on the same problems.

Records the decision problems (and warm starts) met along a reference-scenario run,
then solves each again with every policy's own solver under ``--solver`` (default
``compiled``), with the previous implementation (the same policy on SLSQP over the
Python objective, ``guidance.solver: slsqp``), and with the baseline the paper used — SLSQP with
finite-difference gradients over a plain implementation of the objective (like
MATLAB's fmincon), from the same start — and prints median and p99 decision time and
the achieved objective values (evaluated by the same function) of all three.

Times are the process's CPU time (``time.process_time``), so other load on the
machine inflates them less than wall time would; BLAS is capped at one thread.

    python benchmarks/decision_time.py [--scenario reference] [--horizons 5,10,20]
                                       [--solver compiled] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from companion import limit_blas_threads
from companion.guidance import GuidanceCore, make_policy
from companion.guidance.policies import (
    ConstrainedPolicy,
    HierarchicalPolicy,
    PenaltyPolicy,
    Policy,
)
from companion.guidance.problem import DecisionProblem
from companion.maths.fisher import det_components, fim_increment
from companion.maths.models import uav_step
from companion.types import Control, FloatArray
from sim_autopilot.runs.inprocess import guidance_config_for, run_one
from sim_autopilot.world.scenario import load_scenario


def plain_tracking(problem: DecisionProblem, z: FloatArray) -> float:
    """log f_tracking (12) written the straightforward way: step (1), accumulate (9)."""
    h = problem.horizon
    s = problem.uav
    g = np.zeros(3)
    total = 0.0
    positions = [s.position]
    for j in range(h + 1):
        u = Control(z[j], z[h + j]) if j < h else Control(0.0, 0.0)
        s = uav_step(s, u, problem.dt, problem.limits)
        positions.append(s.position)
    for i in range(2, h + 2):
        rel = (problem.target_positions[i] - positions[i])[None, :]
        g = g + fim_increment(rel, problem.radar.sigma_r, problem.radar.sigma_phi,
                              problem.radar.r_floor)[0]
        total += float(det_components(g))
    return math.log(max(total, 1e-300))


def baseline_solve(problem: DecisionProblem, z0: FloatArray, policy: Policy
                   ) -> tuple[FloatArray, float]:
    """SLSQP, finite-difference gradients, the plain objective of ``policy``'s problem:
    penalised for ``penalty``, with the same danger-zone constraints (their Jacobian
    by finite differences too) for ``constrained``."""
    penalty = policy if isinstance(policy, PenaltyPolicy) else None

    def f(z: FloatArray) -> float:
        v = plain_tracking(problem, z)
        if penalty is not None:
            v -= penalty.params.alpha * penalty.penalty(problem, problem.path(z))[0]
        return -v

    if isinstance(policy, HierarchicalPolicy) and problem.threats():
        # (17)-(19): maximise the distance of p_2 from the threat over u_0 alone.
        threat = problem.threats()[0][1]
        h = problem.horizon

        def dist(u: FloatArray) -> float:
            z = np.zeros(2 * h)
            z[0], z[h] = u
            p2 = problem.rollout(z, jacobian=False).positions[2]
            return -float(np.hypot(*(p2 - threat.centres[2])))

        lim = problem.limits
        res = minimize(dist, np.array([z0[0], z0[h]]), method="SLSQP",
                       bounds=[(-lim.accel_max, lim.accel_max), (-lim.bank_max, lim.bank_max)])
        z = np.zeros(2 * h)
        z[0], z[h] = res.x
        return z, -float(res.fun)

    constraints = []
    if isinstance(policy, ConstrainedPolicy):
        zones = policy._relevant(problem)
        if zones:
            constraints.append({"type": "ineq",
                                "fun": lambda z: policy.constraints(problem, zones, z)[0]})
    res = minimize(f, z0, method="SLSQP", bounds=problem.bounds, constraints=constraints,
                   options={"maxiter": 100})
    return res.x, -float(res.fun)


def record(scenario_name: str, policy: str, seed: int, horizon: int
           ) -> list[tuple[DecisionProblem, FloatArray | None]]:
    """The decision problems a run meets, with the warm start each had."""
    scenario = load_scenario(scenario_name)
    cfg = guidance_config_for(scenario, policy).with_guidance(horizon=horizon)
    seen: list[tuple[DecisionProblem, FloatArray | None]] = []
    original = Policy.decide

    real_init = GuidanceCore.__init__

    def init(self: GuidanceCore, config):  # type: ignore[no-untyped-def]
        real_init(self, config)
        inner = self.policy.decide

        def spy(problem: DecisionProblem, warm: FloatArray | None = None):  # type: ignore[no-untyped-def]
            seen.append((problem, None if warm is None else warm.copy()))
            return inner(problem, warm)

        self.policy.decide = spy  # type: ignore[method-assign]

    GuidanceCore.__init__ = init  # type: ignore[method-assign]
    try:
        run_one(scenario, policy, seed, cfg)
    finally:
        GuidanceCore.__init__ = real_init  # type: ignore[method-assign]
    del original
    return seen


def feasible(policy: ConstrainedPolicy, problem: DecisionProblem, z: FloatArray) -> bool:
    zones = policy._relevant(problem)
    return not zones or float(policy.constraints(problem, zones, z)[0].min()) >= -1e-4


def objective_of(policy: Policy, problem: DecisionProblem, z: FloatArray) -> float:
    if isinstance(policy, PenaltyPolicy):
        return policy.objective(problem, z)[0]
    return problem.tracking_value(z)


def bench(scenario: str, policy_name: str, horizon: int, seed: int, solver: str,
          baseline: bool = True) -> dict[str, float]:
    problems = record(scenario, policy_name, seed, horizon)
    sc = load_scenario(scenario)
    cfg = guidance_config_for(sc, policy_name).with_guidance(horizon=horizon)
    policy = make_policy(cfg.with_guidance(solver=solver))  # type: ignore[arg-type]
    previous = make_policy(cfg.with_guidance(solver="slsqp"))
    ours_t, prev_t, base_t, ours_v, prev_v, base_v = [], [], [], [], [], []
    base_infeasible = 0
    clock = time.process_time
    # ours alone, back to back (the main loop interleaves the slow solvers, whose work
    # evicts ours from the caches), on a fresh policy of its own
    alone = make_policy(cfg.with_guidance(solver=solver))  # type: ignore[arg-type]
    solo_t = []
    for problem, warm in problems:
        t0 = clock()
        alone.decide(problem, warm)
        solo_t.append(clock() - t0)
    zone_ours, zone_prev = [], []  # constrained decisions with a zone within reach
    for problem, warm in problems:
        t0 = clock()
        d = policy.decide(problem, warm)
        ours_t.append(clock() - t0)
        plain = replace(problem, compiled=False)  # today's objective, in Python
        t0 = clock()
        d_prev = previous.decide(plain, warm)
        prev_t.append(clock() - t0)
        if isinstance(policy, ConstrainedPolicy) and policy._relevant(problem):
            zone_ours.append(ours_t[-1])
            zone_prev.append(prev_t[-1])
        z_ours = np.concatenate([d.plan[0], d.plan[1]])
        z_prev = np.concatenate([d_prev.plan[0], d_prev.plan[1]])
        z0 = warm if warm is not None else np.zeros(2 * horizon)
        t0 = clock()
        z_base = baseline_solve(plain, z0, policy)[0] if baseline else z_prev
        base_t.append(clock() - t0 if baseline else math.nan)
        if isinstance(policy, ConstrainedPolicy) and not feasible(policy, problem, z_base):
            base_infeasible += 1  # no objective to compare: it broke a constraint
        elif d.mode != "AVOID" or isinstance(policy, PenaltyPolicy | ConstrainedPolicy):
            ours_v.append(objective_of(policy, problem, z_ours))
            prev_v.append(objective_of(policy, problem, z_prev))
            base_v.append(objective_of(policy, problem, z_base))
    q = lambda xs, p: float(np.percentile(xs, p))  # noqa: E731
    return {
        "n": len(problems),
        "ours_median_ms": q(ours_t, 50) * 1e3, "ours_p99_ms": q(ours_t, 99) * 1e3,
        "prev_median_ms": q(prev_t, 50) * 1e3, "prev_p99_ms": q(prev_t, 99) * 1e3,
        "base_median_ms": q(base_t, 50) * 1e3, "base_p99_ms": q(base_t, 99) * 1e3,
        "ratio_median": q(base_t, 50) / q(ours_t, 50),
        "ours_objective": statistics.fmean(ours_v) if ours_v else math.nan,
        "prev_objective": statistics.fmean(prev_v) if prev_v else math.nan,
        "base_objective": statistics.fmean(base_v) if base_v else math.nan,
        # "not worse": within 1e-4 of the baseline's log objective (0.01 % of f).
        "ours_not_worse": float(np.mean(np.asarray(ours_v) >= np.asarray(base_v) - 1e-4))
        if ours_v else math.nan,
        "base_infeasible": base_infeasible,
        "solo_median_ms": q(solo_t, 50) * 1e3,
        "zone_n": len(zone_ours),
        "zone_ours_median_ms": q(zone_ours, 50) * 1e3 if zone_ours else math.nan,
        "zone_prev_median_ms": q(zone_prev, 50) * 1e3 if zone_prev else math.nan,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="reference")
    ap.add_argument("--horizons", default="5,10,20")
    ap.add_argument("--solver", default="compiled", help="guidance.solver of 'ours'")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the finite-difference baseline (slow at H = 20): its columns "
                    "are then NaN times and the previous implementation's objective")
    ap.add_argument("--policies", default="none,penalty,hierarchical,constrained")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    limit_blas_threads()  # numpy was imported before the package could cap BLAS threads
    print(f"scenario {args.scenario}, seed {args.seed}; ours = guidance.solver {args.solver}; "
          "prev = the same policy on SLSQP (guidance.solver slsqp);\n"
          "base = SLSQP + finite differences over the plain objective, same start; "
          "times = process CPU ms;\n"
          "objective = mean log f (f_H for penalty) over the decisions compared;\n"
          "hierarchical's avoid cycles are (19) over u_0, solved the same way, not compared;\n"
          "ours>=base: share of decisions where ours is within 1e-4 of the baseline or better;\n"
          "alone: ours timed back to back, nothing between decisions; zone: constrained's "
          "median over the decisions with a zone within reach, ours / prev (count)")
    print(f"{'policy':<13}{'H':>3}{'n':>5}{'ours med':>10}{'ours p99':>10}{'prev med':>10}"
          f"{'prev p99':>10}{'base med':>10}{'base p99':>10}{'obj ours':>10}{'obj prev':>10}"
          f"{'obj base':>10}{'ours>=base':>11}{'base infeasible':>16}{'alone med':>11}"
          f"{'zone ours/prev (n)':>22}")
    for h in (int(x) for x in args.horizons.split(",")):
        for p in args.policies.split(","):
            r = bench(args.scenario, p, h, args.seed, args.solver, not args.no_baseline)
            print(f"{p:<13}{h:>3}{r['n']:>5}{r['ours_median_ms']:>9.2f}m{r['ours_p99_ms']:>9.2f}m"
                  f"{r['prev_median_ms']:>9.2f}m{r['prev_p99_ms']:>9.2f}m"
                  f"{r['base_median_ms']:>9.2f}m{r['base_p99_ms']:>9.2f}m"
                  f"{r['ours_objective']:>10.4f}{r['prev_objective']:>10.4f}"
                  f"{r['base_objective']:>10.4f}"
                  f"{r['ours_not_worse']:>10.0%}{r['base_infeasible']:>16d}"
                  f"{r['solo_median_ms']:>10.2f}m"
                  + (f"{r['zone_ours_median_ms']:>8.2f}m/{r['zone_prev_median_ms']:.2f}m "
                     f"({r['zone_n']})" if r["zone_n"] else ""))
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
