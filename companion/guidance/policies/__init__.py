"""The guidance policies behind one interface, found by name in :data:`POLICIES`.

- ``none``: tracking only, obstacle-blind (the control case): maximise (12).
- ``penalty``: (15)-(16), ``f_H = log f_tracking - alpha * sum_i f_obstacle(p_i)``.
- ``hierarchical``: (17)-(19), escape while the collision cone holds the velocity,
  track otherwise (optionally only once the cone has been clear a while).
- ``constrained`` (ours): maximise (12) subject to every predicted waypoint and the arcs
  between them staying outside every danger zone; the look-ahead escape when infeasible.

Every avoidance policy plans against the danger boundaries grown by the one margin
``guidance.margin_m``; the escapes are in :data:`ESCAPES`.

A new policy is one module here (a :class:`Policy` subclass with its ``name``,
``summary`` and, if it has settings, its ``Params`` section) and one entry below; the
field config's ``guidance`` section (:data:`GuidanceSection`) then has its settings.
"""

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from pydantic import Field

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
from companion.guidance.policies.escape import ESCAPES, escape_control, look_ahead, two_step
from companion.guidance.policies.hierarchical import HierarchicalParams, HierarchicalPolicy
from companion.guidance.policies.penalty import PenaltyParams, PenaltyPolicy
from companion.guidance.policies.tracking import TrackingPolicy
from companion.guidance.settings import GuidanceFields
from companion.types import one_of, section

#: Every policy by its field-config name (``guidance.policy``), in the docs' order.
POLICIES: dict[str, type[Policy]] = registry(
    TrackingPolicy,
    PenaltyPolicy,
    HierarchicalPolicy,
    ConstrainedPolicy,
)



def guidance_section(policies: Mapping[str, type[Policy]]) -> type[GuidanceFields]:
    """:class:`GuidanceFields` with ``policy`` checked against (and documented from)
    ``policies``, plus a sub-section named after each policy that declares ``Params``;
    bound to :data:`GuidanceSection` in this module (for pickling)."""
    listing = ", ".join(f"`{name}` ({cls.summary})" for name, cls in policies.items())
    annotations: dict[str, Any] = {"policy": str}
    namespace: dict[str, Any] = {
        "__doc__": GuidanceFields.__doc__,
        "__module__": __name__,
        "__qualname__": "GuidanceSection",
        "policy": Field(default=GuidanceFields().policy, description=f"{listing}."),
        "_known_policy": one_of("policy", tuple(policies), "policy"),
    }
    for name, cls in policies.items():
        if cls.Params is not None:
            annotations[name] = cls.Params
            namespace[name] = Field(default_factory=cls.Params)
    namespace["__annotations__"] = annotations
    return section(type("GuidanceSection", (GuidanceFields,), namespace))


if TYPE_CHECKING:
    GuidanceSection = GuidanceFields
else:
    #: The field config's ``guidance`` section: :class:`GuidanceFields` and one
    #: sub-section per policy with parameters.
    GuidanceSection = guidance_section(POLICIES)

__all__ = [
    "ESCAPES",
    "POLICIES",
    "ConstrainedParams",
    "ConstrainedPolicy",
    "GuidanceSection",
    "HierarchicalParams",
    "HierarchicalPolicy",
    "PenaltyParams",
    "PenaltyPolicy",
    "Policy",
    "TrackingPolicy",
    "as_decision",
    "bounds_arrays",
    "candidate_starts",
    "escape_control",
    "look_ahead",
    "pick_starts",
    "registry",
    "threat_ids",
    "two_step",
]
