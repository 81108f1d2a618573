"""Scenario files (docs/conventions.md): schema, validation and loading.

A bad scenario raises :class:`~companion.errors.ConfigError` whose message is one
line naming the file and the key. Bundled scenarios ship in ``sim_autopilot/scenarios``
and load by bare name (``reference``) as well as by path.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from companion.config import parse_yaml
from companion.errors import ConfigError
from companion.frames import LocalFrame
from companion.types import VehicleLimits, Zone
from companion.zones import polygon_problem, polygon_zone
from sim_autopilot.autopilot.params import ParamError, validate_overrides

_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Origin(BaseModel):
    model_config = _STRICT
    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=180)
    alt_m: float = 0.0

    @property
    def frame(self) -> LocalFrame:
        return LocalFrame(self.lat_deg, self.lon_deg, self.alt_m)


class Limits(BaseModel):
    model_config = _STRICT
    speed_min: float = Field(gt=0)
    speed_max: float = Field(gt=0)
    accel_max: float = Field(gt=0)
    bank_max_deg: float = Field(gt=0, lt=90)

    @model_validator(mode="after")
    def _order(self) -> Limits:
        if self.speed_min > self.speed_max:
            raise ValueError("speed_min must not exceed speed_max")
        return self

    def to_limits(self) -> VehicleLimits:
        return VehicleLimits(self.speed_min, self.speed_max, self.accel_max,
                             math.radians(self.bank_max_deg))


class UAV(BaseModel):
    """The UAV's start, limits and how the sim flies it.

    ``dynamics``: ``kinematic`` (model (1) integrated at the physics rate) or ``jsbsim``
    (docs/conventions.md, Scenario files: the 6-DoF JSBSim aircraft named by
    ``airframe``, one that ships with the ``jsbsim`` package, flown by ArduPlane-like
    inner loops, see :mod:`sim_autopilot.vehicle.jsbsim_model`; needs
    ``pip install '.[jsbsim]'``).
    ``response``: ``ideal`` (default, the paper's vehicle: the bank follows the demand at
    once, or through SIM_ROLL_TC's lag, and the airspeed ramps at the demanded rate) or
    ``arduplane`` (ArduPlane's roll controller and a TECS-like airspeed response, tuned
    by RLL2SRV_TCONST / RLL2SRV_RMAX / TECS_* from the parameter table; see
    :mod:`sim_autopilot.vehicle.kinematic`). ``speed`` is the start airspeed.
    """

    model_config = _STRICT
    north: float
    east: float
    speed: float = Field(gt=0)
    heading_deg: float
    altitude_m: float = 100.0
    limits: Limits
    dynamics: Literal["kinematic", "jsbsim"] = "kinematic"
    response: Literal["ideal", "arduplane"] = "ideal"

    airframe: str = "J3Cub"

    @model_validator(mode="after")
    def _jsbsim_installed(self) -> UAV:
        if self.dynamics == "jsbsim":
            from sim_autopilot.vehicle.jsbsim_model import airframe_problem

            problem = airframe_problem(self.airframe)
            if problem:
                raise ValueError(problem)
        return self

    @model_validator(mode="after")
    def _speed_in_limits(self) -> UAV:
        if not (self.limits.speed_min <= self.speed <= self.limits.speed_max):
            raise ValueError("speed must lie within limits.speed_min..speed_max")
        return self


class Beacon(BaseModel):
    """A GPS beacon on the target (docs/conventions.md): GLOBAL_POSITION_INT of the target
    from system ``sysid`` at ``rate_hz``, with white noise of ``std_m`` per axis, stamped
    on a clock that booted ``clock_offset_s`` before the autopilot's. ``radar: false``:
    the radar is silent (the beacon is the only target source)."""

    model_config = _STRICT
    sysid: int = Field(ge=2, le=255)  # 1 is the simulated vehicle's
    rate_hz: float = Field(gt=0, le=50)
    std_m: float = Field(gt=0, le=1000)
    clock_offset_s: float = Field(default=0.0, ge=0, le=4_000_000)
    radar: bool = True


class Target(BaseModel):
    """Either constant velocity with noise, or a road ``path`` driven at ``speed``;
    ``beacon``: it also carries a GPS beacon (absent: none)."""

    model_config = _STRICT
    north: float | None = None
    east: float | None = None
    vel_north: float = 0.0
    vel_east: float = 0.0
    accel_noise_std: float = Field(default=0.0, ge=0)
    path: list[tuple[float, float]] | None = None
    speed: float | None = Field(default=None, gt=0)
    beacon: Beacon | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> Target:
        if self.path is not None:
            if len(self.path) < 2 or self.speed is None:
                raise ValueError("a path target needs >= 2 points and a speed")
        elif self.north is None or self.east is None:
            raise ValueError("give north/east (constant velocity) or path + speed")
        return self


class Radar(BaseModel):
    """The radar model (6): range and bearing stds are ``sigma_r`` and ``sigma_phi`` per
    metre of the measured range. ``geometry``: ``planar`` (the paper's: the horizontal
    range) or ``slant`` (the 3-D range from the UAV at ``uav.altitude_m`` to the target
    on flat ground at the origin's altitude; the bearing stays horizontal)."""

    model_config = _STRICT
    sigma_r: float = Field(gt=0)
    sigma_phi: float = Field(gt=0)
    period_s: float = Field(default=1.0, gt=0)
    geometry: Literal["planar", "slant"] = "planar"


class Navigation(BaseModel):
    """Error of the UAV position the autopilot reports (GNSS), per horizontal axis:
    white noise plus a first-order Gauss-Markov bias of std ``bias_std_m`` and
    correlation time ``bias_tau_s``. The radar measures from the true position."""

    model_config = _STRICT
    white_std_m: float = Field(default=0.0, ge=0)
    bias_std_m: float = Field(default=0.0, ge=0)
    bias_tau_s: float = Field(default=60.0, gt=0)


class Obstacle(BaseModel):
    model_config = _STRICT
    north: float
    east: float
    r_nofly: float = Field(gt=0)
    r_danger: float = Field(gt=0)
    vel_north: float = 0.0
    vel_east: float = 0.0
    minor_ratio: float = Field(default=1.0, gt=0, le=1)
    orientation_deg: float = 0.0

    @model_validator(mode="after")
    def _radii(self) -> Obstacle:
        if self.r_nofly > self.r_danger:
            raise ValueError("r_nofly must not exceed r_danger")
        return self

    def to_zone(self, zone_id: int, dn: float = 0.0, de: float = 0.0) -> Zone:
        return Zone(zone_id, self.north + dn, self.east + de, self.r_nofly, self.r_danger,
                    self.vel_north, self.vel_east, self.minor_ratio,
                    math.radians(self.orientation_deg), 0.0)


class Wind(BaseModel):
    """A steady wind plus a random horizontal gust (absent: calm air).

    ``speed_mps`` from ``from_deg`` (clockwise from north, where it blows FROM, as
    MAVLink's WIND reports it); ``gust_std_mps``: the standard deviation of each
    horizontal gust component, a first-order Gauss-Markov process with the Dryden
    model's correlation time (:class:`sim_autopilot.world.wind.WindField`).
    """

    model_config = _STRICT
    speed_mps: float = Field(ge=0, le=100)
    from_deg: float = 0.0
    gust_std_mps: float = Field(default=0.0, ge=0, le=30)


class PolygonObstacle(BaseModel):
    """A static polygon (docs/conventions.md): ``polygon`` [[north, east], ...] is the
    no-fly boundary and the danger zone is it grown by ``danger_margin_m``; with
    ``inclusion: true`` it is a fence to stay inside instead (outside is no-fly, the
    danger band lies ``danger_margin_m`` inside its edge). Served as fence polygons."""

    model_config = _STRICT
    polygon: list[tuple[float, float]]
    danger_margin_m: float = Field(ge=0)
    inclusion: bool = False

    @field_validator("polygon")
    @classmethod
    def _simple(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        why = polygon_problem(v)
        if why:
            raise ValueError(why)
        return v

    def to_zone(self, zone_id: int, dn: float = 0.0, de: float = 0.0) -> Zone:
        """The zone; an exclusion polygon moved by (dn, de), a fence where it is."""
        if self.inclusion:
            dn = de = 0.0
        return polygon_zone(zone_id, [(n + dn, e + de) for n, e in self.polygon],
                            self.danger_margin_m, inclusion=self.inclusion)


def _obstacle_kind(v: Any) -> str:
    has_polygon = "polygon" in v if isinstance(v, dict) else isinstance(v, PolygonObstacle)
    return "polygon" if has_polygon else "circle"


#: A scenario obstacle: a circle or ellipse (:class:`Obstacle`) or a polygon.
AnyObstacle = Annotated[
    Annotated[Obstacle, Tag("circle")] | Annotated[PolygonObstacle, Tag("polygon")],
    Discriminator(_obstacle_kind),
]


class Randomize(BaseModel):
    model_config = _STRICT
    uav_position_std_m: float = Field(default=0.0, ge=0)
    obstacle_position_std_m: float = Field(default=0.0, ge=0)


class Scenario(BaseModel):
    model_config = _STRICT
    name: str
    description: str = ""
    duration_s: float = Field(gt=0, le=86_400)
    origin: Origin
    uav: UAV
    target: Target
    radar: Radar
    obstacle_detection_range_m: float = Field(gt=0)
    obstacles: list[AnyObstacle] = Field(default_factory=list)
    randomize: Randomize = Field(default_factory=Randomize)
    #: Error of the reported UAV position (absent: exact, the paper's).
    navigation: Navigation | None = None
    #: The air's motion (absent: calm, the paper's world).
    wind: Wind | None = None
    #: ArduPlane parameters overriding the sim autopilot's defaults (docs/conventions.md);
    #: absent: the paper's vehicle (see :meth:`autopilot_overrides`).
    autopilot_params: dict[str, float] | None = None
    #: Whether the sim's ArduPlane flies DO_REPOSITION's radius (4.2 on); false: 4.1's
    #: behaviour, the loiter at WP_LOITER_RAD whatever radius is sent.
    reposition_radius: bool = False

    @field_validator("obstacles")
    @classmethod
    def _few(cls, v: list[AnyObstacle]) -> list[AnyObstacle]:
        if len(v) > 1000:
            raise ValueError("at most 1000 obstacles")
        return v

    @field_validator("autopilot_params", mode="before")
    @classmethod
    def _known_params(cls, v: Any) -> Any:
        if v is None:
            return None
        if not isinstance(v, dict):
            raise ValueError("must be a mapping of ArduPlane parameter names to values")
        if not all(isinstance(k, str) for k in v):
            raise ValueError("parameter names must be strings")
        return validate_overrides(v)


    def autopilot_overrides(self) -> dict[str, float]:
        """The ArduPlane parameters the sim flies with, over ArduPlane's defaults.

        Given: ``autopilot_params``. Absent (docs/conventions.md: absent = the paper's
        model): the scenario's own vehicle, i.e. AIRSPEED_MIN/MAX and ROLL_LIMIT_DEG from
        ``uav.limits``, cruise at the start speed, and no stall prevention (model (1)
        has none), so a scenario written before these keys flies as it always did.
        """
        if self.autopilot_params is not None:
            return dict(self.autopilot_params)
        lim = self.uav.limits
        return {"AIRSPEED_MIN": lim.speed_min, "AIRSPEED_MAX": lim.speed_max,
                "AIRSPEED_CRUISE": min(max(self.uav.speed, lim.speed_min), lim.speed_max),
                "ROLL_LIMIT_DEG": lim.bank_max_deg, "STALL_PREVENTION": 0.0}


def bundled_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    root = resources.files("sim_autopilot") / "scenarios"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))


def _resolve(spec: str | Path) -> tuple[str, str]:
    """(display name, YAML text) for a path or a bundled scenario name."""
    p = Path(spec)
    if p.exists():
        try:
            return str(p), p.read_text()
        except OSError as exc:
            raise ConfigError(f"cannot read: {exc.strerror}", source=str(p)) from None
        except UnicodeDecodeError:
            raise ConfigError("not UTF-8 text", source=str(p)) from None
    name = str(spec)
    res = resources.files("sim_autopilot") / "scenarios" / f"{name}.yaml"
    if res.is_file():
        return f"{name} (bundled)", res.read_text()
    raise ConfigError(
        f"no such file or bundled scenario (bundled: {', '.join(bundled_scenarios())})",
        source=str(spec),
    )


def parse_scenario(data: Any, source: str) -> Scenario:
    """Validate a parsed YAML document; errors name the source and the first bad key."""
    if not isinstance(data, dict):
        raise ConfigError("top level must be a mapping", source=source)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = list(err["loc"])
        if len(loc) > 2 and loc[0] == "obstacles" and loc[2] in ("circle", "polygon"):
            del loc[2]  # the obstacle kind's tag (:data:`AnyObstacle`) is no key
        key = ".".join(str(x) for x in loc) or "(top)"
        msg = err["msg"]
        cause = (err.get("ctx") or {}).get("error")
        if isinstance(cause, ParamError):  # name the parameter: autopilot_params.NAME
            key, msg = f"{key}.{cause.param_name}", str(cause)
        raise ConfigError(msg, source=source, key=key) from None


def load_scenario(spec: str | Path) -> Scenario:
    """Load a scenario by path or bundled name (``reference``, ``crossing``, ``corridor``)."""
    source, text = _resolve(spec)
    return parse_scenario(parse_yaml(text, source), source)
