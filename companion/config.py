"""The companion's field configuration: a YAML file, validated, with command-line overrides.

Every setting is declared once, in the :func:`~companion.types.section` class of the
code that uses it (default, bounds, description): the radar model and the tracker in
:mod:`companion.estimation`, the vehicle limits in :mod:`companion.types`, the
guidance settings in :mod:`companion.guidance.settings` and each policy's own
parameters in its module, the fallback in :mod:`companion.guidance.fallback`; the
service's own settings below. :class:`FieldConfig`
assembles them, and the settings table of ``docs/field-config.md`` is generated from
them (``python -m companion.config --markdown``), so an empty file or no file at all
is a valid configuration. Models are strict (unknown keys are errors) and frozen.
Any problem raises :class:`~companion.errors.ConfigError` whose one-line message
names the file (or ``command line``) and the dotted key.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, get_args

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from companion.errors import ConfigError
from companion.estimation import RadarModel, TrackerConfig
from companion.frames import LocalFrame
from companion.guidance import GuidanceConfig, GuidanceSection
from companion.guidance.fallback import FallbackSettings
from companion.types import VehicleSection, not_below, one_of, section
from companion.vehicle.beacon import TargetSection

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
    "TargetSection",
    "TrackerSection",
    "VehicleSection",
    "load_config",
    "nested_overrides",
    "settings_markdown",
]

#: The ``source`` named by errors in values given as command-line overrides.
COMMAND_LINE = "command line"

#: The ``radar`` and ``tracker`` sections are the estimator's own settings classes.
RadarSection = RadarModel
TrackerSection = TrackerConfig

_LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


@section
class SigningSection:
    """MAVLink 2 signing: the key file (64 hex digits or a passphrase) and whether to require it."""

    key_file: str | None = Field(default=None, description="MAVLink 2 signing key file: one "
                                 "line, 64 hex digits (the key) or a passphrase (SHA-256 "
                                 "hashed, as MAVProxy's `signing setup`). Keep it `chmod 600`.")
    require: bool = Field(default=False, description="Reject unsigned and wrongly signed input "
                          "(counted). Needs `key_file`.")

    @field_validator("require")
    @classmethod
    def _needs_key(cls, v: bool, info: ValidationInfo) -> bool:
        if v and not info.data.get("key_file"):
            raise ValueError("true needs a key_file")
        return v


@section
class MavlinkSection:
    """Link to the autopilot and the companion's MAVLink identity."""

    url: str | None = Field(default=None, description="Link to the autopilot as pymavlink "
                            "spells it: `udpin:0.0.0.0:14550`, `udpout:HOST:PORT`, "
                            "`tcp:HOST:PORT`, `tcpin:HOST:PORT`, a serial device "
                            "`/dev/ttyAMA0,921600`. Required (here or `--mavlink`).")
    system_id: int | None = Field(default=None, ge=1, le=255, description="The vehicle's "
                                  "system id; the companion speaks as the same system. `null`: "
                                  "learned from the autopilot's stream (ArduPilot plane "
                                  "heartbeats and positions from one address; the link is "
                                  "opened as system 1 until then). Set it in the field: then "
                                  "nothing else is adopted.")
    peer: str | None = Field(default=None, description="`HOST:PORT` (IPv6 in brackets) of the "
                             "autopilot or router for a `udpin` link: the only address "
                             "listened to and answered, from the start. `null`: the address "
                             "of the autopilot's stream (docs/reliability.md, threat model).")

    @field_validator("peer")
    @classmethod
    def _host_port(cls, v: str | None) -> str | None:
        host, sep, port = (v or "").rpartition(":")
        if v is not None and not (sep and host.strip("[]") and port.isdigit()
                                  and 0 < int(port) < 65536):
            raise ValueError("must be HOST:PORT with a port in 1..65535")
        return v

    component_id: int = Field(default=191, ge=1, le=255, description="The companion's "
                              "component id (`MAV_COMP_ID_ONBOARD_COMPUTER`).")
    autopilot_component: int = Field(default=1, ge=1, le=255, description="The autopilot's "
                                     "component id. HEARTBEAT, GLOBAL_POSITION_INT, "
                                     "HOME_POSITION, WIND, the fence download and COMMAND_ACK "
                                     "are taken only from it; RADAR_TARGET_MEASUREMENT, "
                                     "NO_FLY_ZONE and ADSB_VEHICLE from any component of the "
                                     "vehicle's system except the companion's own "
                                     "`component_id`.")
    signing: SigningSection = Field(default_factory=SigningSection)
    stream_rate_hz: float = Field(default=10.0, gt=0, le=50, description="Rate requested with "
                                  "`MAV_CMD_SET_MESSAGE_INTERVAL` for GLOBAL_POSITION_INT, "
                                  "ATTITUDE, VFR_HUD and WIND (HEARTBEAT at 1 Hz), on every "
                                  "(re)connection; one found short of it (its request lost) is "
                                  "asked for again (docs/mavlink.md, the stream watch).")
    link_timeout_s: float = Field(default=3.0, gt=0, le=60, description="No autopilot HEARTBEAT "
                                  "for this long (wall clock): the link is lost, nothing is "
                                  "commanded until a heartbeat arrives again.")
    home_wait_s: float = Field(default=2.0, ge=0, le=60, description="Without `origin`: how long "
                               "to wait for HOME_POSITION (requested on connection) before "
                               "taking the first position as the local origin.")


