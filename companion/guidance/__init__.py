"""Guidance: decision problems, the policies (found by name in ``POLICIES``), and the
core that drives them."""

from companion.estimation import RadarModel
from companion.guidance.core import (
    GuidanceConfig,
    GuidanceCore,
    default_params,
    make_policy,
)
from companion.guidance.policies import (
    ESCAPES,
    POLICIES,
    ConstrainedParams,
    ConstrainedPolicy,
    GuidanceSection,
    HierarchicalParams,
    HierarchicalPolicy,
    PenaltyParams,
    PenaltyPolicy,
    Policy,
    TrackingPolicy,
    escape_control,
)
from companion.guidance.problem import (
    AvoidanceProblem,
    DecisionProblem,
    ZoneTrack,
    build_avoidance,
    build_problem,
)
from companion.guidance.settings import GuidanceFields

__all__ = [
    "ESCAPES",
    "POLICIES",
    "AvoidanceProblem",
    "ConstrainedParams",
    "ConstrainedPolicy",
    "DecisionProblem",
    "GuidanceConfig",
    "GuidanceCore",
    "GuidanceFields",
    "GuidanceSection",
    "HierarchicalParams",
    "HierarchicalPolicy",
    "PenaltyParams",
    "PenaltyPolicy",
    "Policy",
    "RadarModel",
    "TrackingPolicy",
    "ZoneTrack",
    "build_avoidance",
    "build_problem",
    "default_params",
    "escape_control",
    "make_policy",
]
