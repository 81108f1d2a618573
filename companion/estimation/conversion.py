"""A radar measurement where the filter fuses it: the slant range on the ground, the
polar measurement as a debiased position, and the error of the UAV position it is
placed at (the degE7 rounding of GLOBAL_POSITION_INT and the navigation noise)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from companion.types import FloatArray

if TYPE_CHECKING:
    from companion.estimation.settings import RadarModel


#: m, the step of a degE7 latitude on the wire (GLOBAL_POSITION_INT lat/lon): the UAV
#: position the companion fuses from is rounded to it. A longitude step is this times
#: cos(latitude), so the latitude step bounds both axes.
DEGE7_STEP_M = math.radians(1e-7) * 6_378_137.0


def uav_position_variance(radar: RadarModel) -> float:
    """Per-axis variance of the reported UAV position error that is new at each radar
    measurement: uniform degE7 rounding (``step^2 / 12``) plus the navigation noise."""
    return DEGE7_STEP_M**2 / 12.0 + radar.uav_position_std_m**2


def slant_to_ground(s: float, var_s: float, h: float, var_h: float) -> tuple[float, float]:
    """Ground range ``g = sqrt(s^2 - h^2)`` of slant range ``s`` from height ``h``, and its
    variance; finite and ``g >= 0`` for every geometry.

    Works on ``u = g^2 = s^2 - h^2``, whose variance to first order is
    ``var_u = 4 (s^2 var_s + h^2 var_h)`` and well behaved overhead. ``g`` is
    ``sqrt(max(u, 0))`` (a negative ``u`` is noise: the target is under the UAV) and
    ``var_g = var_u / (4 g^2 + 2 sd_u)``: far out the linearised
    ``(s^2 var_s + h^2 var_h) / g^2``; overhead, where that diverges, ``sd_u / 2``,
    the spread of ``sqrt(u)`` for ``u`` within a std of 0.
    """
    u = s * s - h * h
    var_u = 4.0 * (s * s * var_s + h * h * var_h)
    g = math.sqrt(max(u, 0.0))
    den = 4.0 * g * g + 2.0 * math.sqrt(var_u)
    var_g = var_u / den if den > 0.0 else 0.0
    return g, var_g


def polar_to_position(r: float, b: float, r_cov: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Debiased (n, e) offset of a range/bearing measurement and its covariance.

    ``r_cov`` is diag(var_r, var_b). The mean of ``cos(b + w)`` for ``w ~ N(0, var_b)``
    is ``cos(b) exp(-var_b/2)``; dividing by that factor removes the conversion bias.
    The covariance is the first-order one, ``J R J^T``, at the debiased point.
    """
    # Bearing variance capped at 1 rad^2: beyond it the bearing says nothing and the
    # debiasing factor would overflow.
    lam = math.exp(0.5 * min(float(r_cov[1, 1]), 1.0))
    c, s = math.cos(b), math.sin(b)
    rr = r * lam
    jac = np.array([[c, -rr * s], [s, rr * c]])
    return rr * np.array([c, s]), jac @ r_cov @ jac.T
