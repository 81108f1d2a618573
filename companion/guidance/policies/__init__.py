"""The guidance policies behind one interface, found by name in :data:`POLICIES`.

- ``none``: tracking only, obstacle-blind (the control case): maximise (12).
- ``penalty``: (15)-(16), ``f_H = log f_tracking - alpha * sum_i f_obstacle(p_i)``.
- ``hierarchical``: (17)-(19), escape while the collision cone holds the velocity,
  track otherwise.
- ``constrained`` (ours): maximise (12) subject to every predicted waypoint staying
  outside every danger zone grown by a margin; hierarchical escape when infeasible.

A new policy is one module here (a :class:`Policy` subclass with its ``name``,
``summary`` and, if it has settings, its ``Params`` section) and one entry below.
"""

from companion.guidance.policies.base import (
    Policy,
    as_decision,
    bounds_arrays,
    candidate_starts,
    pick_starts,
    registry,
    threat_ids,
)
from companion.guidance.policies.constrained import ConstrainedParams, ConstrainedPolicy
from companion.guidance.policies.escape import escape_control
from companion.guidance.policies.hierarchical import HierarchicalPolicy
from companion.guidance.policies.penalty import PenaltyParams, PenaltyPolicy
from companion.guidance.policies.tracking import TrackingPolicy

#: Every policy by its field-config name (``guidance.policy``), in the docs' order.
POLICIES: dict[str, type[Policy]] = registry(
    TrackingPolicy,
    PenaltyPolicy,
    HierarchicalPolicy,
    ConstrainedPolicy,
)

__all__ = [
    "POLICIES",
    "ConstrainedParams",
    "ConstrainedPolicy",
    "HierarchicalPolicy",
    "PenaltyParams",
    "PenaltyPolicy",
    "Policy",
    "TrackingPolicy",
    "as_decision",
    "bounds_arrays",
    "candidate_starts",
    "escape_control",
    "pick_starts",
    "registry",
    "threat_ids",
]
