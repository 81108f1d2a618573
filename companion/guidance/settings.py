"""The field config's ``guidance`` section, declared once.

:class:`GuidanceFields` holds the settings every policy shares; the section the field
config reads (``GuidanceSection``, built beside the policy registry in
:mod:`companion.guidance.policies`) adds one sub-section per registered policy that has
parameters (``guidance.penalty``, ``guidance.hierarchical``, ``guidance.constrained``),
each the policy's own parameter class, so a new policy brings its settings with it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from companion.guidance.solvers import SolverName
from companion.maths.trajectory import Model
from companion.types import section

#: The tracking objectives (``guidance.objective``): (12) as printed, A-optimal, and (12)
#: from the belief's information ``G_0 = P^-1`` instead of 0.
Objective = Literal["d-optimal", "a-optimal", "belief"]


@section
class GuidanceFields:
    """The decision problem: policy, period T, horizon H, obstacle sensor range r^D, the
    safety margin every avoidance policy keeps, the tracking objective and the planner's
    kinematic model."""

    policy: str = Field(default="hierarchical", description="The avoidance policy.")
    decision_period_s: float = Field(default=1.0, ge=0.05, le=60, description="T, on the "
                                     "autopilot's clock; a whole number of milliseconds, >= 0.05.")
    horizon: int = Field(default=5, ge=1, le=50, description="H, decisions looked ahead (1..50).")
    sensor_range_m: float = Field(default=500.0, gt=0, description="r^D: zones farther than "
                                  "this are left out of the decision.")
    starts: int = Field(default=2, ge=1, le=10, description="Optimiser starts per decision (the "
                        "warm start plus manoeuvre primitives).")
    max_iter: int = Field(default=30, ge=1, le=1000, description="Optimiser iterations per start.")
    margin_m: float = Field(default=15.0, ge=0, le=1000, description="m added to every danger "
                            "boundary by every avoidance policy (penalty, hierarchical, "
                            "constrained): the boundary they plan against. 0 = the paper's.")
    shield: bool = Field(default=True, description="Check every bank before it is sent "
                         "against ArduPlane's own fallback (the bank held 3 s, then the "
                         "loiter about the guided waypoint; companion/guidance/shield.py): "
                         "an unverified bank is replaced by a verified one or released. "
                         "`false` sends the policy's bank as it is (the paper's behaviour).")
    backup_margin_m: float = Field(default=25.0, ge=0, le=1000, description="m, the shield's "
                                   "backup must stay this far outside every danger boundary: "
                                   "the 99th percentile of the backup model's error against "
                                   "the fallback the sim flies on `physical` "
                                   "(`python benchmarks/backup_error.py`, docs/results.md).")
    objective: Objective = Field(default="d-optimal", description="Tracking objective: "
                                 "`d-optimal` (12), log sum_i det(G_i) with G_0 = 0; "
                                 "`a-optimal`, -log sum_i tr(G_i^-1); `belief`, (12) from "
                                 "G_0 = P^-1, the current position covariance's inverse.")
    model: Model = Field(default="exact", description="Planner kinematics: `exact`, "
                                "bank and acceleration held over each step (closed-form "
                                "arcs, the control acts at once); `paper`, model (1) as "
                                "printed, where a bank acts one step late (for reproducing "
                                "the paper).")
    solver: SolverName = Field(default="compiled", description="Local optimiser of the "
                               "box-bounded decisions (tracking, penalty): `compiled` (box-SQP "
                               "and the objective compiled by numba, "
                               "companion/maths/kernels.py; `slsqp` where numba is missing or a "
                               "zone is a polygon), `slsqp` (scipy, the Python objective) or "
                               "`box-sqp` (SLSQP's method for bounds only, in numpy); "
                               "`constrained` keeps SLSQP for its zone constraints.")

    @field_validator("decision_period_s")
    @classmethod
    def _whole_ms(cls, v: float) -> float:
        if abs(v * 1000.0 - round(v * 1000.0)) > 1e-6:
            raise ValueError("must be a whole number of milliseconds")
        return v
