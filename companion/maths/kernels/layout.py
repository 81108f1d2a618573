"""How a problem reaches the kernels: the layout of their arrays, and the short names
the kernels give them.

- ``st`` (:data:`STATE_SIZE`,), the problem's *state*: the UAV's air-relative
  ``n, e, v, theta``, ``dt``, speed limits, wind, radar ``sigma_r, sigma_phi,
  r_floor``, ``G_0`` (11, 12, 22), the radar's height, the penalty's ``alpha, c1, c2,
  scale``, the model (1 exact, 0 as printed), the criterion (1 A-optimal, 0
  D-optimal); indexed by the constants below
  (:meth:`companion.guidance.problem.DecisionProblem.kernel_state` fills it);
- ``targets`` (H+2, 2): the predicted target positions;
- ``centres`` (K, H+2, 2) and ``maps`` (K, 6): each zone's predicted centres and its
  grown danger ellipse's map to the unit circle ``a00, a01, a10, a11`` with the zone's
  velocity (:func:`companion.guidance.problem.ellipse_maps`); K = 0 for tracking alone
  (:func:`empty_zones`).

Work arrays of the rollout, one row per step j = 0..H:

- ``tb``: ``tan(bank_j)``;
- ``sc`` (H+1, 4) complex, the exact *step's complex* parts: the move and its
  derivatives wrt ``(v0, a, b)``;
- ``sr`` (H+1, 7), the exact *step's real* parts: the turn, the end speed, the turn's
  derivatives wrt ``(v0, a, b)`` and the speed's wrt ``(v0, a)``
  (:func:`companion.maths.kernels.arcs.store_step`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from companion.types import FloatArray

# Indices into ``state``.
N0, E0, V0, TH0, DT, LO, HI, WN, WE, SR, SP, RF, G11, G12, G22, HEIGHT, ALPHA, C1, C2, \
    SCALE, EXACT, AOPT = range(22)
STATE_SIZE = 22


@lru_cache(maxsize=32)
def empty_zones(horizon: int) -> tuple[FloatArray, FloatArray]:
    """``centres`` and ``maps`` for no zone (tracking alone); empty, so shared."""
    return np.zeros((0, horizon + 2, 2)), np.zeros((0, 6))
