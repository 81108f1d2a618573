"""The network-fault acceptance as a statistic: the median distance error of seeded fault
runs against the median of clean runs.

One run is noisy (a radar report lost during acquisition, while the velocity is not
yet known, costs metres; a lost second near the obstacle can send the UAV the long way
round: docs/reliability.md has the spread), so the acceptance is judged on medians:
:func:`network_acceptance` runs clean and fault runs several at a time (a rig is
light: two processes mostly waiting on the wall clock), every batch mixing both so
that every run sees the same load, and :class:`Acceptance` gives the ratio of the
median fault error to the median clean error. ``tests/system/test_faults.py`` holds
it to its target in CI; ``python benchmarks/fault_matrix.py --only clean
--network-seeds N`` runs it with N of your choice.
"""

from __future__ import annotations

import asyncio
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim_autopilot.testing.faultproxy import Faults
from sim_autopilot.testing.rig import Outcome, run_network

__all__ = ["AT_ONCE", "Acceptance", "network_acceptance"]

#: Rigs run at once by :func:`network_acceptance` (each: the sim, the companion, and
#: the proxy in this process). The proxies share this process's event loop, whose lag
#: adds to the faults' jitter, more so in a busy test process than from a script
#: (docs/reliability.md): three at once, not four; the proxy in a process of its own
#: would remove the question.
AT_ONCE = 3


@dataclass(frozen=True)
class Acceptance:
    """Clean and fault runs, and the ratio of their median errors."""

    clean: list[Outcome]
    faults: list[Outcome]

    @staticmethod
    def _errors(runs: Sequence[Outcome]) -> list[float]:
        errors = [r.error_m for r in runs]
        assert all(e for e in errors), f"a run did not finish: {errors}"
        return [float(e) for e in errors if e]

    @property
    def clean_errors(self) -> list[float]:
        return self._errors(self.clean)

    @property
    def fault_errors(self) -> list[float]:
        return self._errors(self.faults)

    @property
    def ratio(self) -> float:
        return statistics.median(self.fault_errors) / statistics.median(self.clean_errors)

    def describe(self) -> str:
        return (f"median fault error {statistics.median(self.fault_errors):.3f} m over "
                f"{len(self.faults)} seeds ({', '.join(f'{e:.3f}' for e in self.fault_errors)})"
                f", median clean {statistics.median(self.clean_errors):.3f} m over "
                f"{len(self.clean)} ({', '.join(f'{e:.3f}' for e in self.clean_errors)}): "
                f"ratio {self.ratio:.2f}")


async def network_acceptance(workdir: Path, faults: Faults, proxy_seeds: Sequence[int], *,
                             clean_runs: int = 4, at_once: int = AT_ONCE,
                             **run: Any) -> Acceptance:
    """``clean_runs`` clean runs and one run with ``faults`` per proxy seed, ``at_once``
    at a time, the clean ones spread over the batches (``run`` is passed on to
    :func:`~sim_autopilot.testing.rig.run_network`)."""
    jobs: list[tuple[str, int]] = [("clean", k) for k in range(clean_runs)]
    seeded = [("seed", s) for s in proxy_seeds]
    # Interleave: each batch gets its share of clean runs, so load is alike for both.
    order: list[tuple[str, int]] = []
    per_batch = max(1, len(seeded) // max(1, clean_runs))
    while jobs or seeded:
        if jobs:
            order.append(jobs.pop(0))
        order.extend(seeded[:per_batch])
        del seeded[:per_batch]

    async def one(kind: str, k: int) -> tuple[str, Outcome]:
        if kind == "clean":
            return kind, await run_network(workdir / f"clean-{k}", None, **run)
        return kind, await run_network(workdir / f"seed-{k}", faults, proxy_seed=k, **run)

    done: list[tuple[str, Outcome]] = []
    for i in range(0, len(order), at_once):
        done += await asyncio.gather(*(one(*job) for job in order[i:i + at_once]))
    return Acceptance([o for kind, o in done if kind == "clean"],
                      [o for kind, o in done if kind == "seed"])
