"""The error of the UAV position the simulated autopilot reports (scenario ``navigation``).

A GNSS-aided navigation solution is off by a slowly wandering bias plus fast noise.
Per horizontal axis the error is a first-order Gauss-Markov bias ``b`` of std
``bias_std_m`` and correlation time ``bias_tau_s``, discretised exactly over each
physics step ``dt``::

    b[k+1] = a b[k] + sqrt(1 - a^2) bias_std_m w[k],   a = exp(-dt / bias_tau_s),

started from its stationary distribution, plus white noise of std ``white_std_m``
drawn afresh each physics step. The error is a function of the physics steps only,
not of how often it is read, so a MAVLink run (GLOBAL_POSITION_INT at its stream
rate) and an in-process run of the same seed report the same positions at the same
times. The radar measures from the true position.
"""

from __future__ import annotations

import numpy as np

from companion.estimation import RadarModel
from companion.types import FloatArray, UAVState
from sim_autopilot.world.noise import BlockNormals, MarkovDecay
from sim_autopilot.world.scenario import Navigation, Scenario

__all__ = ["NAVIGATION_STREAM", "NavigationError", "navigation_rng", "radar_model_for"]

#: Spawn key of the navigation error's random stream (apart from the world's others).
NAVIGATION_STREAM = 1002


def navigation_rng(seed: int) -> np.random.Generator:
    """The navigation error's random stream of run ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(NAVIGATION_STREAM,)))


class NavigationError:
    """Gauss-Markov bias plus white noise on the reported north/east position.

    Python floats, the draws taken from the stream in blocks (:mod:`sim_autopilot.world.noise`):
    the physics loop steps it at every physics step.
    """

    def __init__(self, spec: Navigation | None, rng: np.random.Generator) -> None:
        self._spec = spec
        self._bias = (0.0, 0.0)
        self._white = (0.0, 0.0)
        self._normals = BlockNormals(rng, 4)  # bias north, east; white north, east
        self._decay = MarkovDecay(spec.bias_tau_s, spec.bias_std_m) if spec else None
        if spec is not None:
            b = rng.standard_normal(2) * spec.bias_std_m
            w = rng.standard_normal(2) * spec.white_std_m
            self._bias = (float(b[0]), float(b[1]))
            self._white = (float(w[0]), float(w[1]))

    @property
    def active(self) -> bool:
        return self._spec is not None

    @property
    def offset(self) -> FloatArray:
        """The current error (m, north and east): reported minus true position."""
        return np.array([self._bias[0] + self._white[0], self._bias[1] + self._white[1]])

    def step(self, dt: float) -> None:
        """Advance the bias by ``dt`` and draw the white noise of the new step."""
        spec = self._spec
        if spec is None or self._decay is None:
            return
        a, gain = self._decay(dt)
        w, k = self._normals.take()
        b0, b1 = self._bias
        self._bias = (a * b0 + gain * w[k], a * b1 + gain * w[k + 1])
        std = spec.white_std_m
        self._white = (std * w[k + 2], std * w[k + 3])

    def reported(self, state: UAVState) -> UAVState:
        """``state`` as the navigation solution reports it (the velocity is exact)."""
        if self._spec is None:
            return state
        dn = self._bias[0] + self._white[0]
        de = self._bias[1] + self._white[1]
        return UAVState(state.north + dn, state.east + de, state.speed, state.course)


def radar_model_for(scenario: Scenario) -> RadarModel:
    """The companion's radar model for a sim run of ``scenario``: its radar stds and
    the navigation error it flies with (the white part in R, the bias as a consider
    variance). The sim holds the altitude exactly, so the height is taken as exact."""
    nav = scenario.navigation
    return RadarModel(
        scenario.radar.sigma_r,
        scenario.radar.sigma_phi,
        uav_position_std_m=0.0 if nav is None else nav.white_std_m,
        uav_position_bias_std_m=0.0 if nav is None else nav.bias_std_m,
        uav_height_std_m=0.0,
    )