@section
class ObstaclesSection:
    """Obstacle inputs besides NO_FLY_ZONE: ADS-B traffic and the autopilot's fence."""

    adsb_protection_radius_m: float = Field(default=150.0, gt=0, description="No-fly radius "
                                            "around ADS-B traffic.")
    adsb_danger_radius_m: float = Field(default=300.0, gt=0, validate_default=True,
                                        description="Danger radius around ADS-B traffic (>= the "
                                        "protection radius).")
    use_adsb: bool = Field(default=True, description="Treat ADSB_VEHICLE reports (valid "
                           "coordinates required) as moving zones; velocity from `hor_velocity` "
                           "and `heading` when both are flagged valid.")
    use_fence: bool = Field(default=True, description="Download the fence (mission protocol, "
                            "mission_type FENCE) on every connection: exclusion circles and "
                            "polygons become static no-fly zones, inclusion polygons and "
                            "circles a boundary every policy keeps inside. Other fence items "
                            "(the return point) are ignored.")
    fence_danger_buffer_m: float = Field(default=70.0, ge=0, description="m, the danger band "
                                         "of a fence zone: an exclusion circle's or polygon's "
                                         "danger zone is it grown by this; an inclusion "
                                         "fence's lies this far inside its edge.")
    adsb_vertical_band_m: float | None = Field(default=None, gt=0, description="m: ADS-B "
                                               "traffic whose altitude (flagged valid) is more "
                                               "than this above or below ours is ignored (its "
                                               "zone dropped). `null`: every report counts, "
                                               "whatever its altitude (the planar model).")
    adsb_receiver_sysids: tuple[int, ...] = Field(default=(), description="System ids of "
                                                  "MAVLink ADS-B receivers whose ADSB_VEHICLE "
                                                  "reports are taken besides the vehicle's own "
                                                  "(a receiver with its own system id); "
                                                  "anything else from them is still refused.")
    zone_timeout_s: float = Field(default=5.0, gt=0, description="s: a NO_FLY_ZONE or ADS-B "
                                  "zone not refreshed for this long (autopilot clock) is "
                                  "unseen: its centre predicted from its last velocity, its "
                                  "boundaries grown by `unseen_growth_mps`; it is dropped only "
                                  "out of reach (farther than `guidance.sensor_range_m` + "
                                  "(`vehicle.speed_max` + its speed + the growth) x (H+1) T), "
                                  "reported inactive, or (ADS-B) outside the vertical band. "
                                  "Fence zones stay.")
    unseen_growth_mps: float = Field(default=3.0, ge=0, le=50, description="m/s: how fast an "
                                     "unseen zone's no-fly and danger boundaries grow, counted "
                                     "from its last report: the position error of a "
                                     "constant-velocity prediction whose velocity is off by "
                                     "this much. 3 m/s is ADS-B's velocity accuracy category "
                                     "NACv 2 (95 % bound < 3 m/s); set it from the obstacle "
                                     "sensor's velocity accuracy.")

    _danger_outside = not_below("adsb_danger_radius_m", "adsb_protection_radius_m")

    @field_validator("adsb_receiver_sysids")
    @classmethod
    def _system_ids(cls, v: tuple[int, ...]) -> tuple[int, ...]:
        if any(not 1 <= s <= 255 for s in v):
            raise ValueError("system ids are 1..255")
        return v


