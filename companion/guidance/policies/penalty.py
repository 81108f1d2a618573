"""``penalty``: the penalty function method (15)-(16),
``f_H = log f_tracking - alpha * sum_i f_obstacle(p_i)``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import Field

from companion.guidance.policies.base import KernelArrays, Policy, as_decision, threat_ids
from companion.guidance.problem import DecisionProblem, ellipse_maps
from companion.maths.adjoint import Path, backward
from companion.maths.kernels.layout import empty_zones
from companion.types import Decision, FloatArray, Mode, section


@section
class PenaltyParams:
    """Tuning of the penalty policy (15)-(16), chosen by benchmarks/penalty_sweep.py and
    documented in docs/algorithm.md.

    ``f_obstacle = C1 * (1 - ((d - r_danger)/scale)^6)`` while the waypoint's velocity
    is in the cone and ``0 < d - r_danger < scale``; inside the danger zone
    ``C2 + (r_danger - d)/scale`` (the slope gives the optimiser a way out);
    0 otherwise. ``alpha`` weighs it against log f_tracking.
    """

    alpha: float = Field(default=16.0, ge=0, description="Weight of the obstacle penalty "
                         "against log f_tracking.")
    c1: float = Field(default=1.0, ge=0, description="Penalty while the velocity is in a "
                      "zone's collision cone near it.")
    c2: float = Field(default=4.0, ge=0, description="Penalty inside a danger zone (plus a "
                      "slope out of it).")
    scale: float = Field(default=100.0, gt=0, description="m, distance scale of the penalty.")


class PenaltyPolicy(Policy):
    """``penalty``: (15)-(16) evaluated at every predicted waypoint of the horizon."""

    name = "penalty"
    summary = "penalty function (15)-(16)"
    Params = PenaltyParams
    #: The compiled search refines every start: the cone gate makes f_H piecewise, and a
    #: start far below the best can overtake it; with the skip the compiled search falls
    #: below SLSQP's mean f_H, with every start refined it is above it
    #: (benchmarks/decision_time.py, H = 5).
    compiled_skip_margin = math.inf

    def __init__(self, params: PenaltyParams | None = None, **kw: Any) -> None:
        super().__init__(**kw)
        self.params = params or PenaltyParams()

    def penalty(
        self, problem: DecisionProblem, path: Path
    ) -> tuple[float, list[float], list[float]]:
        """sum_i f_obstacle(p_i) over waypoints 2..H+1 and zones, and its position adjoints.

        The distance to a zone is its shape's first-order distance (for an ellipse the
        Sampson approximation ``(rho - 1) / |grad rho|``, exact for circles), with its
        exact gradient. The cone gate of (16) is piecewise constant in the controls and
        carries no gradient.
        """
        prm = self.params
        h = problem.horizon
        px, py = path.px, path.py
        pxb = [0.0] * (h + 2)
        pyb = [0.0] * (h + 2)
        total = 0.0
        for zt in problem.zones:
            shape = zt.shape
            cen = zt.centres.tolist()
            vzn, vze = zt.zone.vel_north, zt.zone.vel_east
            for i in range(2, h + 2):
                rx = px[i] - cen[i][0]
                ry = py[i] - cen[i][1]
                d, ddx, ddy = shape.distance_and_gradient(rx, ry)
                if d <= 0.0:
                    total += prm.c2 - d / prm.scale
                    coef = -1.0 / prm.scale
                elif d < prm.scale:
                    j = min(i, h)
                    vn, ve = path.velocity(j)  # ground velocity (with the wind's drift)
                    if not shape.closing_in_cone(rx, ry, vn - vzn, ve - vze):
                        continue
                    x = d / prm.scale
                    total += prm.c1 * (1.0 - x**6)
                    coef = -6.0 * prm.c1 * x**5 / prm.scale
                else:
                    continue
                pxb[i] += coef * ddx
                pyb[i] += coef * ddy
        return total, pxb, pyb

    def objective(self, problem: DecisionProblem, z: FloatArray) -> tuple[float, FloatArray]:
        """f_H of (15) and its gradient."""
        path = problem.path(z)
        f, txb, tyb = problem.information(path)
        pen, pxb, pyb = self.penalty(problem, path)
        alpha = self.params.alpha
        xb = [t - alpha * p for t, p in zip(txb, pxb, strict=True)]
        yb = [t - alpha * p for t, p in zip(tyb, pyb, strict=True)]
        return f - alpha * pen, np.asarray(backward(path, xb, yb))

    def value(self, problem: DecisionProblem, z: FloatArray) -> float:
        """f_H of (15) alone (the starts' scores): no reverse pass."""
        path = problem.path(z)
        f = problem.information(path, want_grad=False)[0]
        return f - self.params.alpha * self.penalty(problem, path)[0]

    def kernel(self, problem: DecisionProblem) -> KernelArrays | None:
        """The penalised objective as the compiled kernels take it, or None when a zone
        is not an ellipse or a circle (a polygon: the Python path)."""
        if not self.compiled:
            return None
        maps = ellipse_maps(problem.zones)
        if maps is None:
            return None
        prm = self.params
        state = problem.kernel_state((prm.alpha, prm.c1, prm.c2, prm.scale))
        if not problem.zones:
            return (state, *empty_zones(problem.horizon))
        centres = np.ascontiguousarray(np.stack([zt.centres for zt in problem.zones]),
                                       dtype=np.float64)
        return state, centres, maps

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        z, v = self._maximise(
            problem,
            warm,
            lambda z: self.objective(problem, z),
            lambda z: self.value(problem, z),
            self.kernel(problem),
        )
        threats = threat_ids(problem)
        return as_decision(z, problem, Mode.AVOID if threats else Mode.TRACK, v, threats)
