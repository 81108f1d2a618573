"""The air's motion in the simulated world: a steady wind plus a horizontal gust.

A scenario's ``wind: {speed_mps, from_deg, gust_std_mps}`` (absent: calm). The gust's
north and east components are independent first-order Gauss-Markov processes of standard
deviation ``gust_std_mps`` and correlation time ``L / V``: the Dryden model's
longitudinal spectrum (MIL-F-8785C) seen by an aircraft flying at airspeed ``V`` through
a frozen field of scale length ``L``, with the low-altitude scale
``L = h / (0.177 + 0.000823 h)^1.2`` (``h`` in feet, 10-1000 ft). The lateral Dryden
spectrum is second order; one first-order process for both axes is the simplification.
The gust starts from its stationary distribution and is discretised exactly,
``g_{k+1} = a g_k + sigma sqrt(1 - a^2) w_k`` with ``a = exp(-dt / tau)``.

The draws come from a stream of their own (:func:`wind_rng`), so adding wind to a
scenario leaves every other random sequence of a seed unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from companion.types import FloatArray
from sim_autopilot.world.noise import BlockNormals, MarkovDecay
from sim_autopilot.world.scenario import Wind

#: Spawn key of the wind's random stream, far from the world's own spawned children.
WIND_STREAM = 1001
_FT = 0.3048


def wind_rng(seed: int) -> np.random.Generator:
    """The wind's random stream of run ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(WIND_STREAM,)))


def dryden_scale_length(altitude_m: float) -> float:
    """The Dryden low-altitude horizontal turbulence scale length (m) at ``altitude_m``."""
    h = min(max(altitude_m / _FT, 10.0), 1000.0)
    return h / (0.177 + 0.000823 * h) ** 1.2 * _FT


def wind_vector(wind: Wind) -> tuple[float, float]:
    """The steady wind's velocity (m/s north, east: where it blows TO)."""
    to = math.radians(wind.from_deg) + math.pi
    return wind.speed_mps * math.cos(to), wind.speed_mps * math.sin(to)


class WindField:
    """The wind at the vehicle: :attr:`velocity` (north, east m/s), advanced by :meth:`step`.

    The gust is kept in python floats, its draws taken from the stream in blocks
    (:mod:`sim_autopilot.world.noise`): the physics loop reads and steps it at every physics
    step.
    """

    def __init__(self, wind: Wind | None, rng: np.random.Generator, *,
                 altitude_m: float, airspeed: float) -> None:
        self.active = wind is not None
        self.mean = wind_vector(wind) if wind is not None else (0.0, 0.0)
        self.gust_std = wind.gust_std_mps if wind is not None else 0.0
        self.tau = dryden_scale_length(altitude_m) / max(airspeed, 1.0)
        self._normals = BlockNormals(rng, 2)
        self._decay = MarkovDecay(self.tau, self.gust_std)
        g = rng.standard_normal(2) * self.gust_std if self.gust_std > 0.0 else np.zeros(2)
        self._gust = (float(g[0]), float(g[1]))

    @property
    def gust(self) -> FloatArray:
        """The gust now (m/s north, east)."""
        return np.array(self._gust)

    @property
    def velocity(self) -> tuple[float, float]:
        """The air's velocity now (m/s north, east): steady wind plus gust."""
        return self.mean[0] + self._gust[0], self.mean[1] + self._gust[1]

    def step(self, dt: float) -> None:
        """Advance the gust by ``dt`` seconds (nothing to do without one)."""
        if self.gust_std <= 0.0:
            return
        a, gain = self._decay(dt)
        w, k = self._normals.take()
        g0, g1 = self._gust
        self._gust = (a * g0 + gain * w[k], a * g1 + gain * w[k + 1])