@section
class SetpointsSection:
    """Re-sending of the bank setpoint between decisions (ArduPlane drops it after 3 s)."""

    bank_resend_hz: float = Field(default=10.0, ge=5, le=50, description="Re-send the last bank "
                                  "setpoint this often between decisions (5..50 Hz): ArduPlane "
                                  "drops a forced roll after 3 s.")
    max_hold_s: float = Field(default=2.5, gt=0, le=10, description="Stop re-sending a setpoint "
                              "once it is older than T + this (decisions stopped, e.g. no "
                              "positions): ArduPlane's own 3 s timeout then hands it to its "
                              "own navigation, which circles the guided waypoint.")


@section
class OriginSection:
    """Geodetic origin of the local NED frame."""

    lat_deg: float = Field(ge=-90, le=90, description="deg, -90..90.")
    lon_deg: float = Field(ge=-180, le=180, description="deg, -180..180.")
    alt_m: float = Field(default=0.0, description="m AMSL; also the altitude reported for the "
                         "(ground) target.")

    def frame(self) -> LocalFrame:
        return LocalFrame(self.lat_deg, self.lon_deg, self.alt_m)


@section
class LoggingSection:
    """Where the run's logs go and how verbose the console is."""

    dir: str = Field(default="logs", description="Each run writes `<dir>/<UTC timestamp>/` "
                     "(relative paths: from the working directory). An unwritable directory "
                     "costs one warning; the flight goes on without logs.")
    level: str = Field(default="INFO", description="`DEBUG`, `INFO`, `WARNING`, `ERROR` (`-v` "
                       "forces `DEBUG`). Log lines go to stderr.")
    tlog: bool = Field(default=True, description="Write the MAVLink traffic as "
                       "`<run>/mavlink.tlog` (MAVProxy format, flushed per message).")
    decisions: bool = Field(default=True, description="Write `<run>/decisions.jsonl`, one JSON "
                            "object per decision, flushed every cycle.")
    status_interval_s: float = Field(default=5.0, gt=0, description="When stdout is not a "
                                     "terminal, the status line is logged this often instead "
                                     "of refreshed in place.")

    _level = one_of("level", _LOG_LEVELS, "level", fold=str.upper)


class FieldConfig(BaseModel):
    """The whole field configuration (``examples/field-config.yaml`` shows every key)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    mavlink: MavlinkSection = Field(default_factory=MavlinkSection)
    vehicle: VehicleSection = Field(default_factory=VehicleSection)
    radar: RadarModel = Field(default_factory=RadarModel)
    guidance: GuidanceSection = Field(default_factory=GuidanceSection)
    tracker: TrackerConfig = Field(default_factory=TrackerConfig)
    obstacles: ObstaclesSection = Field(default_factory=ObstaclesSection)
    setpoints: SetpointsSection = Field(default_factory=SetpointsSection)
    fallback: FallbackSettings = Field(default_factory=FallbackSettings)
    origin: OriginSection | None = Field(default=None, description="Local NED origin `{lat_deg, "
                                         "lon_deg, alt_m}`. `null`: the autopilot's "
                                         "HOME_POSITION, else its first position. It never "
                                         "changes during a run.")
    logging: LoggingSection = Field(default_factory=LoggingSection)
    target: TargetSection = Field(default_factory=TargetSection)

    @field_validator("target")
    @classmethod
    def _beacon_not_vehicle(cls, v: TargetSection, info: ValidationInfo) -> TargetSection:
        mav = info.data.get("mavlink")
        if v.beacon and mav is not None and v.beacon_system_id == mav.system_id:
            raise ValueError("beacon_system_id is the vehicle's mavlink.system_id")
        return v

    def guidance_config(self) -> GuidanceConfig:
        """The :class:`GuidanceConfig` the decision step of the service (and of an
        equivalent campaign) runs with."""
        return GuidanceConfig.from_settings(self.guidance, self.vehicle, self.radar,
                                            self.tracker, self.fallback)


def parse_yaml(text: str, source: str) -> Any:
    """``text`` as YAML; a syntax error is a :class:`ConfigError` naming ``source`` and the line."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"invalid YAML{where}", source=source) from None


