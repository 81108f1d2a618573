"""Guidance: decision problems, the four policies, and the core that drives them."""

from companion.guidance.core import GuidanceConfig, GuidanceCore, make_policy
from companion.guidance.policies import (
    POLICIES,
    ConstrainedParams,
    ConstrainedPolicy,
    HierarchicalPolicy,
    PenaltyParams,
    PenaltyPolicy,
    Policy,
    TrackingPolicy,
)
from companion.guidance.problem import DecisionProblem, RadarModel, build_problem

__all__ = [
    "POLICIES",
    "ConstrainedParams",
    "ConstrainedPolicy",
    "DecisionProblem",
    "GuidanceConfig",
    "GuidanceCore",
    "HierarchicalPolicy",
    "PenaltyParams",
    "PenaltyPolicy",
    "Policy",
    "RadarModel",
    "TrackingPolicy",
    "build_problem",
    "make_policy",
]
