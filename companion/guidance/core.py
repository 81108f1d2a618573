"""The guidance core: target belief + policy + receding-horizon warm start.

The one object both the MAVLink service and the in-process campaign drive, so a
lockstep MAVLink run and an in-process run of the same seed make the same
decisions. It has no I/O and no clock of its own: callers pass autopilot times.
"""

from __future__ import annotations

import logging
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pydantic import ValidationError

from companion.errors import ConfigError
from companion.estimation import RadarModel, RadarTargetTracker, TrackerConfig
from companion.guidance.fallback import FallbackSettings
from companion.guidance.policies import POLICIES, GuidanceSection, Policy
from companion.guidance.problem import build_avoidance, build_problem
from companion.maths import kernels
from companion.types import (
    Control,
    Decision,
    FloatArray,
    Mode,
    RadarMeasurement,
    TargetEstimate,
    UAVState,
    VehicleLimits,
    VehicleSection,
    Zone,
)

_log = logging.getLogger(__name__)
_warned: list[bool] = []  # the fallback is said once per process


def default_params() -> dict[str, Any]:
    """Every registered policy's default parameters, by policy name."""
    return {name: cls.Params() for name, cls in POLICIES.items() if cls.Params is not None}


def _config_error(exc: ValidationError) -> ConfigError:
    err = exc.errors()[0]
    key = ".".join(str(x) for x in err["loc"]) or "(top)"
    return ConfigError(str(err["msg"]).removeprefix("Value error, "), key=key)


@dataclass(frozen=True, slots=True)
class GuidanceConfig:
    """Everything the decision step needs, as the field config's own sections.

    ``guidance`` is the field config's ``guidance`` section (:class:`GuidanceFields`
    plus each policy's ``Params``), ``limits`` its ``vehicle`` section's limits,
    ``radar``, ``tracker`` and ``fallback`` those sections themselves:
    :meth:`from_settings` assembles them, :meth:`with_guidance` changes guidance
    settings (validated as the field config validates them).
    """

    guidance: GuidanceSection = field(default_factory=GuidanceSection)
    limits: VehicleLimits = field(default_factory=lambda: VehicleSection().limits())
    radar: RadarModel = field(default_factory=RadarModel)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    fallback: FallbackSettings = field(default_factory=FallbackSettings)

    @classmethod
    def from_settings(
        cls, guidance: GuidanceSection, vehicle: VehicleSection, radar: RadarModel,
        tracker: TrackerConfig, fallback: FallbackSettings,
    ) -> GuidanceConfig:
        """The config the field config's sections describe."""
        return cls(guidance, vehicle.limits(), radar, tracker, fallback)

    def with_guidance(self, **changes: Any) -> GuidanceConfig:
        """This config with the ``guidance`` settings ``changes`` (a policy's parameters
        by the policy's name); a value out of bounds raises :class:`ConfigError`."""
        try:
            return replace(self, guidance=replace(self.guidance, **changes))
        except ValidationError as exc:
            raise _config_error(exc) from None
        except TypeError as exc:  # an unknown setting
            raise ConfigError(str(exc), key="guidance") from None

    def params(self, policy: str) -> Any:
        """``policy``'s parameters (None for a policy without any)."""
        return getattr(self.guidance, policy, None)

    def with_params(self, params: Any) -> GuidanceConfig:
        """This config with ``params`` for the policy whose ``Params`` they are."""
        names = [name for name, c in POLICIES.items() if c.Params is type(params)]
        if not names:
            raise ConfigError(f"no policy takes {type(params).__name__}", key="params")
        return self.with_guidance(**{names[0]: params})


def make_policy(config: GuidanceConfig) -> Policy:
    """Instantiate the configured policy with its parameters."""
    g = config.guidance
    return POLICIES[g.policy](config.params(g.policy), starts=g.starts, max_iter=g.max_iter,
                              solver=g.solver)


