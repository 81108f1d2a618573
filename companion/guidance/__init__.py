"""Guidance: decision problems, the policies (found by name in ``POLICIES``), and the
core that drives them. The policies' names are re-exported as
:mod:`companion.guidance.policies` lists them (its ``__all__``), not listed again here."""

from companion.estimation import RadarModel
from companion.guidance import policies
from companion.guidance.core import (
    GuidanceConfig,
    GuidanceCore,
    default_params,
    make_policy,
)
from companion.guidance.policies import *  # noqa: F403 - the policies' own __all__
from companion.guidance.problem import (
    AvoidanceProblem,
    DecisionProblem,
    ZoneTrack,
    build_avoidance,
    build_problem,
)
from companion.guidance.settings import GuidanceFields

__all__ = [
    "AvoidanceProblem",
    "DecisionProblem",
    "GuidanceConfig",
    "GuidanceCore",
    "GuidanceFields",
    "RadarModel",
    "ZoneTrack",
    "build_avoidance",
    "build_problem",
    "default_params",
    "make_policy",
]
__all__ += policies.__all__
