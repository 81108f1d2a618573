"""The campaign on a dask.distributed cluster gives the same runs as local execution."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from companion.testing.site import short_scenario
from sim_autopilot.runs.campaign import run_campaign, run_tasks, tasks_for
from sim_autopilot.testing.processes import child_env
from sim_autopilot.world.scenario import Scenario, parse_scenario

distributed = pytest.importorskip("distributed")
pytest.importorskip("dask")

SCENARIO: dict[str, Any] = short_scenario("dask_short", 15, obstacle=(-10, 190))
POLICIES = ["none", "hierarchical"]
COMPARED = ("mean_distance_error_m", "danger_waypoints", "nofly_waypoints",
            "min_nofly_clearance_m")


def scenario() -> Scenario:
    return parse_scenario(SCENARIO, "dask_short")


@pytest.fixture(scope="module")
def cluster() -> Any:
    # spawned workers must import the project from this checkout
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = child_env()["PYTHONPATH"]
    try:
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as c:
            yield c
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


@pytest.mark.timeout(120)
def test_dask_executor_gives_the_same_runs_as_local_execution(cluster: Any) -> None:
    tasks = tasks_for(scenario(), POLICIES, 2, 21, None)
    done: list[int] = []
    remote = run_tasks(tasks, executor="dask", scheduler=cluster.scheduler_address,
                       progress=lambda d, n: done.append(d))
    local = run_tasks(tasks, workers=1)
    assert sorted(done) == list(range(1, len(tasks) + 1))
    assert len(remote) == len(local) == len(tasks)
    for t, r, loc in zip(tasks, remote, local, strict=True):
        assert (r.policy, r.run, r.seed) == (t.policy, t.run, t.seed)  # task order kept
        for key in COMPARED:
            assert r.metrics[key] == loc.metrics[key], (t.policy, t.run, key)
        assert r.waypoints == loc.waypoints
        assert r.estimates == loc.estimates
    # the cluster is the one asked for: two worker processes
    assert len(cluster.workers) == 2
    # the scenario is not trivial: the unconstrained policy meets the zone
    assert any(r.metrics["danger_waypoints"] > 0 for r in local if r.policy == "none")


@pytest.mark.timeout(120)
def test_run_campaign_on_dask_writes_the_same_summary(cluster: Any, tmp_path: Path) -> None:
    sc = scenario().model_copy(update={"duration_s": 6.0})
    a = run_campaign(sc, ["hierarchical"], 2, 3, tmp_path / "dask", executor="dask",
                     scheduler=cluster.scheduler_address, progress=False, plots=False)
    b = run_campaign(sc, ["hierarchical"], 2, 3, tmp_path / "local", progress=False,
                     plots=False)
    for pa, pb in zip(a["policies"]["hierarchical"]["per_run"],
                      b["policies"]["hierarchical"]["per_run"], strict=True):
        assert (pa["run"], pa["seed"]) == (pb["run"], pb["seed"])
        for key in COMPARED:
            assert pa[key] == pb[key], key
    assert (tmp_path / "dask" / "summary.json").is_file()
