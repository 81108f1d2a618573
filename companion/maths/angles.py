"""Angle helpers (radians, clockwise from north)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap_pi(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def wrap_pi_array(angle: ArrayLike) -> NDArray[np.float64]:
    """Vectorised :func:`wrap_pi`."""
    a = np.mod(np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi)
    a = np.where(a <= 0.0, a + 2.0 * np.pi, a)
    return a - np.pi


def bearing(d_north: float, d_east: float) -> float:
    """Bearing of the vector (north, east), clockwise from north, in (-pi, pi]."""
    return wrap_pi(math.atan2(d_east, d_north))