class GuidanceCore:
    """Belief update on each radar measurement, one decision per period."""

    def __init__(self, config: GuidanceConfig) -> None:
        self.config = config
        self.tracker = RadarTargetTracker(config.tracker, config.radar)
        self.policy = make_policy(config)
        if self.policy.compiled:
            took = kernels.warm_up()  # before the first decision, never during one
            _log.debug("guidance kernels ready in %.2f s", took)
        elif config.guidance.solver == "compiled" and not _warned:
            _warned.append(True)
            _log.warning("the compiled kernels are unavailable (numba missing, or "
                         "FISHER_GUIDANCE_NO_JIT set): guidance.solver compiled runs as slsqp")
        self._plan: FloatArray | None = None
        self._slant = False  # the last fused radar range was slant (plan in 3-D geometry)
        self._altitude = 0.0  # m above the origin (the target's ground)
        self._wind: tuple[float, float] = (0.0, 0.0)

    @property
    def policy_name(self) -> str:
        return self.config.guidance.policy

    def on_radar(self, measurement: RadarMeasurement, uav: UAVState) -> bool:
        """Fuse a measurement taken from the UAV state ``uav`` (at the measurement time)."""
        fused = self.tracker.update(measurement, uav.position)
        if fused:
            self._slant = measurement.slant
        return fused

    def on_position(self, t: float, position: FloatArray, cov: FloatArray) -> bool:
        """Fuse a direct fix of the target's position (a GPS beacon) into the same belief."""
        return self.tracker.update_position(t, position, cov)

    def on_vehicle(self, altitude: float, wind: tuple[float, float]) -> None:
        """The UAV's altitude above the origin (the target's ground) and the wind estimate
        (n/e m/s, the velocity it blows towards) for the next decisions: the planner
        drifts with the wind, and plans the slant geometry from this height while the
        radar reports slant ranges."""
        self._altitude = altitude
        self._wind = wind

    def estimate(self, t: float) -> TargetEstimate | None:
        return self.tracker.estimate(t) if self.tracker.initialised else None

    def reset(self) -> None:
        self.tracker.reset()
        self.policy.reset()
        self._plan = None

    def avoid_only(self, t: float, uav: UAVState, zones: Sequence[Zone]) -> Decision | None:
        """The policy's escape if the collision cone of a zone (grown by the margin) holds
        the UAV's velocity, else None: what is left of guidance once the target is lost."""
        cfg, g = self.config, self.config.guidance
        problem = build_avoidance(t, uav, zones, dt=g.decision_period_s, horizon=g.horizon,
                                  limits=cfg.limits, sensor_range=g.sensor_range_m,
                                  margin=g.margin_m, model=g.model, wind=self._wind)
        threats = problem.threats()
        if not threats:
            return None
        z, dist = self.policy.escape(problem, [zt for _, zt in threats])
        h = g.horizon
        return Decision(Control(float(z[0]), float(z[h])), Mode.AVOID, dist,
                        np.vstack([z[:h], z[h:]]), tuple(zt.zone.zone_id for _, zt in threats))

    def decide(self, t: float, uav: UAVState, zones: Sequence[Zone]) -> Decision:
        """Choose ``u = (a, phi)`` at autopilot time ``t`` (in the wind and at the altitude
        of :meth:`on_vehicle`).

        Without a track there is nothing to optimise: fly level at constant speed
        (COAST). A stale track still steers on its prediction (mode COAST); what to
        do past a longer silence is the service's business.
        """
        cfg, g = self.config, self.config.guidance
        t0 = _time.perf_counter()
        estimate = self.estimate(t)
        if estimate is None:
            return Decision(Control(0.0, 0.0), Mode.COAST, math.nan, np.zeros((2, g.horizon)),
                            solve_time=_time.perf_counter() - t0)
        problem = build_problem(
            t, uav, estimate, zones,
            dt=g.decision_period_s, horizon=g.horizon, limits=cfg.limits,
            radar=cfg.radar, sensor_range=g.sensor_range_m, margin=g.margin_m,
            objective=g.objective, model=g.model, wind=self._wind,
            height=self._altitude if self._slant else 0.0,
            compiled=g.solver == "compiled",
        )
        warm = None
        if self._plan is not None:
            a = np.append(self._plan[0, 1:], self._plan[0, -1])
            p = np.append(self._plan[1, 1:], self._plan[1, -1])
            warm = np.concatenate([a, p])
        decision = self.policy.decide(problem, warm)
        self._plan = decision.plan
        stale = estimate.stale and decision.mode == Mode.TRACK
        gain = problem.tracking_value(np.concatenate([decision.plan[0], decision.plan[1]]))
        return replace(decision, mode=Mode.COAST if stale else decision.mode, info_gain=gain,
                       solve_time=_time.perf_counter() - t0)
