"""``none``: tracking only, obstacle-blind (the control case)."""

from __future__ import annotations

from companion.guidance.policies.base import Policy, as_decision, threat_ids
from companion.guidance.problem import DecisionProblem
from companion.maths.kernels.layout import empty_zones
from companion.types import Decision, FloatArray, Mode


class TrackingPolicy(Policy):
    """``none``: maximise accumulated Fisher information (12), blind to obstacles."""

    name = "none"
    summary = "tracking only, obstacle-blind"

    def decide(self, problem: DecisionProblem, warm: FloatArray | None = None) -> Decision:
        kernel = ((problem.kernel_state(), *empty_zones(problem.horizon)) if self.compiled
                  else None)
        z, v = self._maximise(problem, warm, problem.tracking, problem.tracking_value, kernel)
        return as_decision(z, problem, Mode.TRACK, v, threat_ids(problem))
