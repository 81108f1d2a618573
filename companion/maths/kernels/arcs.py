"""The exact model's step into the kernels' work arrays: the compiled side of
:mod:`companion.maths.arcs` (whose scalar step, :func:`companion.maths.exact_step.exact_step`,
both sides share)."""

from __future__ import annotations

from typing import Any

from companion.maths.exact_step import exact_step
from companion.maths.jit import jit


@jit
def store_step(v0: float, a: float, b: float, tau: float, lo: float, hi: float,
                out_c: Any, out_r: Any, j: int) -> None:
    """:func:`exact_step` into row ``j`` of ``out_c`` (K, 4) complex: move, d move /
    d (v0, a, b); and of ``out_r`` (K, 7): turn, end speed, d turn / d (v0, a, b),
    d speed / d (v0, a)."""
    move, turn, v1, dm, dtn, dsp = exact_step(v0, a, b, tau, lo, hi)
    out_c[j, 0], out_c[j, 1], out_c[j, 2], out_c[j, 3] = move, dm[0], dm[1], dm[2]
    out_r[j, 0], out_r[j, 1] = turn, v1
    out_r[j, 2], out_r[j, 3], out_r[j, 4] = dtn[0], dtn[1], dtn[2]
    out_r[j, 5], out_r[j, 6] = dsp[0], dsp[1]
