"""``hierarchical``: the paper's (17)-(19): escape while a collision cone (of a danger
zone grown by the margin) holds the velocity, track otherwise. With a hysteresis,
tracking resumes only once the cone has been clear that long: meanwhile (mode AVOID)
the tracking control is flown only if it keeps the velocity out of every cone (else the
best bank that does, else level flight), and a rejected one restarts the clock."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field

from companion.guidance.policies.base import Policy, as_decision
from companion.guidance.policies.escape import EscapeName
from companion.guidance.policies.tracking import TrackingPolicy
from companion.guidance.problem import DecisionProblem
from companion.maths.models import kinematics
from companion.types import Decision, FloatArray, Mode, section


@section
class HierarchicalParams:
    """Tuning of the hierarchical policy (17)-(19) (the margin is ``guidance.margin_m``)."""

    escape: EscapeName = Field(default="two-step", description="The escape while a cone "
                               "holds: `two-step`, the paper's (19), or `look-ahead` (max-min "
                               "clearance over the horizon).")
    hysteresis_s: float = Field(default=4.0, ge=0, le=60, description="s the collision cone "
                                "must have been clear before tracking resumes; meanwhile (mode "
                                "AVOID) tracking controls are flown only if they keep the "
                                "velocity out of every cone. 0 = the paper's switching.")


class HierarchicalPolicy(Policy):
    """``hierarchical``: reactive escape (17)-(19) while in a cone, else tracking (12)."""

    name = "hierarchical"
    summary = "collision-cone escape (17)-(19), else tracking"
    Params = HierarchicalParams

    def __init__(self, params: HierarchicalParams | None = None, **kw: Any) -> None:
        super().__init__(**kw)
        self.params = params or HierarchicalParams()
        self.escape_name = self.params.escape
        self._tracker = TrackingPolicy(**kw)
        self._avoiding = False  # escaped, and not yet clear for hysteresis_s
        self._clear_since: float | None = None  # the first decision with the cone clear

    def reset(self) -> None:
        self._avoiding = False
        self._clear_since = None

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        threats = problem.threats()
        if threats:
            self._avoiding, self._clear_since = True, None
            z, value = self.escape(problem, [zt for _, zt in threats])
            ids = tuple(zt.zone.zone_id for _, zt in threats)
            return as_decision(z, problem, Mode.AVOID, value, ids)
        if self._avoiding:
            if self._clear_since is None:
                self._clear_since = problem.time
            if problem.time - self._clear_since < self.params.hysteresis_s - 1e-9:
                return self._hold(problem, warm)
            self._avoiding, self._clear_since = False, None
        return self._tracker.decide(problem, warm)

    def _hold(self, problem: DecisionProblem, warm: FloatArray | None) -> Decision:
        """Within the hysteresis: the tracking plan if its first control keeps the
        velocity out of every cone, else the best bank that does (the tracking plan's
        other controls kept), else level flight; a rejected tracking control restarts
        the clear time (tracking would have steered into a cone)."""
        track = self._tracker.decide(problem, warm)
        z = np.concatenate([track.plan[0], track.plan[1]])
        h = problem.horizon
        if _clear_after(problem, z[0], z[h]):
            return as_decision(z, problem, Mode.AVOID, track.objective, ())
        self._clear_since = problem.time
        lim = problem.limits
        best: tuple[float, FloatArray] | None = None
        for phi in np.linspace(-lim.bank_max, lim.bank_max, 29):
            if not _clear_after(problem, z[0], float(phi)):
                continue
            cand = z.copy()
            cand[h] = phi
            v = problem.tracking_value(cand)
            if best is None or v > best[0]:
                best = (v, cand)
        if best is None:
            cand = np.zeros(2 * h)  # level flight on the escape's line
            best = (problem.tracking_value(cand), cand)
        return as_decision(best[1], problem, Mode.AVOID, best[0], ())


def _clear_after(problem: DecisionProblem, accel: float, bank: float) -> bool:
    """No zone's cone holds the velocity reached by (1) one step after ``(accel, bank)``,
    seen from ``p_1`` against the zones predicted at ``t + T``."""
    s = problem.air  # the planner's model and wind (air-relative speed and course)
    x1, y1, v1, th1 = kinematics(s.north, s.east, s.speed, s.course, accel, bank, problem.dt,
                                 problem.limits, problem.model, problem.wind)
    vel = float(v1) * np.array([np.cos(th1), np.sin(th1)]) + np.asarray(problem.wind)
    pos = np.array([float(x1), float(y1)])
    return all(zt.shape.time_to_collision(pos - zt.centres[1], vel - zt.zone.velocity) is None
               for zt in problem.zones)