def _read_yaml(path: str) -> dict[str, Any]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError(f"cannot read: {reason}", source=path) from None
    data = parse_yaml(text, path)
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
    if err.get("type") in ("extra_forbidden", "unexpected_keyword_argument"):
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


# -- the settings table of docs/field-config.md --------------------------------------

#: The generated part of docs/field-config.md lies between these lines.
DOC_BEGIN = "<!-- settings: generated by `python -m companion.config --markdown`; do not edit -->"
DOC_END = "<!-- end of generated settings -->"


def _fields(cls: type) -> dict[str, FieldInfo]:
    return dict(getattr(cls, "__pydantic_fields__", None) or getattr(cls, "model_fields", {}))


def _section_type(info: FieldInfo) -> type | None:
    """The settings class a field holds (also through ``X | None``), or None for a leaf."""
    for t in (info.annotation, *get_args(info.annotation)):
        if isinstance(t, type) and (dataclasses.is_dataclass(t) or issubclass(t, BaseModel)):
            return t
    return None


def _default(info: FieldInfo, required: str) -> str:
    if info.default is PydanticUndefined and info.default_factory is None:
        return required
    value = info.get_default(call_default_factory=True)
    return f"`{value}`" if isinstance(value, str) else f"`{json.dumps(value)}`"


def _rows(cls: type, prefix: str, required: str = "") -> Iterator[str]:
    for name, info in _fields(cls).items():
        key = f"{prefix}.{name}"
        sub = _section_type(info)
        if sub is None:
            yield f"| `{key}` | {_default(info, required)} | {info.description or ''} |"
            continue
        if info.default is None:  # an optional section: null, or all of its keys
            yield f"| `{key}` | `null` | {info.description or ''} |"
            yield from _rows(sub, key, f"(required if `{key}` given)")
        else:
            yield from _rows(sub, key, required)


def settings_keys(cls: type = FieldConfig, prefix: str = "") -> set[str]:
    """Every dotted key of the configuration (sections and leaves)."""
    out: set[str] = set()
    for name, info in _fields(cls).items():
        key = f"{prefix}{name}"
        out.add(key)
        sub = _section_type(info)
        if sub is not None:
            out |= settings_keys(sub, key + ".")
    return out


def settings_markdown() -> str:
    """The settings tables of ``docs/field-config.md``: per section its purpose and every
    key with its default and meaning, from the settings classes themselves."""
    out = [DOC_BEGIN]
    for name, info in FieldConfig.model_fields.items():
        sub = _section_type(info)
        assert sub is not None
        out += ["", f"### `{name}`"]
        doc = (sub.__doc__ or "").strip().split("\n\n")[0]
        if doc:
            out.append(" ".join(doc.split()))
        out += ["", "| key | default | meaning |", "|---|---|---|"]
        if info.default is None:
            out.append(f"| `{name}` | `null` | {info.description or ''} |")
            out += _rows(sub, name, f"(required if `{name}` given)")
        else:
            out += _rows(sub, name)
    out += ["", DOC_END]
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m companion.config",
                                 description="Print the field config's settings tables.")
    ap.add_argument("--markdown", action="store_true",
                    help="the settings section of docs/field-config.md (the default)")
    ap.parse_args(argv)
    sys.stdout.write(settings_markdown())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
