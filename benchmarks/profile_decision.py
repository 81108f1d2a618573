"""Where a decision's time goes, and where a campaign run's time goes (cProfile).

Part 1 records the decision problems a reference-scenario run meets (as
benchmarks/decision_time.py does), solves them again under cProfile per policy and
horizon, and splits the solve time by where it was spent: the objective and gradient
(``companion/maths``), the solver (scipy's SLSQP and its Python wrapper, or the
solvers of ``companion/guidance/solvers``), numpy on tiny arrays, and the policies'
own code (starts, constraints, glue).

Part 2 profiles one whole in-process run per policy and splits its time into the
decision (``policy.decide``), the problem set-up (``build_problem``), the target
filter, the sim (world and GUIDED modes), the wire codecs and the rest.

    python benchmarks/profile_decision.py [--horizons 5,10,20] [--solver slsqp] [--runs]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import sys
import time
from collections import defaultdict

# Run as a script, this folder is on the import path: the problems are decision_time's.
from decision_time import record

from companion import limit_blas_threads
from companion.guidance import make_policy
from sim_autopilot.runs.inprocess import guidance_config_for, run_one
from sim_autopilot.world.scenario import load_scenario

#: (category, substrings of a profiled function's file), first match wins.
DECISION_GROUPS = (
    ("objective+gradient", ("companion/maths/",)),
    ("solver (scipy)", ("scipy/",)),
    ("solver (ours)", ("companion/guidance/solvers",)),
    ("numpy", ("numpy/",)),
    ("zones", ("companion/zones/",)),
    ("policy code", ("companion/guidance/",)),
)
RUN_GROUPS = (
    ("objective+gradient", ("companion/maths/",)),
    ("solver", ("scipy/optimize", "companion/guidance/solvers")),
    ("policies", ("companion/guidance/policies",)),
    ("problem set-up", ("companion/guidance/problem.py", "companion/guidance/core.py",
                        "companion/zones/")),
    ("filter", ("companion/estimation", "filterpy/")),
    ("sim (world, modes, schedule)", ("sim_autopilot/",)),
    ("wire codecs", ("companion/mavlink/", "pymavlink/")),
    ("loop and step", ("companion/loop.py", "companion/step.py", "companion/vehicle/",
                       "companion/decision_log")),
    ("numpy", ("numpy/",)),
)


def split(profile: cProfile.Profile, groups: tuple[tuple[str, tuple[str, ...]], ...]
          ) -> tuple[float, dict[str, float]]:
    """Total profiled time and its split by the file each function's own time was in."""
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]

    def group(filename: str) -> str:
        return next((g for g, keys in groups if any(k in filename for k in keys)), "other")

    out: dict[str, float] = defaultdict(float)
    total = 0.0
    for (filename, _, _), (_, _, tottime, _, callers) in stats.items():
        total += tottime
        if filename == "~" and callers:  # a builtin (math.cos, list.append): its callers'
            for (cfile, _, _), (_, _, ctt, _) in callers.items():
                out[group(cfile)] += ctt
        else:
            out[group(filename)] += tottime
    return total, dict(out)


def cumulative(profile: cProfile.Profile, funcname: str, file_part: str) -> float:
    """Cumulative time of the function ``funcname`` defined in a file containing ``file_part``."""
    stats = pstats.Stats(profile).stats  # type: ignore[attr-defined]
    return sum(ct for (f, _, fn), (_, _, _, ct, _) in stats.items()
               if fn == funcname and file_part in f)


def profile_decisions(horizons: list[int], policies: list[str], solver: str | None) -> None:
    cols = [g for g, _ in DECISION_GROUPS] + ["other"]
    print("Part 1: decision time split (shares of the profiled solve time; profiled ms/decision "
          "is inflated by cProfile)")
    print(f"{'policy':<13}{'H':>3}{'n':>5}{'ms/dec':>8}" + "".join(f"{c[:18]:>20}" for c in cols))
    for h in horizons:
        for name in policies:
            problems = record("reference", name, 0, h)
            cfg = guidance_config_for(load_scenario("reference"), name).with_guidance(horizon=h)
            if solver is not None:
                cfg = cfg.with_guidance(solver=solver)  # type: ignore[arg-type]
            policy = make_policy(cfg)
            prof = cProfile.Profile()
            prof.enable()
            for problem, warm in problems:
                policy.decide(problem, warm)
            prof.disable()
            total, parts = split(prof, DECISION_GROUPS)
            print(f"{name:<13}{h:>3}{len(problems):>5}{1e3 * total / len(problems):>8.2f}"
                  + "".join(f"{parts.get(c, 0.0) / total:>20.0%}" for c in cols))
            sys.stdout.flush()


def profile_runs(policies: list[str], solver: str | None) -> None:
    scenario = load_scenario("reference")
    cols = [g for g, _ in RUN_GROUPS] + ["other"]
    print("\nPart 2: one reference run (seed 0) per policy, shares of the profiled run time; "
          "decide/build = cumulative shares of policy.decide and build_problem;\n"
          "rest ms = the run's CPU less its decisions', unprofiled (the median of 3 runs, "
          "seeds 1-3, after one to warm up)")
    print(f"{'policy':<13}{'run s':>7}{'decide':>8}{'build':>7}{'rest ms':>9}"
          + "".join(f"{c[:16]:>18}" for c in cols))
    for name in policies:
        cfg = guidance_config_for(scenario, name)
        if solver is not None:
            cfg = cfg.with_guidance(solver=solver)  # type: ignore[arg-type]
        run_one(scenario, name, 0, cfg)
        rest = []
        for seed in (1, 2, 3):
            t0 = time.process_time()
            res = run_one(scenario, name, seed, cfg)
            rest.append(time.process_time() - t0 - sum(res.decision_times))
        prof = cProfile.Profile()
        prof.enable()
        run_one(scenario, name, 0, cfg)
        prof.disable()
        total, parts = split(prof, RUN_GROUPS)
        decide = cumulative(prof, "decide", "companion/guidance/core.py")
        build = cumulative(prof, "build_problem", "companion/guidance/problem.py")
        print(f"{name:<13}{total:>7.2f}{decide / total:>8.0%}{build / total:>7.0%}"
              f"{statistics.median(rest) * 1e3:>9.0f}"
              + "".join(f"{parts.get(c, 0.0) / total:>18.0%}" for c in cols))
        sys.stdout.flush()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", default="5,10,20")
    ap.add_argument("--policies", default="none,penalty,hierarchical,constrained")
    ap.add_argument("--solver", default=None, help="guidance solver (default: the default)")
    ap.add_argument("--runs", action="store_true", help="also profile whole runs (part 2)")
    args = ap.parse_args()
    limit_blas_threads()
    policies = args.policies.split(",")
    profile_decisions([int(x) for x in args.horizons.split(",")], policies, args.solver)
    if args.runs:
        profile_runs(policies, args.solver)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
