"""Shared by every test layer: the hypothesis profiles, and the compiled guidance
kernels built (or loaded from numba's cache) once before any test, so no companion a
test starts compiles them against its timeouts.

``CI`` set (``.ci/run`` runs with CI=true): the "ci" profile, derandomised (the same
examples every run, so a CI failure reproduces), printing the reproduction blob, with
a deadline loose enough for a loaded two-core machine. Otherwise hypothesis's default.
"""

from __future__ import annotations

import os
from datetime import timedelta

import pytest
from hypothesis import HealthCheck, settings

from companion.maths.kernels import warm_up

settings.register_profile(
    "ci",
    derandomize=True,
    print_blob=True,
    deadline=timedelta(seconds=2),
    suppress_health_check=[HealthCheck.too_slow],
)

if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernels() -> None:
    warm_up()
