"""``constrained`` (ours, beyond the paper): maximise (12) subject to every predicted
waypoint staying outside every danger zone grown by a margin; the hierarchical escape
when no feasible plan is found."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import Field
from scipy.optimize import minimize

from companion.guidance.policies.base import (
    Policy,
    as_decision,
    bounds_arrays,
    candidate_starts,
)
from companion.guidance.policies.escape import escape_control
from companion.guidance.policies.tracking import TrackingPolicy
from companion.guidance.problem import DecisionProblem, ZoneTrack
from companion.types import Decision, FloatArray, Mode, section


@section
class ConstrainedParams:
    """Tuning of the constrained policy."""

    margin_m: float = Field(default=15.0, ge=0, description="m added to every danger radius "
                            "in the constraints.")


class ConstrainedPolicy(Policy):
    """``constrained``: (12) subject to ``level_z(p_i - c_z,i) >= 1`` for every waypoint
    i = 2..H+1 and zone z (the danger boundary grown by the margin; for an ellipse
    ``|A_z (p_i - c_z,i)| >= 1``), by SLSQP with analytic gradients; hierarchical
    escape when no feasible plan is found."""

    name = "constrained"
    summary = "danger zones as hard constraints"
    Params = ConstrainedParams

    #: Accepted constraint violation (level units: the unit-circle radius).
    tolerance: ClassVar[float] = 1e-4

    def __init__(self, params: ConstrainedParams | None = None, **kw: Any) -> None:
        super().__init__(**kw)
        self.params = params or ConstrainedParams()
        self._tracker = TrackingPolicy(**kw)

    def _relevant(self, problem: DecisionProblem) -> list[ZoneTrack]:
        """Zones a plan could reach within the horizon (others cannot bind).

        The UAV and a moving zone close at most at ``speed_max + |v_zone|``.
        """
        steps = problem.dt * (problem.horizon + 1)
        out = []
        for zt in problem.zones:
            reach = (problem.limits.speed_max + float(np.hypot(*zt.zone.velocity))) * steps
            grown = zt.shape.grown(self.params.margin_m)
            if grown.clearance_bound(problem.uav.position[None, :] - zt.centres[:1]) <= reach:
                out.append(zt)
        return out

    def constraints(
        self, problem: DecisionProblem, zones: list[ZoneTrack], z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Constraint values (>= 0 feasible) and their Jacobian, for waypoints 2..H+1."""
        ro = problem.rollout(z)
        assert ro.d_positions is not None
        vals = []
        jacs = []
        for zt in zones:
            rel = ro.positions[2:] - zt.centres[2:]
            rho, g_pos = zt.shape.grown(self.params.margin_m).level_and_gradient(rel)
            vals.append(rho - 1.0)
            jacs.append(np.einsum("id,idn->in", g_pos, ro.d_positions[2:]))
        return np.concatenate(vals), np.vstack(jacs)

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        zones = self._relevant(problem)
        if not zones:
            return self._tracker.decide(problem, warm)
        threats_now = problem.threats()
        ids = tuple(zt.zone.zone_id for _, zt in threats_now)
        starts = candidate_starts(problem, warm)

        # Prefer feasible starts, then objective.
        def score(z: FloatArray) -> tuple[float, float]:
            c, _ = self.constraints(problem, zones, z)
            return (min(0.0, float(c.min())), problem.tracking_value(z))

        def neg_tracking(z: FloatArray) -> tuple[float, FloatArray]:
            v, g = problem.tracking(z)
            return -v, -g

        ranked = sorted(starts, key=score, reverse=True)[: self.starts]
        best: tuple[float, FloatArray] | None = None
        cons = {
            "type": "ineq",
            "fun": lambda z: self.constraints(problem, zones, z)[0],
            "jac": lambda z: self.constraints(problem, zones, z)[1],
        }
        for z0 in ranked:
            res = minimize(
                neg_tracking,
                z0,
                jac=True,
                method="SLSQP",
                bounds=problem.bounds,
                constraints=[cons],
                options={"maxiter": 2 * self.iterations(problem), "ftol": 1e-6},
            )
            x = np.clip(res.x, *bounds_arrays(problem))
            if not np.all(np.isfinite(x)):
                continue
            c, _ = self.constraints(problem, zones, x)
            if float(c.min()) < -self.tolerance:
                continue
            v = problem.tracking_value(x)
            if best is None or v > best[0]:
                best = (v, x)
        if best is None:
            # Infeasible within the horizon: escape from the nearest threatening zone.
            threat = threats_now[0][1] if threats_now else _nearest(problem, zones)
            z, dist = escape_control(problem, threat)
            return as_decision(z, problem, Mode.AVOID, dist, ids or (threat.zone.zone_id,))
        mode = Mode.AVOID if ids else Mode.TRACK
        return as_decision(best[1], problem, mode, best[0], ids)


def _nearest(problem: DecisionProblem, zones: list[ZoneTrack]) -> ZoneTrack:
    """The zone whose danger boundary's level at the UAV is lowest."""
    pos = problem.uav.position[None, :]
    return min(zones, key=lambda zt: float(zt.shape.level(pos - zt.centres[:1])[0]))
