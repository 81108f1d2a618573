"""The policy registry and settings: every policy within the limits, the names in the docs'
order, each policy's own params and settings section."""

from __future__ import annotations

import pytest
from policy_problems import AVOID, TRACK, ZONE_ABEAM, ZONE_AHEAD, assert_within_limits, make_problem

from companion.guidance import GuidanceConfig
from companion.guidance.policies import (
    POLICIES,
    ConstrainedParams,
    PenaltyParams,
    PenaltyPolicy,
    TrackingPolicy,
)
from companion.types import UAVState


@pytest.mark.parametrize("name", sorted(POLICIES))
@pytest.mark.parametrize("zones", [[], [ZONE_AHEAD], [ZONE_ABEAM, ZONE_AHEAD]])
def test_every_policy_returns_controls_within_limits(name, zones):
    pb = make_problem(UAVState(-50.0, 20.0, 25.0, 0.2), (600.0, 100.0), zones,
                      tgt_vel=(0.0, 5.0))
    d = POLICIES[name]().decide(pb)
    assert_within_limits(d)
    assert d.mode in (TRACK, AVOID)


def test_registry_names_every_policy_once_in_the_docs_order():
    assert list(POLICIES) == ["none", "penalty", "hierarchical", "constrained"]
    for name, cls in POLICIES.items():
        assert cls.name == name and cls.summary
    assert POLICIES["penalty"].Params is PenaltyParams
    assert POLICIES["constrained"].Params is ConstrainedParams


def test_make_policy_passes_the_policys_own_params():
    from companion.guidance import make_policy

    prm = PenaltyParams(alpha=2.0, c1=1.0, c2=3.0, scale=120.0)
    cfg = GuidanceConfig().with_guidance(policy="penalty").with_params(prm)
    pol = make_policy(cfg)
    assert isinstance(pol, PenaltyPolicy) and pol.params == prm
    assert cfg.params("constrained") == ConstrainedParams()  # the others untouched
    assert make_policy(cfg.with_guidance(policy="constrained", starts=3)).starts == 3


def test_guidance_config_rejects_params_of_another_policy():
    from companion.errors import ConfigError

    with pytest.raises(ConfigError, match="penalty"):
        GuidanceConfig().with_guidance(penalty=ConstrainedParams())
    with pytest.raises(ConfigError) as err:
        GuidanceConfig().with_guidance(horizon=0)
    assert err.value.key == "horizon"


def test_a_new_policy_brings_its_settings_section():
    """A registered policy with ``Params`` gets its ``guidance.<name>`` section."""
    from pydantic import Field, ValidationError

    from companion.guidance.policies import guidance_section, registry
    from companion.types import section

    @section
    class WiggleParams:
        """Tuning of the wiggle."""

        amplitude: float = Field(default=0.1, gt=0, description="rad of wiggle.")

    class WigglePolicy(TrackingPolicy):
        name = "wiggle"
        summary = "tracking with a wiggle"
        Params = WiggleParams

    sect = guidance_section(registry(TrackingPolicy, WigglePolicy))
    cfg = sect(policy="wiggle", wiggle={"amplitude": 0.2})  # type: ignore[call-arg]
    assert cfg.wiggle == WiggleParams(0.2)  # type: ignore[attr-defined]
    with pytest.raises(ValidationError):
        sect(policy="penalty")
