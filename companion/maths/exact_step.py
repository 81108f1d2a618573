"""The exact model's step in scalars, and the constants the maths shares: the leaf
that both the Python original (:mod:`companion.maths.arcs`) and its compiled twin
(:mod:`companion.maths.kernels`) import, so neither depends on the other.

:func:`exact_step` is :func:`companion.maths.arcs.exact_steps` for one step in plain
floats (the scalar passes: numpy costs more than the arithmetic on a handful of
numbers); marked :func:`~companion.maths.jit.shared`, the kernels compile the same
source. ``phi1`` and ``ln(1 + x) / x`` are summed as series below
:data:`PHI_SERIES` and :data:`LOG_SERIES`, in both the scalar and the array forms.
"""

from __future__ import annotations

import math

from companion.maths.jit import shared

G = 9.80665  # m/s^2, standard gravity

#: One exact step, scalar: (move, turn, end speed, d move, d turn, d speed), the
#: derivatives wrt (v0, a, b).
Step = tuple[complex, float, float, tuple[complex, complex, complex],
             tuple[float, float, float], tuple[float, float, float]]

PHI_SERIES = 1e-2  # |w| below which phi1 (arcs) and its derivative are series
LOG_SERIES = 1e-3  # |x| below which ln(1 + x) / x and its derivative are series


@shared
def _phi1(w: complex) -> tuple[complex, complex]:
    """:func:`companion.maths.arcs.phi1` of one complex number."""
    if abs(w) < PHI_SERIES:
        f = 1.0 + w * (1 / 2 + w * (1 / 6 + w * (1 / 24 + w * (1 / 120 + w / 720))))
        return f, 0.5 + w * (1 / 3 + w * (1 / 8 + w * (1 / 30 + w * (1 / 144 + w / 840))))
    x, y = w.real, w.imag
    em1 = complex(math.expm1(x) * math.cos(y) - 2.0 * math.sin(0.5 * y) ** 2,
                  math.exp(x) * math.sin(y))
    f = em1 / w
    return f, (em1 + 1.0 - f) / w


@shared
def _log_ratio(x: float) -> tuple[float, float]:
    """:func:`companion.maths.arcs.log_ratio` of one float."""
    if abs(x) < LOG_SERIES:
        return 1.0 - x * (1 / 2 - x * (1 / 3 - x / 4)), -0.5 + x * (2 / 3 - x * (3 / 4 - 4 * x / 5))
    lp = math.log1p(x)
    return lp / x, (x / (1.0 + x) - lp) / (x * x)


@shared
def exact_step(v0: float, a: float, b: float, tau: float, lo: float, hi: float) -> Step:
    """One step of the exact model (:func:`companion.maths.arcs.exact_steps` for one
    step, in scalars): (move, turn, end speed, d move, d turn, d speed), the derivatives
    wrt (v0, a, b)."""
    held = (a > 0.0 and v0 >= hi) or (a < 0.0 and v0 <= lo)
    ae = 0.0 if held else a
    m = 0.0 if held else 1.0
    tr, dtr_v, dtr_a, v1 = tau, 0.0, 0.0, v0 + ae * tau
    clamped = False
    if not held and abs(ae) > 1e-12:
        lim = hi if ae > 0.0 else lo
        hit = (lim - v0) / ae
        if hit < tau:
            clamped = True
            tr, dtr_v, dtr_a, v1 = hit, -1.0 / ae, -hit / ae, lim
    xr, dxr = _log_ratio(ae * tr / v0)
    big_l = tr / v0 * xr
    w = complex(2.0 * ae, b) * big_l
    f, df = _phi1(w)
    move_r = v0 * v0 * big_l * f
    turn_r = b * big_l
    l_t = 1.0 / v1
    l_v = -tr / (v0 * v1) + l_t * dtr_v
    l_a = m * (tr / v0) ** 2 * dxr + l_t * dtr_a
    j_l = v0 * v0 * (f * w + 1.0)
    j_c = v0 * v0 * big_l * big_l * df
    dm = (2.0 * v0 * big_l * f + j_l * l_v, j_l * l_a + 2.0 * m * j_c, 1j * j_c)
    dtn = (b * l_v, b * l_a, big_l)
    if not clamped:  # no constant-speed remainder
        return move_r, turn_r, v1, dm, dtn, (1.0, m * tr, 0.0)
    lc = (tau - tr) / v1
    wc = 1j * b * lc
    fc, dfc = _phi1(wc)
    move_c = v1 * v1 * lc * fc
    rot = complex(math.cos(turn_r), math.sin(turn_r))
    jc_l = v1 * v1 * (fc * wc + 1.0)
    lc_v, lc_a = -dtr_v / v1, -dtr_a / v1
    return (move_r + rot * move_c, turn_r + b * lc, v1,
            (dm[0] + rot * (1j * move_c * dtn[0] + jc_l * lc_v),
             dm[1] + rot * (1j * move_c * dtn[1] + jc_l * lc_a),
             dm[2] + rot * (1j * move_c * dtn[2] + 1j * v1 * v1 * lc * lc * dfc)),
            (dtn[0] + b * lc_v, dtn[1] + b * lc_a, dtn[2] + lc), (0.0, 0.0, 0.0))
