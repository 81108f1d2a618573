"""The companion's parameters (``GUID_*``): names, their field-config keys, validation and
persistence. Pure: no MAVLink (that is :mod:`companion.mavlink.params`), no asyncio.

Each parameter is a field-config setting under a ground-station name, and is
validated exactly as the field config is: a new value is put into the current
configuration and the whole :class:`~companion.config.FieldConfig` validated again,
so the bounds live only in the settings' own declarations. ``GUID_ENABLE`` is the
one parameter that is no config setting (:class:`RuntimeParams`): 0 stands the
companion down at once.

Values cross the wire as numbers (``float``): an integer or a boolean is a whole
number, a policy its index in :data:`companion.guidance.POLICIES` (0 none,
1 penalty, 2 hierarchical, 3 constrained). Values set are saved to the parameter file
(:func:`params_path`: beside the field config, else in the log directory) and applied
again at the next start.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError

from companion.config import FieldConfig
from companion.errors import ConfigError
from companion.guidance import POLICIES
from companion.types import section

log = logging.getLogger(__name__)

__all__ = ["DISABLED_REASON", "PARAMS", "ParamChange", "ParamDef", "ParamTable",
           "RuntimeParams", "SetResult", "params_path"]

#: The authority reason while GUID_ENABLE = 0 (announced with mode IDLE).
DISABLED_REASON = "GUID_ENABLE=0"
PARAMS_SUFFIX = ".params.yaml"
PARAMS_FILE = "params.yaml"


@section
class RuntimeParams:
    """Settings that exist only as parameters (set from the ground station)."""

    enable: bool = Field(default=True, description="0: stand down now (command nothing, "
                         "release the bank hold; estimating and reporting go on); 1: guide "
                         "while the autopilot is armed in GUIDED.")


@dataclass(frozen=True, slots=True)
class ParamDef:
    """A parameter: its name and the dotted key of the setting it is (``runtime.enable``
    for :class:`RuntimeParams`)."""

    name: str
    key: str


#: Every parameter, in PARAM_REQUEST_LIST order (the index is the position here among
#: the ones the configuration has).
PARAMS: tuple[ParamDef, ...] = (
    ParamDef("GUID_ENABLE", "runtime.enable"),
    ParamDef("GUID_POLICY", "guidance.policy"),
    ParamDef("GUID_HORIZON", "guidance.horizon"),
    ParamDef("GUID_MARGIN", "guidance.margin_m"),
    ParamDef("GUID_HYST", "guidance.hierarchical.hysteresis_s"),
    ParamDef("GUID_SENS_RNG", "guidance.sensor_range_m"),
    ParamDef("GUID_PEN_ALPHA", "guidance.penalty.alpha"),
)


@dataclass(frozen=True, slots=True)
class SetResult:
    """What a set did: accepted or not, the value now in force, and why not."""

    ok: bool
    value: float
    reason: str = ""


@dataclass(frozen=True, slots=True)
class ParamChange:
    """Accepted changes not yet applied: the configuration now, and one note per change."""

    config: FieldConfig
    notes: tuple[str, ...]


def params_path(config_file: str | os.PathLike[str] | None, log_dir: str | os.PathLike[str]
                ) -> Path:
    """Where parameters persist: ``<config stem>.params.yaml`` beside the field config
    (``field.yaml`` -> ``field.params.yaml``), else ``<log dir>/params.yaml``."""
    if config_file is not None:
        p = Path(config_file)
        return p.with_name(p.stem + PARAMS_SUFFIX)
    return Path(log_dir) / PARAMS_FILE


def _lookup(data: Mapping[str, Any], key: str) -> tuple[bool, Any]:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


def _put(data: dict[str, Any], key: str, value: Any) -> None:
    *parents, leaf = key.split(".")
    node = data
    for part in parents:
        node = node[part]
    node[leaf] = value


class ParamTable:
    """The parameters over one :class:`FieldConfig` (see the module docstring).

    A parameter whose setting the configuration does not have is left out, so the
    table follows the settings that exist.
    """

    def __init__(self, config: FieldConfig, path: Path | None = None) -> None:
        self.config = config
        self.runtime = RuntimeParams()
        self.path = path
        data = self._data()
        self.defs = tuple(d for d in PARAMS if _lookup(data, d.key)[0])
        self._by_name = {d.name: d for d in self.defs}
        self._saved: dict[str, float] = {}
        self._notes: list[str] = []

    @classmethod
    def open(cls, config: FieldConfig, path: Path | None) -> ParamTable:
        """The table with the values saved in ``path`` applied (ConfigError naming the
        file and parameter when one is unknown or refused)."""
        table = cls(config, path)
        if path is None or not path.exists():
            return table
        source = os.fspath(path)
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read saved parameters: {exc}", source=source) from None
        if data is None:
            return table
        if not isinstance(data, dict):
            raise ConfigError("must map parameter names to numbers", source=source)
        for name, value in data.items():
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError("must be a number", source=source, key=str(name))
            if str(name) not in table._by_name:
                raise ConfigError("unknown parameter", source=source, key=str(name))
            result = table.set(str(name), float(value), save=False)
            if not result.ok:
                raise ConfigError(result.reason, source=source, key=str(name))
        table._notes.clear()  # the start-up configuration, not a change
        if table._saved:
            log.info("parameters from %s: %s", source, table._saved)
        return table

    # -- reading ------------------------------------------------------------------

    def _data(self) -> dict[str, Any]:
        return {**self.config.model_dump(), "runtime": {"enable": self.runtime.enable}}

    @property
    def enabled(self) -> bool:
        return self.runtime.enable

    def names(self) -> list[str]:
        return [d.name for d in self.defs]

    def index(self, name: str) -> int | None:
        d = self._by_name.get(name)
        return None if d is None else self.defs.index(d)

    def is_integer(self, name: str) -> bool:
        """Whether ``name`` takes whole numbers (a bool, an int, a choice)."""
        return not isinstance(self._setting(self._by_name[name].key), float)

    def _setting(self, key: str) -> Any:
        return _lookup(self._data(), key)[1]

    def value(self, name: str) -> float:
        """The wire value of ``name`` (KeyError if unknown)."""
        d = self._by_name[name]
        v = self._setting(d.key)
        if d.key == "guidance.policy":
            return float(list(POLICIES).index(v))
        return float(v)

    # -- setting ------------------------------------------------------------------

    def _config_value(self, d: ParamDef, value: float) -> Any:
        """The setting's value for wire value ``value`` (ValueError: not one)."""
        if not math.isfinite(value):
            raise ValueError("not a finite number")
        current = self._setting(d.key)
        if isinstance(current, float):
            return float(f"{value:.7g}")  # the float32 the wire carried, as typed
        if value != round(value):
            raise ValueError("not a whole number")
        n = round(value)
        if isinstance(current, bool):
            if n not in (0, 1):
                raise ValueError("must be 0 or 1")
            return bool(n)
        if isinstance(current, str):
            if d.key != "guidance.policy":
                raise ValueError("not settable as a number")
            names = list(POLICIES)
            if not 0 <= n < len(names):
                raise ValueError(f"must be 0..{len(names) - 1} ("
                                 + ", ".join(f"{i} {p}" for i, p in enumerate(names)) + ")")
            return names[n]
        return n

    def set(self, name: str, value: float, *, save: bool = True) -> SetResult:
        """Validate and apply ``name = value``; refused: the old value stays."""
        d = self._by_name.get(name)
        if d is None:
            return SetResult(False, math.nan, "unknown parameter")
        old = self.value(name)
        try:
            new = self._config_value(d, value)
            section_name, _, rest = d.key.partition(".")
            if section_name == "runtime":
                runtime = RuntimeParams(**{rest: new})
                config = self.config
            else:
                data = self.config.model_dump()
                _put(data, d.key, new)
                config = FieldConfig.model_validate(data)
                runtime = self.runtime
        except ValidationError as exc:
            return SetResult(False, old, _short(str(exc.errors()[0].get("msg", "invalid"))))
        except (ValueError, TypeError) as exc:
            return SetResult(False, old, str(exc))
        self.config, self.runtime = config, runtime
        now = self.value(name)
        if now != old:
            self._notes.append(f"{name}={now:g} ({d.key} = {new})")
        self._saved[name] = now
        if save:
            self.save()
        return SetResult(True, now)

    def take_change(self) -> ParamChange | None:
        """The changes accepted since the last call (None: none)."""
        if not self._notes:
            return None
        notes, self._notes = tuple(self._notes), []
        return ParamChange(self.config, notes)

    def save(self) -> bool:
        """Write the values set so far to :attr:`path` (atomically); False if it cannot."""
        if self.path is None:
            return False
        text = ("# companion parameters set from the ground station (GUID_*); applied at "
                "start\n" + yaml.safe_dump({k: _plain(v) for k, v in self._saved.items()},
                                           sort_keys=False))
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:
            log.warning("cannot save parameters to %s (%s): they hold until the companion "
                        "stops", self.path, exc)
            return False
        return True


_SHORTER = (("Value error, ", ""), ("Input should be ", "must be "),
            ("greater than or equal to", ">="), ("less than or equal to", "<="),
            ("greater than", ">"), ("less than", "<"))


def _short(msg: str) -> str:
    """A validation message short enough for a STATUSTEXT ("must be <= 50")."""
    for a, b in _SHORTER:
        msg = msg.replace(a, b)
    return msg


def _plain(v: float) -> float | int:
    return int(v) if v == round(v) and abs(v) < 2**31 else v

