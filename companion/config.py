"""The companion's field configuration: a YAML file, validated, with command-line overrides.

Every setting has a documented default (``docs/field-config.md``), so an empty file
or no file at all is a valid configuration. Models are strict (unknown keys are
errors) and frozen. Any problem raises :class:`~companion.errors.ConfigError` whose
one-line message names the file (or ``command line``) and the dotted key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from companion.errors import ConfigError
from companion.estimation import TrackerConfig
from companion.frames import LocalFrame
from companion.guidance import (
    POLICIES,
    ConstrainedParams,
    GuidanceConfig,
    PenaltyParams,
    RadarModel,
)
from companion.types import VehicleLimits

__all__ = [
    "COMMAND_LINE",
    "FieldConfig",
    "GuidanceSection",
    "LoggingSection",
    "MavlinkSection",
    "ObstaclesSection",
    "OriginSection",
    "RadarSection",
    "SetpointsSection",
    "SigningSection",
    "TrackerSection",
    "VehicleSection",
    "load_config",
]

#: The ``source`` named by errors in values given as command-line overrides.
COMMAND_LINE = "command line"

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
_LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
_TRACKER_METHODS = ("converted", "ekf")


class SigningSection(BaseModel):
    """MAVLink 2 signing: the key file (64 hex digits or a passphrase) and whether to require it."""

    model_config = _STRICT
    key_file: str | None = None
    require: bool = False

    @field_validator("require")
    @classmethod
    def _needs_key(cls, v: bool, info: ValidationInfo) -> bool:
        if v and not info.data.get("key_file"):
            raise ValueError("true needs a key_file")
        return v


class MavlinkSection(BaseModel):
    """Link to the autopilot and the companion's MAVLink identity."""

    model_config = _STRICT
    url: str | None = None
    system_id: int | None = Field(default=None, ge=1, le=255)
    component_id: int = Field(default=191, ge=1, le=255)
    autopilot_component: int = Field(default=1, ge=1, le=255)
    signing: SigningSection = Field(default_factory=SigningSection)
    stream_rate_hz: float = Field(default=10.0, gt=0, le=50)
    link_timeout_s: float = Field(default=3.0, gt=0, le=60)
    home_wait_s: float = Field(default=2.0, ge=0, le=60)


class VehicleSection(BaseModel):
    """Bounds of the kinematic model (1); every control is clamped to them before sending."""

    model_config = _STRICT
    speed_min: float = Field(default=12.0, gt=0)
    speed_max: float = Field(default=30.0, gt=0, validate_default=True)
    accel_max: float = Field(default=3.0, gt=0)
    bank_max_deg: float = Field(default=35.0, gt=0, lt=90)

    @field_validator("speed_max")
    @classmethod
    def _ordered(cls, v: float, info: ValidationInfo) -> float:
        lo = info.data.get("speed_min")
        if lo is not None and v < lo:
            raise ValueError("speed_max must not be below speed_min")
        return v

    def limits(self) -> VehicleLimits:
        return VehicleLimits(self.speed_min, self.speed_max, self.accel_max,
                             math.radians(self.bank_max_deg))


class RadarSection(BaseModel):
    """Radar model (6): standard deviations proportional to range."""

    model_config = _STRICT
    sigma_r: float = Field(default=0.01, gt=0)
    sigma_phi: float = Field(default=0.0001, gt=0)


class PenaltySection(BaseModel):
    """Tuning of the penalty policy (15)-(16)."""

    model_config = _STRICT
    alpha: float = Field(default=16.0, ge=0)
    c1: float = Field(default=1.0, ge=0)
    c2: float = Field(default=4.0, ge=0)
    scale: float = Field(default=100.0, gt=0)


class ConstrainedSection(BaseModel):
    """Tuning of the constrained policy: metres added to every danger boundary."""

    model_config = _STRICT
    margin_m: float = Field(default=15.0, ge=0)


