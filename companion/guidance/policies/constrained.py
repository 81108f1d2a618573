"""``constrained`` (ours, beyond the paper): maximise (12) subject to every predicted
waypoint, and points on the arcs flown between waypoints, staying outside every danger
zone grown by the margin; an escape (by default the look-ahead one) when no feasible
plan is found or the UAV is already inside a grown zone."""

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
from companion.guidance.policies.escape import EscapeName, clearances, nearest_zone
from companion.guidance.policies.tracking import TrackingPolicy
from companion.guidance.problem import DecisionProblem, ZoneTrack, ellipse_maps
from companion.maths.kernels.constrained_sqp import constrained_sqp
from companion.maths.kernels.constraints import exact_constraints, start_clearances
from companion.maths.trajectory import arc_points
from companion.types import Decision, FloatArray, Mode, section


@section
class ConstrainedParams:
    """Tuning of the constrained policy (the margin is ``guidance.margin_m``)."""

    subpoints: int = Field(default=4, ge=0, le=16, description="Points constrained on the arc "
                           "flown over each step (the bank applied at once and held), besides "
                           "the waypoints, so the flown path keeps the margin; 0 = waypoints "
                           "only.")
    escape: EscapeName = Field(default="look-ahead", description="The escape when no feasible "
                               "plan exists or the UAV is inside a grown zone: `look-ahead` "
                               "(max-min clearance over the horizon) or `two-step` (19).")


