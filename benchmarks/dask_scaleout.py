"""Campaign scale-out on a dask LocalCluster: runs per second at 1 and 2 workers, and
the overhead per task.

The same tasks (``--runs`` runs of one policy on the scenario, shortened to
``--duration-s`` so the whole benchmark takes minutes) are run three ways: in this
process one after another (the compute time), then through
:func:`sim_autopilot.runs.campaign.run_tasks` with ``executor="dask"`` on a LocalCluster of
1 and of 2 single-threaded worker processes. Overhead per task = (1-worker dask wall
time - in-process time) / tasks: scheduling, pickling the task and its result, and
the worker's first import. The cluster's start-up is timed apart.

    python benchmarks/dask_scaleout.py [--runs 12] [--duration-s 60] [--policy hierarchical]
"""

from __future__ import annotations

import argparse
import math
import time

from distributed import LocalCluster

from companion import limit_blas_threads
from sim_autopilot.runs.campaign import Task, run_tasks, tasks_for
from sim_autopilot.world.scenario import load_scenario


def timed(tasks: list[Task], **kw: object) -> float:
    t0 = time.perf_counter()
    run_tasks(tasks, **kw)  # type: ignore[arg-type]
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="reference")
    ap.add_argument("--policy", default="hierarchical")
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--workers", default="1,2", help="cluster sizes, comma-separated")
    ap.add_argument("--no-serial", action="store_true",
                    help="skip the in-process run (and so the overhead figure)")
    args = ap.parse_args()
    limit_blas_threads()
    scenario = load_scenario(args.scenario)
    scenario = scenario.model_copy(update={"duration_s": args.duration_s})
    tasks = tasks_for(scenario, [args.policy], args.runs, 0, None)
    print(f"{len(tasks)} runs of {args.policy} on {scenario.name} ({args.duration_s:g} s each)")
    serial = one = math.nan
    if not args.no_serial:
        timed(tasks[:1], workers=1)  # first-call costs (imports, caches) out of the figure
        serial = one = timed(tasks, workers=1)
        print(f"in-process serial {serial:.1f} s = {len(tasks) / serial:.2f} runs/s")
    for workers in (int(w) for w in args.workers.split(",")):
        t0 = time.perf_counter()
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            start = time.perf_counter() - t0
            wall = timed(tasks, executor="dask", scheduler=cluster.scheduler_address)
        if workers == 1:
            one = wall
        print(f"dask LocalCluster {workers} worker(s): start-up {start:.1f} s, "
              f"{wall:.1f} s = {len(tasks) / wall:.2f} runs/s, speed-up over 1 worker "
              f"{one / wall:.2f}x")
        if workers == 1 and not args.no_serial:
            print(f"  overhead per task (1 worker - serial) / tasks: "
                  f"{1e3 * (wall - serial) / len(tasks):.0f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
