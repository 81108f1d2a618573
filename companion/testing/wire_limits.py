"""Judge what went out on the wire against the limits the autopilot reported.

The decision record holds the control after the clamp, so an oracle reading it cannot
see a command that left the companion out of range. These checks read the frames
themselves: the roll of the SET_ATTITUDE_TARGET quaternion and the airspeed (param2)
of the COMMAND_INT MAV_CMD_GUIDED_CHANGE_SPEED, against the ArduPlane parameters the
vehicle reported (PARAM_VALUE): ``ROLL_LIMIT_DEG``, ``AIRSPEED_MIN``, ``AIRSPEED_MAX``
and, with ``STALL_PREVENTION``, the load-factor bank cap. The bounds are worked out
here from the parameters, not with the companion's own code
(:mod:`companion.mavlink.autopilot_limits`), so a bug there shows.

Used by the fuzz harness (:class:`~companion.testing.harness.CommandChecker`) and by
``benchmarks/fault_matrix.py`` on the proxy's capture.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from companion.mavlink import constants as mc
from companion.mavlink.messages import quaternion_bank

__all__ = ["PARAMS", "SOAK_PARAMS", "AutopilotReport", "judge_attitude", "judge_commands",
           "judge_speed"]

#: The parameters the judgement needs.
PARAMS = ("ROLL_LIMIT_DEG", "AIRSPEED_MIN", "AIRSPEED_MAX", "STALL_PREVENTION")
#: What the fuzz soak's vehicle reports: tighter than the field config's limits
#: (bank 35 deg, 12..30 m/s), so a companion ignoring the autopilot is caught.
SOAK_PARAMS: dict[str, float] = {"ROLL_LIMIT_DEG": 30.0, "AIRSPEED_MIN": 14.0,
                                 "AIRSPEED_MAX": 26.0, "STALL_PREVENTION": 0.0,
                                 "Q_ENABLE": 0.0}
#: float32 rounding of a value sent on the wire.
F32_SLACK = 1e-4
STALL_MIN_BANK_DEG = 25.0


@dataclass(frozen=True)
class AutopilotReport:
    """The limits an ArduPlane reported, as it enforces them."""

    roll_limit_deg: float
    airspeed_min: float
    airspeed_max: float
    stall_prevention: bool

    @classmethod
    def of(cls, params: Mapping[str, float]) -> AutopilotReport | None:
        """From PARAM_VALUEs by name; None until all of :data:`PARAMS` are known."""
        if not all(name in params for name in PARAMS):
            return None
        return cls(float(params["ROLL_LIMIT_DEG"]), float(params["AIRSPEED_MIN"]),
                   float(params["AIRSPEED_MAX"]), bool(params["STALL_PREVENTION"]))

    def stall_bank_deg(self, airspeed: float) -> float:
        """ArduPlane's bank limit at ``airspeed`` with STALL_PREVENTION (deg).

        ``Plane::update_load_factor()`` (ArduPlane/Attitude.cpp): the load factor
        ``airspeed / max(AIRSPEED_MIN, 1)`` allows the bank whose ``1/cos`` equals its
        square, never less than 25 deg; at or below AIRSPEED_MIN, 25 deg.
        """
        max_load = airspeed / max(self.airspeed_min, 1.0)
        if max_load <= 1.0:
            return STALL_MIN_BANK_DEG
        return max(math.degrees(math.acos(1.0 / (max_load * max_load))), STALL_MIN_BANK_DEG)

    def bank_cap_deg(self, slowest_airspeed: float) -> float:
        """The largest |bank| the companion may command (deg): ROLL_LIMIT_DEG and, with
        stall prevention, the load-factor cap at the slowest airspeed it may fly (it
        commands a bank before the speed it goes with is reached)."""
        cap = self.roll_limit_deg
        if self.stall_prevention:
            cap = min(cap, self.stall_bank_deg(max(slowest_airspeed, self.airspeed_min)))
        return cap


def judge_attitude(fields: Mapping[str, Any], report: AutopilotReport,
                   slowest_airspeed: float) -> str:
    """Why a SET_ATTITUDE_TARGET breaks the reported limits ("" if it does not)."""
    q = [float(v) for v in fields["q"]]
    if not all(math.isfinite(v) for v in q):
        return f"non-finite q {q}"
    bank = math.degrees(quaternion_bank(q))
    cap = report.bank_cap_deg(slowest_airspeed)
    if abs(bank) > cap + 1e-4:
        return f"bank {bank:.3f} deg beyond the autopilot's {cap:.3f} deg"
    return ""


def judge_speed(fields: Mapping[str, Any], report: AutopilotReport) -> str:
    """Why a COMMAND_INT GUIDED_CHANGE_SPEED breaks the reported limits ("" if not):
    ArduPlane refuses an airspeed outside AIRSPEED_MIN..AIRSPEED_MAX."""
    kind, airspeed = float(fields["param1"]), float(fields["param2"])
    if kind != mc.SPEED_TYPE_AIRSPEED:
        return f"speed type {kind}, not airspeed"
    if not (math.isfinite(airspeed) and report.airspeed_min - F32_SLACK <= airspeed
            <= report.airspeed_max + F32_SLACK):
        return (f"airspeed {airspeed} outside the autopilot's "
                f"{report.airspeed_min:g}..{report.airspeed_max:g}")
    return ""


def judge_commands(sent: Iterable[tuple[float, Any]], report: AutopilotReport,
                   slowest_airspeed: float) -> list[str]:
    """Every SET_ATTITUDE_TARGET and GUIDED_CHANGE_SPEED of a capture ``(t, message)``
    judged; the violations, each with its time."""
    out = []
    for t, msg in sent:
        if msg.name == "SET_ATTITUDE_TARGET":
            why = judge_attitude(msg.fields, report, slowest_airspeed)
        elif msg.name == "COMMAND_INT" and int(msg["command"]) == mc.MAV_CMD_GUIDED_CHANGE_SPEED:
            why = judge_speed(msg.fields, report)
        else:
            continue
        if why:
            out.append(f"t={t:.2f}: {why}")
    return out
