"""The parameter protocol for the companion's ``GUID_*`` parameters (component 191).

PARAM_REQUEST_LIST sends every PARAM_VALUE; PARAM_REQUEST_READ one, by index or by
name (an unknown one gets no answer, as ArduPilot); PARAM_SET validates through
:class:`~companion.params.ParamTable` and answers PARAM_VALUE with the value in force:
the new one, or the old one when refused (with a STATUSTEXT saying why). Values are
encoded as ArduPilot does (``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``): the
number itself as a float, type INT32 for whole-number parameters, REAL32 otherwise;
a PARAM_SET's value is read the same way whatever type it names.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any, Protocol

from companion.config import FieldConfig
from companion.mavlink import constants as mc
from companion.params import DISABLED_REASON, ParamTable, SetResult

log = logging.getLogger(__name__)

__all__ = ["PARAM_MESSAGES", "ParamServer", "ParamTable", "param_id", "param_value_fields"]

#: The messages a ground station sends to the parameter protocol.
PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})
PARAM_ID_LEN = 16



class Sender(Protocol):
    """What the server sends with (the vehicle's :class:`~companion.mavlink.outbox.Outbox`)."""

    def send(self, name: str, /, **fields: Any) -> bool: ...

    def statustext(self, text: str, severity: int = ...) -> None: ...


def param_id(fields: Mapping[str, Any]) -> str:
    """The name in a message's ``param_id`` (char[16], NUL padded)."""
    raw = fields.get("param_id", "")
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0].strip()[:PARAM_ID_LEN]


def param_value_fields(table: ParamTable, name: str) -> dict[str, Any]:
    """PARAM_VALUE of ``name``: its value in force, its type, count and index."""
    index = table.index(name)
    assert index is not None, name
    ptype = mc.MAV_PARAM_TYPE_INT32 if table.is_integer(name) else mc.MAV_PARAM_TYPE_REAL32
    return {"param_id": name, "param_value": table.value(name), "param_type": ptype,
            "param_count": len(table.defs), "param_index": index}


class ParamServer:
    """Answers the parameter protocol of one table, addressed to ``component_id``."""

    def __init__(self, table: ParamTable, out: Sender, component_id: int) -> None:
        self.table = table
        self._out = out
        self.component_id = component_id
        self.sets = 0
        self.refused = 0
        self.malformed = 0

    @classmethod
    def over(cls, config: FieldConfig, out: Sender, table: ParamTable | None = None
             ) -> ParamServer:
        """The server of ``table`` (default: one over ``config``, not persisted)."""
        return cls(table if table is not None else ParamTable(config), out,
                   config.mavlink.component_id)

    @property
    def stand_down(self) -> str:
        """Why the parameters forbid commanding ("GUID_ENABLE=0"), or "" if they allow it."""
        return "" if self.table.enabled else DISABLED_REASON

    def handle(self, msg: Any, vehicle_id: int | None) -> bool:
        """Answer a PARAM_* message if it is addressed to us (a ground station's, from any
        system); True when it just stood the companion down. Never raises."""
        try:
            sysid = int(msg.get("target_system", 0) or 0)
            comp = int(msg.get("target_component", 0) or 0)
            if sysid not in (0, vehicle_id) or comp not in (0, self.component_id):
                return False  # another component's parameters (the autopilot's)
            if msg.name == "PARAM_REQUEST_LIST":
                self.on_request_list(msg)
            elif msg.name == "PARAM_REQUEST_READ":
                self.on_request_read(msg)
            elif msg.name == "PARAM_SET":
                was = self.table.enabled
                result = self.on_set(msg)
                return result is not None and was and not self.table.enabled
        except (KeyError, TypeError, ValueError, OverflowError):
            self.malformed += 1
        return False

    def _value(self, name: str) -> None:
        self._out.send("PARAM_VALUE", **param_value_fields(self.table, name))

    def on_request_list(self, _msg: Any) -> None:
        for name in self.table.names():
            self._value(name)

    def on_request_read(self, msg: Any) -> None:
        index = int(msg["param_index"])
        names = self.table.names()
        if index >= 0:
            if index < len(names):
                self._value(names[index])
            return
        name = param_id(msg.fields)
        if name in names:
            self._value(name)

    def on_set(self, msg: Any) -> SetResult | None:
        """Set and echo the value in force (None: not our parameter, no answer)."""
        name = param_id(msg.fields)
        if name not in self.table.names():
            return None
        value = float(msg["param_value"])
        result = self.table.set(name, value)
        self.sets += 1
        if result.ok:
            log.info("parameter %s = %g (%s)", name, result.value,
                     "no command from now on" if not self.table.enabled
                     else "applies at the next decision")
        else:
            self.refused += 1
            shown = f"{value:.7g}" if math.isfinite(value) else str(value)
            log.warning("parameter %s = %s refused: %s (stays %g)", name, shown,
                        result.reason, result.value)
            self._out.statustext(f"{name} {shown} refused: {result.reason}",
                                 mc.MAV_SEVERITY_WARNING)
        self._value(name)
        return result