class GuidanceSection(BaseModel):
    """The decision problem: policy, period T, horizon H, obstacle sensor range r^D."""

    model_config = _STRICT
    policy: str = "hierarchical"
    decision_period_s: float = Field(default=1.0, ge=0.05, le=60)
    horizon: int = Field(default=5, ge=1, le=50)
    sensor_range_m: float = Field(default=500.0, gt=0)
    starts: int = Field(default=2, ge=1, le=10)
    max_iter: int = Field(default=30, ge=1, le=1000)
    penalty: PenaltySection = Field(default_factory=PenaltySection)
    constrained: ConstrainedSection = Field(default_factory=ConstrainedSection)

    @field_validator("policy")
    @classmethod
    def _known(cls, v: str) -> str:
        if v not in POLICIES:
            raise ValueError(f"unknown policy {v!r} (one of {', '.join(POLICIES)})")
        return v

    @field_validator("decision_period_s")
    @classmethod
    def _whole_ms(cls, v: float) -> float:
        if abs(v * 1000.0 - round(v * 1000.0)) > 1e-6:
            raise ValueError("must be a whole number of milliseconds")
        return v


class TrackerSection(BaseModel):
    """Target filter tuning and how long radar silence may last."""

    model_config = _STRICT
    accel_noise: float = Field(default=0.5, gt=0)
    init_speed_std: float = Field(default=20.0, gt=0)
    stale_after_s: float = Field(default=5.0, gt=0)
    lost_after_s: float = Field(default=15.0, gt=0, validate_default=True)
    method: str = "converted"

    @field_validator("method")
    @classmethod
    def _method(cls, v: str) -> str:
        if v not in _TRACKER_METHODS:
            raise ValueError(f"unknown method {v!r} (one of {', '.join(_TRACKER_METHODS)})")
        return v

    @field_validator("lost_after_s")
    @classmethod
    def _after_stale(cls, v: float, info: ValidationInfo) -> float:
        stale = info.data.get("stale_after_s")
        if stale is not None and v < stale:
            raise ValueError("lost_after_s must not be below stale_after_s")
        return v


class ObstaclesSection(BaseModel):
    """Obstacle inputs besides NO_FLY_ZONE: ADS-B traffic and fence exclusion circles."""

    model_config = _STRICT
    adsb_protection_radius_m: float = Field(default=150.0, gt=0)
    adsb_danger_radius_m: float = Field(default=300.0, gt=0, validate_default=True)
    use_adsb: bool = True
    use_fence: bool = True
    fence_danger_buffer_m: float = Field(default=70.0, ge=0)
    zone_timeout_s: float = Field(default=5.0, gt=0)

    @field_validator("adsb_danger_radius_m")
    @classmethod
    def _danger_outside(cls, v: float, info: ValidationInfo) -> float:
        prot = info.data.get("adsb_protection_radius_m")
        if prot is not None and v < prot:
            raise ValueError("adsb_danger_radius_m must not be below adsb_protection_radius_m")
        return v


class SetpointsSection(BaseModel):
    """Re-sending of the bank setpoint between decisions (ArduPlane drops it after 3 s)."""

    model_config = _STRICT
    bank_resend_hz: float = Field(default=10.0, ge=5, le=50)
    max_hold_s: float = Field(default=2.5, gt=0, le=10)


class OriginSection(BaseModel):
    """Geodetic origin of the local NED frame."""

    model_config = _STRICT
    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=180)
    alt_m: float = 0.0

    def frame(self) -> LocalFrame:
        return LocalFrame(self.lat_deg, self.lon_deg, self.alt_m)


class LoggingSection(BaseModel):
    """Where the run's logs go and how verbose the console is."""

    model_config = _STRICT
    dir: str = "logs"
    level: str = "INFO"
    tlog: bool = True
    decisions: bool = True
    status_interval_s: float = Field(default=5.0, gt=0)

    @field_validator("level")
    @classmethod
    def _level(cls, v: str) -> str:
        up = v.upper()
        if up not in _LOG_LEVELS:
            raise ValueError(f"unknown level {v!r} (one of {', '.join(_LOG_LEVELS)})")
        return up


