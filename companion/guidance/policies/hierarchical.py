"""``hierarchical``: the paper's (17)-(19): escape while a collision cone holds the
velocity, track otherwise; tracking resumes as soon as the cone is clear."""

from __future__ import annotations

from typing import Any

from companion.guidance.policies.base import Policy, as_decision
from companion.guidance.policies.escape import escape_control
from companion.guidance.policies.tracking import TrackingPolicy
from companion.guidance.problem import DecisionProblem
from companion.types import Decision, FloatArray, Mode


class HierarchicalPolicy(Policy):
    """``hierarchical``: reactive escape (17)-(19) while in a cone, else tracking (12)."""

    name = "hierarchical"
    summary = "collision-cone escape (17)-(19), else tracking"

    def __init__(self, params: Any = None, **kw: Any) -> None:
        super().__init__(params, **kw)
        self._tracker = TrackingPolicy(**kw)

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        threats = problem.threats()
        if threats:
            z, dist = escape_control(problem, threats[0][1])
            ids = tuple(zt.zone.zone_id for _, zt in threats)
            return as_decision(z, problem, Mode.AVOID, dist, ids)
        return self._tracker.decide(problem, warm)
