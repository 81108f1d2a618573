"""Fisher information of range/bearing radar measurements, eqs. (9)-(12).

With ``s = x^2 + y^2`` the squared relative range (x north, y east), (9)-(11) give

    dG = (4/s + 1/(s sigma_r^2)) dG_r + 1/(s sigma_phi^2) dG_phi
    dG_r   = [[x^2, xy], [xy, y^2]] / s
    dG_phi = [[y^2, -xy], [-xy, x^2]] / s^2

which is the Fisher information of one measurement (4) with the range-dependent
covariance (6): the ``4/s`` term comes from the covariance's own dependence on range.
``r_floor`` regularises ``s -> s + r_floor^2`` so nothing diverges with the UAV right
above the target (r -> 0); with ``r_floor`` well below the ranges flown, the
objective is unchanged where it matters.

A radar at ``height`` h above the target's ground measures the slant range
``rho = sqrt(s + h^2)`` (std ``sigma_r rho``) and the horizontal bearing (std
``sigma_phi rho``). With ``q = s + h^2`` the information on the ground position is

    dG = (4 + 1/sigma_r^2) [[x^2, xy], [xy, y^2]] / q^2
         + 1/sigma_phi^2 [[y^2, -xy], [-xy, x^2]] / (q s^2)

(``docs/algorithm.md`` derives it); ``height = 0`` is (9)-(11) exactly.

Increments are returned as their three distinct components (11, 12, 22), vectorised
over a leading axis of waypoints.
"""

from __future__ import annotations

import numpy as np

from companion.types import FloatArray


def _coefficients(
    rel: FloatArray, sigma_r: float, sigma_phi: float, r_floor: float, height: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """What dG (9)-(11) and its gradient are built of: ``x, y`` (north, east of
    ``rel``), ``s = x^2 + y^2 + r_floor^2``, ``q = s + height^2`` and the weights
    ``a2 = (4 + 1/sigma_r^2) / q^2`` of dG_r and ``a3 = 1 / (sigma_phi^2 q s^2)`` of
    dG_phi."""
    x = rel[..., 0]
    y = rel[..., 1]
    s = x * x + y * y + r_floor * r_floor
    q = s + height * height
    kr = 4.0 + 1.0 / (sigma_r * sigma_r)
    kp = 1.0 / (sigma_phi * sigma_phi)
    a2 = kr / (q * q)
    a3 = kp / (q * s * s)
    return x, y, s, q, a2, a3


def fim_increment(
    rel: FloatArray, sigma_r: float, sigma_phi: float, r_floor: float = 0.0,
    height: float = 0.0,
) -> FloatArray:
    """dG of (9) for relative positions ``rel`` (shape (N, 2)) -> (N, 3) as (g11, g12, g22);
    slant geometry from a radar ``height`` m above the target's ground (0: planar)."""
    x, y, _, _, a2, a3 = _coefficients(rel, sigma_r, sigma_phi, r_floor, height)
    g11 = a2 * x * x + a3 * y * y
    g12 = (a2 - a3) * x * y
    g22 = a2 * y * y + a3 * x * x
    return np.stack([g11, g12, g22], axis=-1)


def fim_increment_grad(
    rel: FloatArray, sigma_r: float, sigma_phi: float, r_floor: float = 0.0,
    height: float = 0.0,
) -> FloatArray:
    """d(dG)/d(rel): shape (N, 3, 2), components (g11, g12, g22) by (x, y)."""
    x, y, s, q, a2, a3 = _coefficients(rel, sigma_r, sigma_phi, r_floor, height)
    # d a2 / dx = -b2 x and d a3 / dx = -b3 x (the same with y)
    b2 = 4.0 * a2 / q
    b3 = 2.0 * a3 * (1.0 / q + 2.0 / s)
    xx, yy = x * x, y * y
    out = np.empty((*x.shape, 3, 2))
    out[..., 0, 0] = 2.0 * a2 * x - b2 * xx * x - b3 * x * yy
    out[..., 0, 1] = -b2 * xx * y + 2.0 * a3 * y - b3 * yy * y
    out[..., 1, 0] = (a2 - a3) * y - (b2 - b3) * xx * y
    out[..., 1, 1] = (a2 - a3) * x - (b2 - b3) * x * yy
    out[..., 2, 0] = -b2 * x * yy + 2.0 * a3 * x - b3 * xx * x
    out[..., 2, 1] = 2.0 * a2 * y - b2 * yy * y - b3 * xx * y
    return out


def accumulated_information(increments: FloatArray, g0: FloatArray | None = None) -> FloatArray:
    """G_i = G_{i-1} + dG_i of (9), from ``G_0`` (default 0): (N, 3) cumulative components."""
    g = np.cumsum(increments, axis=0)
    if g0 is not None:
        g = g + g0
    return g


def det_components(g: FloatArray) -> FloatArray:
    """|G| for (…, 3) component arrays (g11, g12, g22)."""
    return g[..., 0] * g[..., 2] - g[..., 1] * g[..., 1]


def tracking_objective(
    rel: FloatArray, sigma_r: float, sigma_phi: float, r_floor: float = 0.0,
    height: float = 0.0,
) -> float:
    """f_tracking of (12): sum over the horizon of |G_i|, G_0 = 0."""
    g = accumulated_information(fim_increment(rel, sigma_r, sigma_phi, r_floor, height))
    return float(np.sum(det_components(g)))


def log_tracking_objective_and_grad(
    rel: FloatArray, sigma_r: float, sigma_phi: float, r_floor: float = 0.0,
    height: float = 0.0,
) -> tuple[float, FloatArray]:
    """log f_tracking (12) and its gradient wrt each relative position, shape (N, 2).

    The log is a monotone transform (same argmax) that keeps the optimiser's scale
    sane while det(G) spans orders of magnitude with range (about r^-6).
    """
    inc = fim_increment(rel, sigma_r, sigma_phi, r_floor, height)
    dinc = fim_increment_grad(rel, sigma_r, sigma_phi, r_floor, height)
    g = np.cumsum(inc, axis=0)
    f = float(np.sum(det_components(g)))
    f = max(f, 1e-300)
    # dF/dG_i for each cumulative G_i, then dF/d(inc_j) = sum_{i >= j} dF/dG_i.
    dfdg = np.stack([g[:, 2], -2.0 * g[:, 1], g[:, 0]], axis=-1)
    dfdinc = np.cumsum(dfdg[::-1], axis=0)[::-1]
    grad = np.einsum("nc,ncd->nd", dfdinc, dinc) / f
    return float(np.log(f)), grad