class FieldConfig(BaseModel):
    """The whole field configuration (``examples/field-config.yaml`` shows every key)."""

    model_config = _STRICT
    mavlink: MavlinkSection = Field(default_factory=MavlinkSection)
    vehicle: VehicleSection = Field(default_factory=VehicleSection)
    radar: RadarSection = Field(default_factory=RadarSection)
    guidance: GuidanceSection = Field(default_factory=GuidanceSection)
    tracker: TrackerSection = Field(default_factory=TrackerSection)
    obstacles: ObstaclesSection = Field(default_factory=ObstaclesSection)
    setpoints: SetpointsSection = Field(default_factory=SetpointsSection)
    origin: OriginSection | None = None
    logging: LoggingSection = Field(default_factory=LoggingSection)

    def guidance_config(self) -> GuidanceConfig:
        """The :class:`GuidanceConfig` the service (and an equivalent campaign) runs with."""
        g = self.guidance
        radar = RadarModel(sigma_r=self.radar.sigma_r, sigma_phi=self.radar.sigma_phi)
        tracker = TrackerConfig(
            sigma_r=self.radar.sigma_r,
            sigma_phi=self.radar.sigma_phi,
            accel_noise=self.tracker.accel_noise,
            init_speed_std=self.tracker.init_speed_std,
            stale_after=self.tracker.stale_after_s,
            method=self.tracker.method,
        )
        return GuidanceConfig(
            limits=self.vehicle.limits(),
            decision_period=g.decision_period_s,
            horizon=g.horizon,
            policy=g.policy,
            radar=radar,
            tracker=tracker,
            sensor_range=g.sensor_range_m,
            penalty=PenaltyParams(g.penalty.alpha, g.penalty.c1, g.penalty.c2, g.penalty.scale),
            constrained=ConstrainedParams(margin=g.constrained.margin_m),
            starts=g.starts,
            max_iter=g.max_iter,
        )


def _read_yaml(path: str) -> dict[str, Any]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError(f"cannot read: {reason}", source=path) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"invalid YAML{where}", source=path) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError("top level must be a mapping", source=path)
    return data


def _apply_override(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``data[a][b]... = value`` for ``dotted = "a.b..."``, creating mappings on the way."""
    parts = dotted.split(".")
    node = data
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if child is None:
            child = {}
        elif not isinstance(child, dict):
            raise ConfigError("not a section", source=COMMAND_LINE, key=".".join(parts[: i + 1]))
        else:
            child = dict(child)
        node[part] = child
        node = child
    node[parts[-1]] = value


def nested_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted-key overrides as the nested mapping a field-config YAML file holds
    (for writing a config file for another process)."""
    data: dict[str, Any] = {}
    for key, value in overrides.items():
        _apply_override(data, key, value)
    return data


def _loc_key(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(x) for x in loc) or "(top)"


def _message(err: Mapping[str, Any]) -> str:
    if err.get("type") == "extra_forbidden":
        return "unknown key"
    msg = str(err.get("msg", "invalid value"))
    return msg.removeprefix("Value error, ")


def load_config(path: str | None, overrides: Mapping[str, Any] | None = None) -> FieldConfig:
    """Load ``path`` (None = defaults only) with dotted-key ``overrides`` applied on top.

    ``overrides`` maps dotted keys to values, e.g. ``{"guidance.policy": "penalty"}``;
    values of None are ignored (an absent command-line flag).
    """
    source = path if path is not None else "(defaults)"
    data = _read_yaml(path) if path is not None else {}
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    for key, value in given.items():
        _apply_override(data, key, value)
    try:
        return FieldConfig.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = _loc_key(tuple(err["loc"]))
        from_cli = any(key == k or key.startswith(k + ".") for k in given)
        raise ConfigError(_message(err), source=COMMAND_LINE if from_cli else source,
                          key=key) from None