class ConstrainedPolicy(Policy):
    """``constrained``: (12) subject to ``level_z(q - c_z(t_q)) >= 1`` for every zone z and
    every point q: the waypoints p_2..p_{H+1} and ``subpoints`` points on the arc of
    each step j = 0..H (:func:`~companion.maths.trajectory.arc_points`), against the
    danger boundary grown by the margin (for an ellipse ``|A_z (q - c_z)| >= 1``), by
    SLSQP with analytic gradients; the escape when infeasible or inside."""

    name = "constrained"
    summary = "danger zones as hard constraints"
    Params = ConstrainedParams

    #: Accepted constraint violation (level units: the unit-circle radius).
    tolerance: ClassVar[float] = 1e-4

    def __init__(self, params: ConstrainedParams | None = None, **kw: Any) -> None:
        super().__init__(**kw)
        self.params = params or ConstrainedParams()
        self.escape_name = self.params.escape
        self._tracker = TrackingPolicy(**kw)
        self._memo: tuple[bytes, FloatArray, FloatArray] | None = None

    def _relevant(self, problem: DecisionProblem) -> list[ZoneTrack]:
        """Zones a plan could reach within the horizon (others cannot bind).

        The UAV and a moving zone close at most at ``speed_max + |v_zone|``.
        """
        steps = problem.dt * (problem.horizon + 1)
        out = []
        for zt in problem.zones:
            reach = (problem.limits.speed_max + float(np.hypot(*zt.zone.velocity))) * steps
            if zt.shape.clearance_bound(problem.uav.position[None, :] - zt.centres[:1]) <= reach:
                out.append(zt)
        return out

    def constraints(
        self, problem: DecisionProblem, zones: list[ZoneTrack], z: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Constraint values (>= 0 feasible) and their Jacobian: per zone, waypoints
        2..H+1 then the arc points of steps 0..H. SLSQP asks for the values and then the
        Jacobian at the same point: one evaluation serves both."""
        key = z.tobytes()
        if self._memo is not None and self._memo[0] == key:
            return self._memo[1], self._memo[2]
        packed = self._kernel_zones(problem, zones)
        if packed is not None:
            c0, maps = packed
            npts = problem.horizon + (problem.horizon + 1) * self.params.subpoints
            vals_out = np.empty(len(zones) * npts)
            jac_out = np.empty((len(zones) * npts, z.size))
            exact_constraints(np.array(z, dtype=np.float64), problem.kernel_state(), c0,
                              maps, self.params.subpoints, vals_out, jac_out)
            self._memo = (key, vals_out, jac_out)
            return vals_out, jac_out
        ro = problem.rollout(z)
        assert ro.d_positions is not None
        pts, dpts = ro.positions[2:], ro.d_positions[2:]
        offsets: FloatArray = np.arange(2.0, problem.horizon + 2.0) * problem.dt
        m = self.params.subpoints
        if m > 0:
            arcs = arc_points(ro, z, problem.dt, m)
            assert arcs.d_points is not None
            pts = np.concatenate([pts, arcs.points.reshape(-1, 2)])
            dpts = np.concatenate([dpts, arcs.d_points.reshape(-1, 2, z.size)])
            offsets = np.concatenate([offsets, arcs.times.ravel()])
        vals = []
        jacs = []
        for zt in zones:
            rho, g_pos = zt.shape.level_and_gradient(pts - zt.centre_at(offsets))
            vals.append(rho - 1.0)
            jacs.append(np.einsum("id,idn->in", g_pos, dpts))
        out = np.concatenate(vals), np.vstack(jacs)
        self._memo = (key, *out)
        return out

    def _kernel_zones(self, problem: DecisionProblem, zones: list[ZoneTrack]
                      ) -> tuple[FloatArray, FloatArray] | None:
        """The zones' centres now and maps for the compiled constraints, or None where
        they cannot serve (not compiled, the paper's model, a zone not an ellipse)."""
        if not (self.compiled and problem.model == "exact"):
            return None
        maps = ellipse_maps(zones)
        if maps is None:
            return None
        return np.array([zt.centres[0] for zt in zones], dtype=np.float64).reshape(-1, 2), maps

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        zones = self._relevant(problem)
        if not zones:
            return self._tracker.decide(problem, warm)
        self._memo = None
        threats_now = problem.threats()
        ids = tuple(zt.zone.zone_id for _, zt in threats_now)
        pos = problem.uav.position[None, :]
        if any(float(zt.shape.level(pos - zt.centres[:1])[0]) < 1.0 for zt in zones):
            return self._escape(problem, threats_now, ids)  # inside a grown zone
        starts = candidate_starts(problem, warm)
        # Prefer feasible starts (clearance of all points, in one batch), then objective.
        packed = self._kernel_zones(problem, zones)
        if packed is not None:
            worst = start_clearances(np.array(starts), problem.kernel_state(), *packed,
                                     self.params.subpoints)
        else:
            worst = clearances(problem, np.array(starts), self.params.subpoints,
                               zones).min(axis=1)
        score = [(min(0.0, float(c)), problem.tracking_value(z)) for c, z in zip(worst, starts,
                                                                                 strict=True)]
        order = sorted(range(len(starts)), key=lambda k: score[k], reverse=True)
        ranked = [starts[k] for k in order[: self.starts]]

        best = self._refine(problem, zones, ranked, packed)
        if best is None:  # infeasible within the horizon
            return self._escape(problem, threats_now, ids)
        mode = Mode.AVOID if ids else Mode.TRACK
        return as_decision(best[1], problem, mode, best[0], ids)

    def _refine(self, problem: DecisionProblem, zones: list[ZoneTrack],
                ranked: list[FloatArray], packed: tuple[FloatArray, FloatArray] | None,
                ) -> tuple[float, FloatArray] | None:
        """The best feasible plan (value, z) refined from the ``ranked`` starts, None if
        none is, on the controls scaled to [-1, 1] by their limits as the other
        policies: by the compiled SQP
        (:func:`~companion.maths.kernels.constrained_sqp.constrained_sqp`) where it serves
        (compiled, the exact model, ellipse zones), and by scipy's SLSQP from a start
        where it does not or found no feasible plan (its QP has no relaxation for
        contradicting linearised constraints; SLSQP's has). ``packed``:
        :meth:`_kernel_zones` of the zones."""
        lower, scale = bounds_arrays(problem)
        iters = 2 * self.iterations(problem)
        cons = {
            "type": "ineq",
            "fun": lambda u: self.constraints(problem, zones, u * scale)[0],
            "jac": lambda u: self.constraints(problem, zones, u * scale)[1] * scale,
        }

        def neg_tracking(u: FloatArray) -> tuple[float, FloatArray]:
            v, g = problem.tracking(u * scale)
            return -v, -g * scale

        def feasible(u: FloatArray) -> FloatArray | None:
            x = np.clip(u * scale, lower, scale)
            if not np.all(np.isfinite(x)):
                return None
            c, _ = self.constraints(problem, zones, x)
            return x if float(c.min()) >= -self.tolerance else None

        best: tuple[float, FloatArray] | None = None
        for z0 in ranked:
            x = None
            if packed is not None:
                x = feasible(constrained_sqp(
                    np.ascontiguousarray(z0 / scale), scale, problem.kernel_state(),
                    problem.target_positions, *packed, self.params.subpoints, iters, 1e-6,
                    self.tolerance)[0])
            if x is None:
                x = feasible(minimize(neg_tracking, z0 / scale, jac=True, method="SLSQP",
                                      bounds=[(-1.0, 1.0)] * len(scale), constraints=[cons],
                                      options={"maxiter": iters, "ftol": 1e-6}).x)
            if x is None:
                continue
            v = problem.tracking_value(x)
            if best is None or v > best[0]:
                best = (v, x)
        return best

    def _escape(self, problem: DecisionProblem, threats: list[tuple[float, ZoneTrack]],
                ids: tuple[int, ...]) -> Decision:
        z, value = self.escape(problem, [zt for _, zt in threats])
        return as_decision(z, problem, Mode.AVOID, value,
                           ids or (nearest_zone(problem).zone.zone_id,))
