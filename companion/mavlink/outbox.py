"""What the companion sends: its messages built from model values, and the held bank.

ArduPlane drops a forced roll 3 s after the last SET_ATTITUDE_TARGET
(``ModeGuided::update``), so the bank of a decision is re-sent between decisions
(:class:`BankHold`), and a GUIDED_CHANGE_SPEED that got no COMMAND_ACK goes again with
some of those re-sends (the MAVLink command protocol's retry; the command is idempotent).

Where airspeeds go as DO_CHANGE_SPEED (ArduPlane before GUIDED_CHANGE_SPEED), each one
makes ArduPlane announce "Set airspeed" in a STATUSTEXT (``Plane::do_change_speed()``)
and keep that airspeed until the next; so one goes only when the airspeed moved more
than :data:`SPEED_QUANTUM_MPS` from the last sent, or after :meth:`Outbox.forget_speed`
(a reconnect, a hand-over). The time each command was last sent is kept
(:meth:`Outbox.sent_within`): ArduPlane 4.1 broadcasts its COMMAND_ACKs (target 0/0),
and one is ours only if we sent that command within :data:`ACK_TIMEOUT_S`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from companion.errors import LinkError
from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.messages import (
    attitude_target_fields,
    change_speed_params,
    f32,
    follow_target_fields,
)
from companion.mavlink.transports.base import Link
from companion.types import TargetEstimate

log = logging.getLogger(__name__)

__all__ = ["ACK_TIMEOUT_S", "SPEED_QUANTUM_MPS", "SPEED_RETRIES", "SPEED_RETRY_EVERY",
           "BankHold", "Outbox", "reposition_params"]

#: MAV_CMD_GUIDED_CHANGE_SPEED not acknowledged is sent again with every
#: SPEED_RETRY_EVERY-th re-send of the bank setpoint, at most SPEED_RETRIES times.
SPEED_RETRY_EVERY = 2
SPEED_RETRIES = 3
STATUSTEXT_LEN = 50
#: A DO_CHANGE_SPEED goes only when the airspeed moved more than this (m/s) from the last
#: one sent: half a metre a second, below the airspeed error TECS flies with in light
#: gusts, and well above the float noise of a setpoint held steady.
SPEED_QUANTUM_MPS = 0.5
#: A broadcast COMMAND_ACK answers our command only if we sent that command within this
#: long (s, wall clock): about the MAVLink command protocol's usual retry timeout.
ACK_TIMEOUT_S = 1.5


def reposition_params(north: float, east: float, alt_amsl_m: float, frame: LocalFrame,
                      radius_m: float) -> tuple[float, ...]:
    """COMMAND_INT params ``[p1..p4, x, y, z]`` of MAV_CMD_DO_REPOSITION (frame
    GLOBAL_INT): ground speed unchanged (-1), no mode change (flags 0; ArduPlane then
    accepts it only in GUIDED), loiter ``radius_m`` clockwise, the point in degE7 and
    its altitude AMSL (``handle_command_int_do_reposition()``)."""
    lat, lon, _ = frame.to_geodetic(north, east)
    return (-1.0, 0.0, float(radius_m), 0.0, round(lat * 1e7), round(lon * 1e7),
            float(alt_amsl_m))


class Outbox:
    """Builds the companion's messages and sends them; a send failure never raises."""

    def __init__(self, link: Link, target: Callable[[], tuple[int, int]], *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._link = link
        self._target = target
        self._clock = clock
        self.failures = 0
        #: The autopilot answered GUIDED_CHANGE_SPEED UNSUPPORTED (an ArduPlane built
        #: without AP_PLANE_OFFBOARD_GUIDED_SLEW_ENABLED): speeds go as DO_CHANGE_SPEED.
        self.speed_by_do_change = False
        self._speed_sent: float | None = None  # the last DO_CHANGE_SPEED's airspeed
        self._command_at: dict[int, float] = {}  # command id -> when last sent
        self.speeds_held = 0  # DO_CHANGE_SPEEDs not sent: the airspeed had not moved

    def send(self, name: str, /, **fields: Any) -> bool:
        try:
            self._link.send(name, **fields)
        except LinkError as exc:
            self.failures += 1
            log.debug("could not send %s: %s", name, exc)
            return False
        return True

    def to_autopilot(self, name: str, /, **fields: Any) -> bool:
        sysid, comp = self._target()
        return self.send(name, target_system=sysid, target_component=comp, **fields)

    def heartbeat(self, active: bool) -> None:
        self.send("HEARTBEAT", type=mc.MAV_TYPE_ONBOARD_CONTROLLER,
                  autopilot=mc.MAV_AUTOPILOT_INVALID, base_mode=0, custom_mode=0,
                  system_status=mc.MAV_STATE_ACTIVE if active else mc.MAV_STATE_STANDBY,
                  mavlink_version=3)

    def statustext(self, text: str, severity: int = mc.MAV_SEVERITY_INFO) -> None:
        log.info("STATUSTEXT %s", text)
        self.send("STATUSTEXT", severity=severity, text=text[:STATUSTEXT_LEN], id=0,
                  chunk_seq=0)

    def _command(self, name: str, command: int, **fields: Any) -> bool:
        self._command_at[command] = self._clock()
        return self.to_autopilot(name, command=command, **fields)

    def sent_within(self, command: int, seconds: float = ACK_TIMEOUT_S) -> bool:
        """Whether ``command`` went out in the last ``seconds`` (an ACK may be its)."""
        at = self._command_at.get(command)
        return at is not None and self._clock() - at <= seconds

    def command_long(self, command: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self._command("COMMAND_LONG", command, confirmation=0,
                      param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                      param5=p[4], param6=p[5], param7=p[6])

    def forget_speed(self) -> None:
        """The autopilot's airspeed may not be ours any more (a reconnect, a hand-over):
        the next speed command goes whatever it is."""
        self._speed_sent = None

    def change_speed(self, airspeed: float, rate: float, *, force: bool = False) -> bool:
        """MAV_CMD_GUIDED_CHANGE_SPEED: airspeed (ArduPlane denies groundspeed), ramp |a|;
        True when a command went out.

        Where it is unsupported, MAV_CMD_DO_CHANGE_SPEED (airspeed type, throttle
        unchanged): ``Plane::do_change_speed()`` takes the new airspeed at once, with no
        ramp of ours (TECS then limits the rate), and announces it; so it goes only on a
        change of more than :data:`SPEED_QUANTUM_MPS` (or ``force``: a retry)."""
        if self.speed_by_do_change:
            last = self._speed_sent
            if not force and last is not None and abs(airspeed - last) <= SPEED_QUANTUM_MPS:
                self.speeds_held += 1
                return False
            self._speed_sent = airspeed
            self.command_long(mc.MAV_CMD_DO_CHANGE_SPEED, 0.0, f32(airspeed), -1.0)
            return True
        p1, p2, p3 = change_speed_params(airspeed, rate)
        self._command("COMMAND_INT", mc.MAV_CMD_GUIDED_CHANGE_SPEED, frame=mc.MAV_FRAME_GLOBAL,
                      current=0, autocontinue=0,
                      param1=p1, param2=p2, param3=p3, param4=0.0, x=0, y=0, z=0.0)
        return True

    def reposition(self, params: tuple[float, ...]) -> None:
        """MAV_CMD_DO_REPOSITION with :func:`reposition_params`'s params."""
        p1, p2, p3, p4, x, y, z = params
        self._command_at[mc.MAV_CMD_DO_REPOSITION] = self._clock()
        self.to_autopilot("COMMAND_INT", frame=mc.MAV_FRAME_GLOBAL_INT,
                          command=mc.MAV_CMD_DO_REPOSITION, current=0, autocontinue=0,
                          param1=p1, param2=p2, param3=p3, param4=p4, x=int(x), y=int(y),
                          z=float(z))

    def attitude(self, fields: dict[str, Any]) -> None:
        self.to_autopilot("SET_ATTITUDE_TARGET", **fields)

    def named_float(self, name: str, value: float, time_boot_ms: int) -> None:
        v = float(value)
        self.send("NAMED_VALUE_FLOAT", time_boot_ms=time_boot_ms, name=name,
                  value=v if math.isfinite(v) else 0.0)

    def follow_target(self, estimate: TargetEstimate, frame: LocalFrame,
                      time_boot_ms: int) -> None:
        self.send("FOLLOW_TARGET",
                  **follow_target_fields(estimate, frame, time_boot_ms, frame.alt_m))


@dataclass(slots=True)
class BankHold:
    """The last bank setpoint sent, re-sent between decisions until replaced or too old."""

    fields: dict[str, Any]
    decided_at: float  # monotonic s
    sent_at: float
    speed: tuple[float, float] | None = None  # (airspeed, ramp) of the decision's command
    speed_acks: int = 0  # speed COMMAND_ACKs received when the command was sent
    speed_retries: int = 0
    resends: int = 0

    @classmethod
    def of(cls, bank: float, stamp_ms: int, now: float,
           speed: tuple[float, float] | None, speed_acks: int) -> BankHold:
        return cls(attitude_target_fields(bank, stamp_ms), now, now, speed, speed_acks)

    def speed_retry_due(self, speed_acks: int) -> bool:
        """Whether this re-send should carry the unacknowledged speed command again."""
        return (self.speed is not None and speed_acks == self.speed_acks
                and self.resends % SPEED_RETRY_EVERY == 0
                and self.speed_retries < SPEED_RETRIES)
