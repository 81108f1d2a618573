"""The guidance core: target belief + policy + receding-horizon warm start.

The one object both the MAVLink service and the in-process campaign drive, so a
lockstep MAVLink run and an in-process run of the same seed make the same
decisions. It has no I/O and no clock of its own: callers pass autopilot times.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from companion.errors import ConfigError
from companion.estimation import RadarTargetTracker, TrackerConfig
from companion.guidance.policies import (
    POLICIES,
    ConstrainedParams,
    ConstrainedPolicy,
    PenaltyParams,
    PenaltyPolicy,
    Policy,
    escape_control,
)
from companion.guidance.problem import RadarModel, build_problem
from companion.types import (
    Control,
    Decision,
    FloatArray,
    RadarMeasurement,
    TargetEstimate,
    UAVState,
    VehicleLimits,
    Zone,
)

COAST = "COAST"


@dataclass(frozen=True, slots=True)
class GuidanceConfig:
    """Everything the guidance core needs; defaults as design section 3."""

    limits: VehicleLimits = field(
        default_factory=lambda: VehicleLimits(12.0, 30.0, 3.0, math.radians(35.0))
    )
    decision_period: float = 1.0
    horizon: int = 5
    policy: str = "hierarchical"
    radar: RadarModel = field(default_factory=RadarModel)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    sensor_range: float = 500.0
    penalty: PenaltyParams = field(default_factory=PenaltyParams)
    constrained: ConstrainedParams = field(default_factory=ConstrainedParams)
    starts: int = 2
    max_iter: int = 30

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown policy {self.policy!r} (one of {', '.join(POLICIES)})",
                              key="policy")
        if not (self.decision_period > 0 and 1 <= self.horizon <= 50):
            raise ConfigError("need decision_period > 0 and 1 <= horizon <= 50",
                              key="horizon" if self.decision_period > 0 else "decision_period")


def make_policy(config: GuidanceConfig) -> Policy:
    """Instantiate the configured policy with its parameters."""
    kw = {"starts": config.starts, "max_iter": config.max_iter}
    if config.policy == "penalty":
        return PenaltyPolicy(config.penalty, **kw)
    if config.policy == "constrained":
        return ConstrainedPolicy(config.constrained, **kw)
    return POLICIES[config.policy](**kw)


class GuidanceCore:
    """Belief update on each radar measurement, one decision per period."""

    def __init__(self, config: GuidanceConfig) -> None:
        self.config = config
        self.tracker = RadarTargetTracker(
            replace(config.tracker, sigma_r=config.radar.sigma_r, sigma_phi=config.radar.sigma_phi)
        )
        self.policy = make_policy(config)
        self._plan: FloatArray | None = None

    @property
    def policy_name(self) -> str:
        return self.config.policy

    def on_radar(self, measurement: RadarMeasurement, uav: UAVState) -> bool:
        """Fuse a measurement taken from the UAV state ``uav`` (at the measurement time)."""
        return self.tracker.update(measurement, uav.position)

    def estimate(self, t: float) -> TargetEstimate | None:
        return self.tracker.estimate(t) if self.tracker.initialised else None

    def reset(self) -> None:
        self.tracker.reset()
        self._plan = None

    def avoid_only(self, t: float, uav: UAVState, zones: Sequence[Zone]) -> Decision | None:
        """The hierarchical escape (17)-(19) if a zone's collision cone holds the UAV's
        velocity, else None: what is left of guidance once the target is lost."""
        cfg = self.config
        anchor = TargetEstimate(t, np.array([uav.north, uav.east, 0.0, 0.0]), np.eye(4))
        problem = build_problem(
            t, uav, anchor, zones, dt=cfg.decision_period, horizon=cfg.horizon,
            limits=cfg.limits, radar=cfg.radar, sensor_range=cfg.sensor_range,
        )
        threats = problem.threats()
        if not threats:
            return None
        z, dist = escape_control(problem, threats[0][1])
        h = cfg.horizon
        return Decision(Control(float(z[0]), float(z[h])), "AVOID", dist,
                        np.vstack([z[:h], z[h:]]), tuple(zt.zone.zone_id for _, zt in threats))

    def decide(self, t: float, uav: UAVState, zones: Sequence[Zone]) -> Decision:
        """Choose ``u = (a, phi)`` at autopilot time ``t``.

        Without a track there is nothing to optimise: fly level at constant speed
        (COAST). A stale track still steers on its prediction (mode COAST); what to
        do past a longer silence is the service's business.
        """
        cfg = self.config
        t0 = _time.perf_counter()
        estimate = self.estimate(t)
        if estimate is None:
            h = cfg.horizon
            return Decision(Control(0.0, 0.0), COAST, math.nan, np.zeros((2, h)),
                            solve_time=_time.perf_counter() - t0)
        problem = build_problem(
            t, uav, estimate, zones,
            dt=cfg.decision_period, horizon=cfg.horizon, limits=cfg.limits,
            radar=cfg.radar, sensor_range=cfg.sensor_range,
        )
        warm = None
        if self._plan is not None:
            h = cfg.horizon
            a = np.append(self._plan[0, 1:], self._plan[0, -1])
            p = np.append(self._plan[1, 1:], self._plan[1, -1])
            warm = np.concatenate([a, p])
        decision = self.policy.decide(problem, warm)
        self._plan = decision.plan
        mode = COAST if estimate.stale and decision.mode == "TRACK" else decision.mode
        gain = problem.tracking_value(np.concatenate([decision.plan[0], decision.plan[1]]))
        return replace(decision, mode=mode, info_gain=gain,
                       solve_time=_time.perf_counter() - t0)
