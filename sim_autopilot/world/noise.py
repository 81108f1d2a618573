"""Noise for the physics loop in Python floats: standard normals drawn from a stream in
blocks, and the coefficients of a first-order Gauss-Markov process.

A Generator's normals come in the same sequence however they are grouped, so drawing
:data:`BLOCK` steps at a time gives the numbers a draw per step would, without numpy's
per-call cost at every physics step.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["BLOCK", "BlockNormals", "MarkovDecay"]

#: Physics steps of noise drawn at a time.
BLOCK = 64


class BlockNormals:
    """Standard normals from ``rng``, ``width`` per step."""

    def __init__(self, rng: np.random.Generator, width: int) -> None:
        self._rng = rng
        self._width = width
        self._noise: list[float] = []
        self._k = 0  # next unused draw in _noise

    def take(self) -> tuple[list[float], int]:
        """The buffer and the index of this step's ``width`` draws in it."""
        k = self._k
        if k + self._width > len(self._noise):
            self._noise = self._rng.standard_normal(self._width * BLOCK).tolist()
            k = 0
        self._k = k + self._width
        return self._noise, k


class MarkovDecay:
    """``(a, gain)`` of ``x' = a x + gain w`` over a step ``dt`` for a stationary
    Gauss-Markov process of correlation time ``tau`` and std ``std``: ``a = e^(-dt/tau)``,
    ``gain = std sqrt(1 - a^2)``; kept for the last ``dt`` (the physics step is fixed)."""

    def __init__(self, tau: float, std: float) -> None:
        self.tau = tau
        self.std = std
        self._last: tuple[float, float, float] | None = None  # (dt, a, gain)

    def __call__(self, dt: float) -> tuple[float, float]:
        last = self._last
        if last is None or last[0] != dt:
            a = math.exp(-dt / self.tau)
            last = self._last = (dt, a, self.std * math.sqrt(1.0 - a * a))
        return last[1], last[2]
