"""The network-fault acceptance as a statistic: the median, over seeded fault runs, of
the distance error relative to the clean run's.

One run is noisy (0.9-3.5x over nine runs in docs/reliability.md: a lost radar report
during acquisition costs metres), so the target, an error at most twice the clean
run's, is judged on the median of several runs with independent fault seeds.
``tests/system/test_faults.py`` runs a small median (CI time);
``python benchmarks/fault_matrix.py --only clean --network-seeds 9`` the full one.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from companion.testing.rig import NETWORK, Outcome, run_network

__all__ = ["NETWORK_TARGET", "error_ratios", "median_ratio"]

#: The issue's target: the median error with network faults at most twice the clean one.
NETWORK_TARGET = 2.0


async def error_ratios(workdir: Path, clean: Outcome, proxy_seeds: Iterable[int],
                       **run: Any) -> list[tuple[Outcome, float]]:
    """Each fault run (``NETWORK``, one per proxy seed, ``run`` passed on to
    :func:`~companion.testing.rig.run_network`) and its error ratio to ``clean``'s."""
    assert clean.error_m, "the clean run has no distance error to compare with"
    out = []
    for seed in proxy_seeds:
        faulty = await run_network(workdir / f"seed-{seed}", NETWORK, proxy_seed=seed, **run)
        assert faulty.error_m is not None, f"fault run {seed} did not finish"
        out.append((faulty, faulty.error_m / clean.error_m))
    return out


def median_ratio(runs: list[tuple[Outcome, float]]) -> float:
    return statistics.median(r for _, r in runs)
