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
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import ValidationError

from companion.errors import ConfigError
from companion.estimation import RadarModel, RadarTargetTracker, TrackerConfig
from companion.guidance.policies import POLICIES, Policy
from companion.guidance.problem import build_avoidance, build_problem
from companion.guidance.settings import GuidanceFields, Objective, guidance_section
from companion.guidance.solvers import SolverName
from companion.maths import kernels
from companion.maths.trajectory import Model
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

if TYPE_CHECKING:
    GuidanceSection = GuidanceFields
else:
    #: The field config's ``guidance`` section: :class:`GuidanceFields` and one
    #: sub-section per policy with parameters.
    GuidanceSection = guidance_section(POLICIES, __name__)

_log = logging.getLogger(__name__)
_warned: list[bool] = []  # the fallback is said once per process
_G = GuidanceFields()
#: GuidanceConfig's names for the GuidanceFields it carries under another name.
_RENAMED = {"decision_period_s": "decision_period", "sensor_range_m": "sensor_range",
            "margin_m": "margin"}


def default_params() -> dict[str, Any]:
    """Every registered policy's default parameters, by policy name."""
    return {name: cls.Params() for name, cls in POLICIES.items() if cls.Params is not None}


@dataclass(frozen=True, slots=True)
class GuidanceConfig:
    """Everything the guidance core needs, in SI units.

    The defaults and bounds are the field config's (:class:`GuidanceFields`,
    :class:`~companion.types.VehicleSection`, :class:`~companion.estimation.RadarModel`,
    :class:`~companion.estimation.TrackerConfig`, each policy's ``Params``):
    :meth:`from_settings` maps the field config onto this. ``params`` holds the
    parameters of every policy by name (the one running is ``policy``'s).
    """

    limits: VehicleLimits = field(default_factory=lambda: VehicleSection().limits())
    decision_period: float = _G.decision_period_s
    horizon: int = _G.horizon
    policy: str = _G.policy
    radar: RadarModel = field(default_factory=RadarModel)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    sensor_range: float = _G.sensor_range_m
    params: dict[str, Any] = field(default_factory=default_params)
    starts: int = _G.starts
    max_iter: int = _G.max_iter
    margin: float = _G.margin_m
    objective: Objective = _G.objective
    model: Model = _G.model
    solver: SolverName = _G.solver

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ConfigError(f"unknown policy {self.policy!r} (one of {', '.join(POLICIES)})",
                              key="policy")
        for name, params in self.params.items():
            if name not in POLICIES or type(params) is not POLICIES[name].Params:
                raise ConfigError(f"{type(params).__name__} are not {name!r}'s parameters",
                                  key=f"params.{name}")
        try:
            GuidanceFields(policy=self.policy, decision_period_s=self.decision_period,
                           horizon=self.horizon, sensor_range_m=self.sensor_range,
                           starts=self.starts, max_iter=self.max_iter, margin_m=self.margin,
                           objective=self.objective, model=self.model, solver=self.solver)
        except ValidationError as exc:
            err = exc.errors()[0]
            key = str(err["loc"][0]) if err["loc"] else "(top)"
            raise ConfigError(str(err["msg"]).removeprefix("Value error, "),
                              key=_RENAMED.get(key, key)) from None

    @classmethod
    def from_settings(
        cls, guidance: GuidanceFields, vehicle: VehicleSection, radar: RadarModel,
        tracker: TrackerConfig,
    ) -> GuidanceConfig:
        """The config the field config's sections describe."""
        return cls(
            limits=vehicle.limits(),
            decision_period=guidance.decision_period_s,
            horizon=guidance.horizon,
            policy=guidance.policy,
            radar=radar,
            tracker=tracker,
            sensor_range=guidance.sensor_range_m,
            params={name: getattr(guidance, name) for name in default_params()},
            starts=guidance.starts,
            max_iter=guidance.max_iter,
            margin=guidance.margin_m,
            objective=guidance.objective,
            model=guidance.model,
            solver=guidance.solver,
        )

    def with_params(self, params: Any) -> GuidanceConfig:
        """This config with ``params`` for the policy whose ``Params`` they are."""
        names = [name for name, c in POLICIES.items() if c.Params is type(params)]
        if not names:
            raise ConfigError(f"no policy takes {type(params).__name__}", key="params")
        return replace(self, params={**self.params, names[0]: params})


def make_policy(config: GuidanceConfig) -> Policy:
    """Instantiate the configured policy with its parameters."""
    return POLICIES[config.policy](config.params.get(config.policy), starts=config.starts,
                                   max_iter=config.max_iter, solver=config.solver)


class GuidanceCore:
    """Belief update on each radar measurement, one decision per period."""

    def __init__(self, config: GuidanceConfig) -> None:
        self.config = config
        self.tracker = RadarTargetTracker(config.tracker, config.radar)
        self.policy = make_policy(config)
        if self.policy.compiled:
            took = kernels.warm_up()  # before the first decision, never during one
            _log.debug("guidance kernels ready in %.2f s", took)
        elif config.solver == "compiled" and not _warned:
            _warned.append(True)
            _log.warning("the compiled kernels are unavailable (numba missing, or "
                         "FISHER_GUIDANCE_NO_JIT set): guidance.solver compiled runs as slsqp")
        self._plan: FloatArray | None = None
        self._slant = False  # the last fused radar range was slant (plan in 3-D geometry)
        self._altitude = 0.0  # m above the origin (the target's ground)
        self._wind: tuple[float, float] = (0.0, 0.0)

    @property
    def policy_name(self) -> str:
        return self.config.policy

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
        cfg = self.config
        problem = build_avoidance(t, uav, zones, dt=cfg.decision_period, horizon=cfg.horizon,
                                  limits=cfg.limits, sensor_range=cfg.sensor_range,
                                  margin=cfg.margin, model=cfg.model, wind=self._wind)
        threats = problem.threats()
        if not threats:
            return None
        z, dist = self.policy.escape(problem, [zt for _, zt in threats])
        h = cfg.horizon
        return Decision(Control(float(z[0]), float(z[h])), Mode.AVOID, dist,
                        np.vstack([z[:h], z[h:]]), tuple(zt.zone.zone_id for _, zt in threats))

    def decide(self, t: float, uav: UAVState, zones: Sequence[Zone]) -> Decision:
        """Choose ``u = (a, phi)`` at autopilot time ``t`` (in the wind and at the altitude
        of :meth:`on_vehicle`).

        Without a track there is nothing to optimise: fly level at constant speed
        (COAST). A stale track still steers on its prediction (mode COAST); what to
        do past a longer silence is the service's business.
        """
        cfg = self.config
        t0 = _time.perf_counter()
        estimate = self.estimate(t)
        if estimate is None:
            h = cfg.horizon
            return Decision(Control(0.0, 0.0), Mode.COAST, math.nan, np.zeros((2, h)),
                            solve_time=_time.perf_counter() - t0)
        problem = build_problem(
            t, uav, estimate, zones,
            dt=cfg.decision_period, horizon=cfg.horizon, limits=cfg.limits,
            radar=cfg.radar, sensor_range=cfg.sensor_range, margin=cfg.margin,
            objective=cfg.objective, model=cfg.model, wind=self._wind,
            height=self._altitude if self._slant else 0.0,
            compiled=cfg.solver == "compiled",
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
