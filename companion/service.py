"""The asyncio companion service: a MAVLink link wired to the guidance core.

One task set over a :class:`~companion.link.base.Link`:

* **reader** — dispatches messages by name. Only the vehicle's system is listened to
  (others are rejected and counted); bad input is decoded by
  :mod:`companion.telemetry`, whose ``ValueError(reason)`` is counted by reason.
* **decider** — the only task that touches the :class:`GuidanceCore`. It runs one
  decision per period T *on the autopilot's clock*: the GLOBAL_POSITION_INT whose
  ``time_boot_ms`` reaches the next instant k*T triggers it; first every radar
  measurement up to that time is fused (each with the UAV state latest at/before
  its own time), then ``GuidanceCore.decide`` runs in a worker thread so the link
  never stalls, then the setpoints go out. This order is what makes a lockstep
  MAVLink run agree with the in-process campaign of the same seed.
* **resender** — repeats the bank setpoint at >= 5 Hz between decisions (ArduPlane
  drops a forced roll after 3 s), and stops repeating a setpoint that has outlived
  its decision by ``setpoints.max_hold_s`` so ArduPlane's own timeout still protects.
* **heartbeat** (1 Hz) and **watchdog** (autopilot link loss, fence download retries).

Safety rules: controls are clamped to the configured limits before sending; nothing
is commanded unless the autopilot is heard (HEARTBEAT within ``link_timeout_s``),
armed and in GUIDED (mode IDLE otherwise, still estimating and reporting); when the
radar has been silent past ``tracker.lost_after_s`` the estimate no longer steers:
wings level at the current speed (mode IDLE, announced by STATUSTEXT).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
import signal
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from companion.config import FieldConfig
from companion.decision_log import DecisionLog, DecisionRecord
from companion.errors import ConfigError, LinkError
from companion.frames import LocalFrame
from companion.guidance import GuidanceCore
from companion.link import constants as mc
from companion.link.base import Link, Message
from companion.maths.angles import wrap_pi
from companion.maths.models import clamp_control
from companion.telemetry import (
    MAX_BEARING_STD_RAD,
    adsb_zone,
    airspeed_setpoint,
    attitude_target_fields,
    change_speed_params,
    fence_zone,
    follow_target_fields,
    radar_from_fields,
    uav_state_from_global_position,
    wind_vector,
    zone_from_fields,
)
from companion.types import Control, Decision, RadarMeasurement, UAVState, Zone

log = logging.getLogger(__name__)

__all__ = [
    "IDLE",
    "AutopilotWatch",
    "CompanionRun",
    "CompanionService",
    "DecisionCycle",
    "DecisionSink",
    "FenceDownloader",
    "OriginResolver",
    "ServiceStats",
    "StateHistory",
    "VehicleView",
    "ZoneBook",
    "adsb_zone",
    "fence_zone",
    "run_companion",
]

IDLE = "IDLE"
#: Message ids the companion asks the autopilot to stream (WIND is ArduPilot's 168).
STREAM_IDS: Mapping[str, int] = {
    "GLOBAL_POSITION_INT": 33, "ATTITUDE": 30, "VFR_HUD": 74, "WIND": 168,
}
HEARTBEAT_ID = 0
HOME_POSITION_ID = 242
#: Autopilot time going back by more than this is a reboot, not a reordered packet.
CLOCK_RESET_MS = 2000
#: How far (s) a radar measurement may be ahead of the UAV state it is fused with;
#: the state is carried forward in a straight line over the gap.
MAX_STATE_GAP_S = 0.5
#: Past that gap, a measurement between two states at most this far apart (s) is
#: fused with the state interpolated along the turn joining them (a lost position).
MAX_STATE_BRACKET_S = 3.0
#: Positions in a row, each > CLOCK_RESET_MS behind the newest and rising, that
#: confirm a restarted autopilot clock; fewer are late packets, dropped.
CLOCK_RESET_CONFIRM = 3
#: A decision waits for the radar measurement due at its instant (one the radar's
#: cadence says is stamped at or before it) for at most this fraction of T of autopilot
#: time (seen in the positions still arriving), or RADAR_WAIT_WALL_S of wall time.
RADAR_WAIT_FRACTION = 0.2
RADAR_WAIT_WALL_S = 0.25
#: MAV_CMD_GUIDED_CHANGE_SPEED not acknowledged is sent again with every
#: SPEED_RETRY_EVERY-th re-send of the bank setpoint, at most SPEED_RETRIES times (the
#: MAVLink command protocol's retry; the command is idempotent).
SPEED_RETRY_EVERY = 2
SPEED_RETRIES = 3
_MAX_PENDING_RADAR = 1000
OVERRUN_LOG_PERIOD_S = 10.0
_MAX_EARLY = 500  # messages kept while waiting for the autopilot's first heartbeat
_STATUSTEXT_LEN = 50
#: Distinct reject reasons kept by name; further novel ones are counted as "other".
MAX_REJECT_REASONS = 256
#: Link rejections that suggest injection (vs. line noise); warned about periodically.
_SUSPECT_LINK_REJECTS = ("unsigned", "bad_signature", "replay", "foreign_peer")
LINK_REJECT_LOG_PERIOD_S = 10.0
#: Reported zones (NO_FLY_ZONE, ADS-B) kept at once: bounds memory and decision time
#: under a flood of ids; the zone refreshed longest ago makes room for a new one.
MAX_LIVE_ZONES = 256
#: Messages taken only from the autopilot component (HEARTBEAT and GLOBAL_POSITION_INT
#: check it in their handlers); radar, NO_FLY_ZONE and ADS-B come from any component
#: of the vehicle's system but the companion's own.
_AUTOPILOT_ONLY = frozenset({"HOME_POSITION", "WIND", "MISSION_COUNT", "MISSION_ITEM_INT",
                             "COMMAND_ACK"})
#: Messages addressed to a component: ignored (counted) unless addressed to us.
_ADDRESSED = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "COMMAND_ACK"})
#: Commands the companion sends: an ACK of any other is not an answer to us.
_OUR_COMMANDS = frozenset({mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MAV_CMD_REQUEST_MESSAGE,
                           mc.MAV_CMD_GUIDED_CHANGE_SPEED})


class DecisionSink(Protocol):
    """Something told about every decision (the decision log, the status line)."""

    def __call__(self, record: DecisionRecord) -> None: ...


@dataclass(slots=True)
class ServiceStats:
    """Counters of a run: decisions, commands, and rejected input by reason."""

    decisions: int = 0
    decisions_skipped: int = 0  # triggers superseded while a decision was still running
    commands: int = 0  # decisions whose setpoints went to the autopilot
    resends: int = 0
    radar_fused: int = 0
    link_losses: int = 0
    clock_resets: int = 0  # autopilot clock restarts (reboots) handled
    radar_waits_expired: int = 0  # decisions that waited for a due measurement in vain
    speed_retries: int = 0  # speed commands sent again for want of a COMMAND_ACK
    faults: int = 0
    rejected: Counter[str] = field(default_factory=Counter)

    def reject(self, reason: str) -> None:
        if reason not in self.rejected and len(self.rejected) >= MAX_REJECT_REASONS:
            reason = "other"  # a flood of novel reasons must not grow the counter forever
        self.rejected[reason] += 1
        log.debug("rejected input: %s", reason)


# ----------------------------------------------------------------------------------
# Decoders not (yet) in companion.telemetry
# ----------------------------------------------------------------------------------


# ----------------------------------------------------------------------------------
# Small state holders
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class StateSample:
    """A UAV state on the autopilot clock."""

    t_ms: int
    state: UAVState
    altitude_m: float


class StateHistory:
    """The last few seconds of UAV states, to pair each radar measurement with its state."""

    def __init__(self, span_ms: int = 10_000) -> None:
        self._span = span_ms
        self._items: deque[StateSample] = deque()

    def add(self, sample: StateSample) -> None:
        self._items.append(sample)
        while self._items and self._items[0].t_ms < sample.t_ms - self._span:
            self._items.popleft()

    @property
    def latest(self) -> StateSample | None:
        return self._items[-1] if self._items else None

    def at_or_before(self, t_us: int) -> StateSample | None:
        """The latest sample whose time is <= ``t_us`` (microseconds), or None."""
        for s in reversed(self._items):
            if s.t_ms * 1000 <= t_us:
                return s
        return None

    def between(self, t_us: int, max_span_s: float) -> UAVState | None:
        """The state at ``t_us`` on the constant-rate turn joining the samples either
        side of it (at most ``max_span_s`` apart), or None without such a pair."""
        after = None
        for s in reversed(self._items):
            if s.t_ms * 1000 <= t_us:
                if after is None or (after.t_ms - s.t_ms) * 1e-3 > max_span_s:
                    return None
                return _along_turn(s, after, t_us)
            after = s
        return None

    def clear(self) -> None:
        self._items.clear()


class RadarCadence:
    """When the next radar measurement is due, from the stamps seen so far.

    The period is the shortest interval between the last few distinct stamps (a lost
    measurement only lengthens an interval). A measurement is *due* at instant ``t``
    when one to three periods have passed since the newest stamp: the radar is
    running but its report for this instant has not arrived (late on the link, or
    lost). After more misses than that the radar is taken as silent: nothing is due.
    """

    def __init__(self, keep: int = 8, max_missing: int = 3) -> None:
        self._stamps: deque[int] = deque(maxlen=keep)
        self._max_missing = max_missing

    def seen(self, t_us: int) -> None:
        if not self._stamps or t_us > self._stamps[-1]:
            self._stamps.append(t_us)

    def clear(self) -> None:
        self._stamps.clear()

    @property
    def newest(self) -> int | None:
        return self._stamps[-1] if self._stamps else None

    def due(self, t_us: int) -> int | None:
        """The stamp expected at or before ``t_us`` and not seen yet, or None."""
        s = self._stamps
        if len(s) < 3:
            return None
        period = min(b - a for a, b in itertools.pairwise(s))
        if period <= 0:
            return None
        tol = period // 10
        n = (t_us - s[-1] + tol) // period
        if not 1 <= n <= self._max_missing:
            return None
        return s[-1] + n * period - tol


class ZoneBook:
    """Zones in view by source and id: reported ones expire, fence circles stay."""

    def __init__(self, timeout_s: float) -> None:
        self._timeout = timeout_s
        self._live: dict[tuple[str, int], tuple[Zone, float]] = {}
        self._static: tuple[Zone, ...] = ()

    def put(self, source: str, key: int, zone: Zone, seen: float) -> bool:
        """Keep ``zone``; False when the book was full (``MAX_LIVE_ZONES``, a flood of
        ids) and the zone refreshed longest ago made room for it."""
        known = self._live.pop((source, key), None) is not None  # re-inserted: newest last
        room = known or len(self._live) < MAX_LIVE_ZONES
        if not room:
            del self._live[next(iter(self._live))]  # dict order = refresh order
        self._live[(source, key)] = (zone, seen)
        return room

    def drop(self, source: str, key: int) -> None:
        self._live.pop((source, key), None)

    def set_static(self, zones: Iterable[Zone]) -> None:
        self._static = tuple(zones)

    def clear_live(self) -> None:
        self._live.clear()

    def in_view(self, now: float) -> tuple[Zone, ...]:
        """Zones to avoid at autopilot time ``now`` (expired ones are forgotten)."""
        for k in [k for k, (_, seen) in self._live.items() if now - seen > self._timeout]:
            log.info("zone %s %d expired", *k)
            del self._live[k]
        live = [self._live[k][0] for k in sorted(self._live)]
        return (*live, *self._static)


class AutopilotWatch:
    """Autopilot presence and state from its HEARTBEAT: armed, GUIDED, link up/lost."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.up = False
        self.ever_seen = False
        self.armed = False
        self.custom_mode = -1
        self._last = -math.inf

    @property
    def guided_armed(self) -> bool:
        return self.armed and self.custom_mode == mc.PLANE_MODE_GUIDED

    @property
    def may_command(self) -> bool:
        return self.up and self.guided_armed

    def why_not(self) -> str:
        """Why commanding is off (for the IDLE announcement)."""
        if not self.up:
            return "autopilot link lost" if self.ever_seen else "no autopilot yet"
        if not self.armed:
            return "not armed"
        name = mc.PLANE_MODE_NAMES.get(self.custom_mode, str(self.custom_mode))
        return f"not GUIDED ({name})"

    def on_heartbeat(self, fields: Mapping[str, Any], now: float) -> bool:
        """Take a HEARTBEAT; True when the link (re)appears with it."""
        self.armed = bool(int(fields["base_mode"]) & mc.MAV_MODE_FLAG_SAFETY_ARMED)
        self.custom_mode = int(fields["custom_mode"])
        self._last = now
        appeared = not self.up
        self.up = True
        self.ever_seen = True
        return appeared

    def check(self, now: float) -> bool:
        """True once when the heartbeat has been missing for longer than the timeout."""
        if self.up and now - self._last > self.timeout_s:
            self.up = False
            return True
        return False


class OriginResolver:
    """The local NED origin: configured, else HOME_POSITION, else the first position.

    Once chosen it never changes during a run (the belief lives in that frame).
    After the link appears, HOME_POSITION is awaited for ``wait_s`` before falling
    back to the first GLOBAL_POSITION_INT.
    """

    def __init__(self, configured: LocalFrame | None, wait_s: float) -> None:
        self.frame = configured
        self._wait = wait_s
        self._since: float | None = None

    def start(self, now: float) -> None:
        if self._since is None:
            self._since = now

    def on_home(self, fields: Mapping[str, Any]) -> bool:
        if self.frame is not None:
            return False
        lat, lon = int(fields["latitude"]) * 1e-7, int(fields["longitude"]) * 1e-7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError("home_bad_position")
        self.frame = LocalFrame(lat, lon, int(fields["altitude"]) * 1e-3)
        log.info("local origin from HOME_POSITION: %.7f %.7f %.1f m", *self._tuple())
        return True

    def on_position(self, fields: Mapping[str, Any], now: float) -> LocalFrame | None:
        if self.frame is None and self._since is not None and now - self._since >= self._wait:
            lat, lon = int(fields["lat"]) * 1e-7, int(fields["lon"]) * 1e-7
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                raise ValueError("position out of range")
            self.frame = LocalFrame(lat, lon, int(fields["alt"]) * 1e-3)
            log.info("local origin from the first position: %.7f %.7f %.1f m", *self._tuple())
        return self.frame

    def _tuple(self) -> tuple[float, float, float]:
        assert self.frame is not None
        return self.frame.lat_deg, self.frame.lon_deg, self.frame.alt_m


class FenceDownloader:
    """Downloads the fence over the mission protocol (mission_type FENCE).

    MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT per item ->
    MISSION_ITEM_INT -> MISSION_ACK. A request unanswered for ``retry_s`` is repeated
    up to ``retries`` times, then the download is abandoned (logged, retried at the
    next link appearance).
    """

    def __init__(self, send: Callable[..., object], *, retry_s: float = 1.0,
                 retries: int = 3) -> None:
        self._send = send
        self._retry_s = retry_s
        self._retries = retries
        self.items: list[Mapping[str, Any]] | None = None  # the last complete download
        self._count = 0
        self._got: list[Mapping[str, Any]] = []
        self._active = False
        self._asked_at = -math.inf
        self._tries = 0

    @property
    def active(self) -> bool:
        return self._active

    def start(self, now: float) -> None:
        self._active = True
        self._count = -1
        self._got = []
        self._tries = 0
        self._ask(now)

    def _ask(self, now: float) -> None:
        self._asked_at = now
        self._tries += 1
        if self._count < 0:
            self._send("MISSION_REQUEST_LIST", mission_type=mc.MAV_MISSION_TYPE_FENCE)
        else:
            self._send("MISSION_REQUEST_INT", seq=len(self._got),
                       mission_type=mc.MAV_MISSION_TYPE_FENCE)

    def on_count(self, fields: Mapping[str, Any], now: float) -> bool:
        """Take MISSION_COUNT; True when the (empty) download completed with it."""
        if not self._active or int(fields.get("mission_type", 0)) != mc.MAV_MISSION_TYPE_FENCE:
            return False
        self._count = int(fields["count"])
        self._tries = 0
        if self._count == 0:
            return self._finish()
        self._ask(now)
        return False

    def on_item(self, fields: Mapping[str, Any], now: float) -> bool:
        """Take MISSION_ITEM_INT; True when the download completed with it."""
        if (not self._active or self._count < 0
                or int(fields.get("mission_type", 0)) != mc.MAV_MISSION_TYPE_FENCE):
            return False
        if int(fields["seq"]) != len(self._got):
            return False  # a duplicate or out-of-order answer; the retry asks again
        self._got.append(dict(fields))
        self._tries = 0
        if len(self._got) == self._count:
            return self._finish()
        self._ask(now)
        return False

    def _finish(self) -> bool:
        self._send("MISSION_ACK", type=mc.MAV_MISSION_ACCEPTED,
                   mission_type=mc.MAV_MISSION_TYPE_FENCE)
        self.items = list(self._got)
        self._active = False
        log.info("fence downloaded: %d items", len(self.items))
        return True

    def tick(self, now: float) -> None:
        """Repeat an unanswered request, or give up after the configured retries."""
        if not self._active or now - self._asked_at < self._retry_s:
            return
        if self._tries > self._retries:
            self._active = False
            log.warning("fence download abandoned (no answer from the autopilot)")
            return
        self._ask(now)


# ----------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------


class Outbox:
    """Builds the companion's messages and sends them; a send failure never raises."""

    def __init__(self, link: Link, target: Callable[[], tuple[int, int]]) -> None:
        self._link = link
        self._target = target
        self.failures = 0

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
        self.send("STATUSTEXT", severity=severity, text=text[:_STATUSTEXT_LEN], id=0,
                  chunk_seq=0)

    def command_long(self, command: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.to_autopilot("COMMAND_LONG", command=command, confirmation=0,
                          param1=p[0], param2=p[1], param3=p[2], param4=p[3],
                          param5=p[4], param6=p[5], param7=p[6])

    def change_speed(self, airspeed: float, rate: float) -> None:
        """MAV_CMD_GUIDED_CHANGE_SPEED: airspeed (ArduPlane denies groundspeed), ramp |a|."""
        p1, p2, p3 = change_speed_params(airspeed, rate)
        self.to_autopilot("COMMAND_INT", frame=mc.MAV_FRAME_GLOBAL,
                          command=mc.MAV_CMD_GUIDED_CHANGE_SPEED, current=0, autocontinue=0,
                          param1=p1, param2=p2, param3=p3, param4=0.0, x=0, y=0, z=0.0)

    def attitude(self, fields: Mapping[str, Any]) -> None:
        self.to_autopilot("SET_ATTITUDE_TARGET", **fields)

    def named_float(self, name: str, value: float, time_boot_ms: int) -> None:
        v = float(value)
        self.send("NAMED_VALUE_FLOAT", time_boot_ms=time_boot_ms, name=name,
                  value=v if math.isfinite(v) else 0.0)


@dataclass(slots=True)
class Setpoint:
    """The last bank setpoint sent, for re-sending between decisions."""

    fields: dict[str, Any]
    decided_at: float  # monotonic s
    sent_at: float
    speed: tuple[float, float] | None = None  # (airspeed, ramp) of the decision's command
    speed_acks: int = 0  # VehicleView.speed_acks when it was sent
    speed_retries: int = 0
    resends: int = 0


class ModeAnnouncer:
    """Announces every mode change (TRACK / AVOID / COAST / IDLE) by STATUSTEXT."""

    def __init__(self, outbox: Outbox) -> None:
        self._outbox = outbox
        self.mode: str | None = None
        self.reason = ""

    def update(self, mode: str, reason: str = "") -> bool:
        if mode == self.mode and reason == self.reason:
            return False
        changed = mode != self.mode
        self.mode, self.reason = mode, reason
        text = f"{mode}: {reason}" if reason else mode
        self._outbox.statustext(text, mc.MAV_SEVERITY_NOTICE if changed else mc.MAV_SEVERITY_INFO)
        return True


def _adopt_system_id(link: Link, system_id: int) -> None:
    """Speak as the vehicle's system id from now on (learned from its HEARTBEAT)."""
    setter = getattr(link, "set_system_id", None)
    if callable(setter):
        setter(system_id)
        return
    link.system_id = system_id
    codec = getattr(link, "codec", None)
    if codec is not None and getattr(codec, "system_id", system_id) != system_id:
        log.warning("this link cannot change its system id; set mavlink.system_id = %d",
                    system_id)


# ----------------------------------------------------------------------------------
# The vehicle as the companion sees it
# ----------------------------------------------------------------------------------


class VehicleView:
    """Everything learned from the vehicle's messages: presence and mode, origin, UAV
    states, zones in view, wind, the fence, and radar measurements awaiting fusion.

    Fed one message at a time by the reader; calls ``on_state`` with every accepted
    UAV state (the service decides which ones trigger a decision) and ``on_link_up``
    when the autopilot (re)appears. Never touches the guidance core.
    """

    def __init__(self, config: FieldConfig, stats: ServiceStats, outbox: Outbox, *,
                 clock: Callable[[], float], on_vehicle: Callable[[int], None],
                 on_link_up: Callable[[bool], None],
                 on_state: Callable[[StateSample], None],
                 on_clock_reset: Callable[[], None]) -> None:
        mav = config.mavlink
        self.config = config
        self.stats = stats
        self.vehicle_id: int | None = mav.system_id
        self.watch = AutopilotWatch(mav.link_timeout_s)
        self.origin = OriginResolver(
            config.origin.frame() if config.origin is not None else None, mav.home_wait_s)
        self.zones = ZoneBook(config.obstacles.zone_timeout_s)
        self.history = StateHistory()
        self.fence = FenceDownloader(outbox.to_autopilot)
        self.wind = (0.0, 0.0)
        self._pending: list[tuple[int, RadarMeasurement]] = []
        self._restart: list[StateSample] = []  # positions that may be a restarted clock
        self.radar_cadence = RadarCadence()
        self.speed_acks = 0  # COMMAND_ACKs of MAV_CMD_GUIDED_CHANGE_SPEED received
        self._news = asyncio.Event()  # set on every radar measurement and position taken
        self._early: deque[Message] = deque()
        self._clock = clock
        self._on_vehicle = on_vehicle
        self._on_link_up = on_link_up
        self._on_state = on_state
        self._on_clock_reset = on_clock_reset
        self._handlers: dict[str, Callable[[Message], None]] = {
            "GLOBAL_POSITION_INT": self._on_position,
            "RADAR_TARGET_MEASUREMENT": self._on_radar,
            "NO_FLY_ZONE": self._on_zone,
            "ADSB_VEHICLE": self._on_adsb,
            "WIND": self._on_wind,
            "HOME_POSITION": self._on_home,
            "MISSION_COUNT": self._on_mission_count,
            "MISSION_ITEM_INT": self._on_mission_item,
            "COMMAND_ACK": self._on_command_ack,
        }

    # -- dispatch -------------------------------------------------------------------

    def dispatch(self, msg: Message) -> None:
        """Take one received message (bad input is counted, never raised).

        Until the autopilot's first HEARTBEAT (its system id, mode and arming) the
        other messages wait in a short buffer and are replayed in order after it, so
        the first decision instant is not lost to a heartbeat that comes a little late.
        """
        if msg.name == "HEARTBEAT":
            self._guarded(self._on_heartbeat, msg)
            return
        handler = self._handlers.get(msg.name)
        if handler is None:
            return
        if not self.watch.ever_seen:
            if len(self._early) >= _MAX_EARLY:
                self._early.popleft()
                self.stats.reject("before_autopilot_overflow")
            self._early.append(msg)
            return
        mav = self.config.mavlink
        if self.vehicle_id is None:
            self.stats.reject("no_vehicle_yet")
        elif msg.src_system != self.vehicle_id:
            self.stats.reject("foreign_system")
        elif msg.src_component == mav.component_id:
            self.stats.reject("own_identity")  # an echo of our own traffic, or a spoof
        elif msg.name in _AUTOPILOT_ONLY and msg.src_component != mav.autopilot_component:
            self.stats.reject(f"{msg.name.lower()}_not_from_autopilot")
        elif msg.name in _ADDRESSED and not self._for_us(msg):
            self.stats.reject("not_for_us")
        else:
            self._guarded(handler, msg)

    def _for_us(self, msg: Message) -> bool:
        """Whether an addressed message targets us (0 = broadcast, as MAVLink routes)."""
        try:
            sysid = int(msg.get("target_system", 0) or 0)
            comp = int(msg.get("target_component", 0) or 0)
        except (TypeError, ValueError):
            return False
        return sysid in (0, self.vehicle_id) and comp in (0, self.config.mavlink.component_id)

    def _guarded(self, handler: Callable[[Message], None], msg: Message) -> None:
        try:
            handler(msg)
        except ValueError as exc:
            self.stats.reject(str(exc).replace(" ", "_") or f"{msg.name.lower()}_bad")
        except (KeyError, TypeError, OverflowError):
            self.stats.reject(f"{msg.name.lower()}_malformed")

    def take_radar(self, t_us: int) -> list[tuple[int, RadarMeasurement]]:
        """Remove and return the pending measurements up to ``t_us``, oldest first."""
        due = sorted((p for p in self._pending if p[0] <= t_us), key=lambda p: p[0])
        self._pending = [p for p in self._pending if p[0] > t_us]
        return due

    async def await_radar(self, t_ms: int, period_ms: int) -> None:
        """Before deciding at ``t_ms``: wait for a radar measurement that is due then
        (:class:`RadarCadence`) but not here yet, for at most RADAR_WAIT_FRACTION of the
        decision period of autopilot time or RADAR_WAIT_WALL_S of wall time. Reordering
        on the link then costs a little latency instead of a measurement per decision."""
        expected = self.radar_cadence.due(t_ms * 1000)
        if expected is None:
            return
        until_ms = t_ms + RADAR_WAIT_FRACTION * period_ms
        loop = asyncio.get_running_loop()
        deadline = loop.time() + RADAR_WAIT_WALL_S
        while (self.radar_cadence.newest or 0) < expected:
            latest = self.history.latest
            left = deadline - loop.time()
            if left <= 0 or (latest is not None and latest.t_ms >= until_ms):
                self.stats.radar_waits_expired += 1
                return
            self._news.clear()
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._news.wait(), left)

    def autopilot_now(self) -> float:
        """The latest autopilot time known (s), from the last accepted UAV state."""
        last = self.history.latest
        return last.t_ms * 1e-3 if last is not None else 0.0

    def _autopilot_component(self) -> int:
        return self.config.mavlink.autopilot_component

    # -- handlers -------------------------------------------------------------------

    def _on_heartbeat(self, msg: Message) -> None:
        not_autopilots = (mc.MAV_TYPE_GCS, mc.MAV_TYPE_ONBOARD_CONTROLLER)
        is_autopilot = (msg.src_component == self._autopilot_component()
                        and int(msg["autopilot"]) != mc.MAV_AUTOPILOT_INVALID
                        and int(msg["type"]) not in not_autopilots)
        if self.vehicle_id is not None and msg.src_system != self.vehicle_id:
            self.stats.reject("foreign_system")
            return
        if msg.src_system == 0:  # the broadcast id: no vehicle sends as system 0
            self.stats.reject("bad_system_id")
            return
        if not is_autopilot:
            return  # another component of the vehicle (a camera, the radar, a relay)
        if self.vehicle_id is None:
            self.vehicle_id = msg.src_system
            log.info("vehicle system id %d learned from its heartbeat", msg.src_system)
            self._on_vehicle(msg.src_system)
        first = not self.watch.ever_seen
        before = (self.watch.armed, self.watch.custom_mode)
        if self.watch.on_heartbeat(msg.fields, self._clock()):
            self._link_up(first)
            while self._early:
                self.dispatch(self._early.popleft())
        elif before != (self.watch.armed, self.watch.custom_mode):
            log.info("autopilot: %s", "armed, GUIDED" if self.watch.guided_armed
                     else self.watch.why_not())

    def _link_up(self, first: bool) -> None:
        now = self._clock()
        if self.origin.frame is None:
            self.origin.start(now)
        if self.config.obstacles.use_fence and not self.fence.active:
            self.fence.start(now)
        self._on_link_up(first)

    def _on_home(self, msg: Message) -> None:
        if self.origin.on_home(msg.fields):
            self._refresh_fence()

    def _on_position(self, msg: Message) -> None:
        if msg.src_component != self._autopilot_component():
            self.stats.reject("position_not_from_autopilot")
            return
        had_frame = self.origin.frame is not None
        frame = self.origin.on_position(msg.fields, self._clock())
        if frame is None:
            self.stats.reject("waiting_for_origin")
            return
        if not had_frame:
            self._refresh_fence()
        _, state, alt = uav_state_from_global_position(msg.fields, frame)
        if not all(math.isfinite(v) for v in (state.north, state.east, state.speed, alt)):
            raise ValueError("position_not_finite")
        t_ms = int(msg["time_boot_ms"])
        last = self.history.latest
        sample = StateSample(t_ms, state, alt)
        if last is None or t_ms > last.t_ms:
            self._restart.clear()  # the clock goes on: what went back were late packets
        elif t_ms >= last.t_ms - CLOCK_RESET_MS:
            self.stats.reject("position_out_of_order")  # a repeat, or reordered
            return
        elif not self._restart_confirmed(sample):
            self.stats.reject("position_clock_back")  # late, or a restart not yet confirmed
            return
        else:
            log.warning("autopilot clock restarted (%d -> %d ms): reboot? track reset",
                        last.t_ms, t_ms)
            restarted, self._restart = self._restart, []
            self.history.clear()
            # Radar already stamped on the new clock is kept; the old clock's is not.
            cut_us = (last.t_ms - CLOCK_RESET_MS) * 1000
            self._pending = [p for p in self._pending if p[0] < cut_us]
            self.radar_cadence.clear()
            for m_us, _ in self._pending:
                self.radar_cadence.seen(m_us)
            self.zones.clear_live()
            self._on_clock_reset()
            for s in restarted[:-1]:
                self.history.add(s)
        self.history.add(sample)
        self._news.set()
        self._on_state(sample)

    def _restart_confirmed(self, sample: StateSample) -> bool:
        """Collect positions far behind the clock; True once CLOCK_RESET_CONFIRM of them
        rise in a row (a restarted clock), each within CLOCK_RESET_MS of the previous.
        One late or duplicated packet never resets the track."""
        seq = self._restart
        if seq and sample.t_ms == seq[-1].t_ms:
            return False
        if seq and not 0 < sample.t_ms - seq[-1].t_ms <= CLOCK_RESET_MS:
            seq.clear()
        seq.append(sample)
        return len(seq) >= CLOCK_RESET_CONFIRM

    def _on_radar(self, msg: Message) -> None:
        meas = radar_from_fields(msg.fields)
        radar = self.config.radar
        if (meas.bearing_std or radar.sigma_phi * meas.range) > MAX_BEARING_STD_RAD:
            raise ValueError("radar_too_uncertain")  # the model's bearing std at this range
        if len(self._pending) >= _MAX_PENDING_RADAR:
            self._pending.pop(0)
            self.stats.reject("radar_overflow")
        self._pending.append((int(msg["time_usec"]), meas))
        self.radar_cadence.seen(int(msg["time_usec"]))
        self._news.set()

    def _on_zone(self, msg: Message) -> None:
        frame = self.origin.frame
        if frame is None:
            self.stats.reject("waiting_for_origin")
            return
        zone, active = zone_from_fields(msg.fields, frame)
        if active:
            if not self.zones.put("nfz", zone.zone_id, zone, self.autopilot_now()):
                self.stats.reject("zone_overflow")
        else:
            self.zones.drop("nfz", zone.zone_id)

    def _on_adsb(self, msg: Message) -> None:
        obs = self.config.obstacles
        frame = self.origin.frame
        if not obs.use_adsb:
            return
        if frame is None:
            self.stats.reject("waiting_for_origin")
            return
        now = self.autopilot_now()
        zone = adsb_zone(msg.fields, frame, now, obs.adsb_protection_radius_m,
                         obs.adsb_danger_radius_m)
        if not self.zones.put("adsb", zone.zone_id, zone, now):
            self.stats.reject("zone_overflow")

    def _on_wind(self, msg: Message) -> None:
        direction, speed = float(msg["direction"]), float(msg["speed"])
        if not (math.isfinite(direction) and math.isfinite(speed) and 0.0 <= speed < 100.0):
            raise ValueError("wind_bad_value")
        self.wind = wind_vector(direction, speed)

    def _on_mission_count(self, msg: Message) -> None:
        if self.fence.on_count(msg.fields, self._clock()):
            self._refresh_fence()

    def _on_mission_item(self, msg: Message) -> None:
        if self.fence.on_item(msg.fields, self._clock()):
            self._refresh_fence()

    def _refresh_fence(self) -> None:
        frame = self.origin.frame
        if frame is None or self.fence.items is None:
            return
        zones: list[Zone] = []
        buffer = self.config.obstacles.fence_danger_buffer_m
        for item in self.fence.items:
            try:
                z = fence_zone(item, frame, buffer)
            except ValueError as exc:
                self.stats.reject(str(exc))
                continue
            except (KeyError, TypeError):
                self.stats.reject("fence_item_malformed")
                continue
            if z is not None:
                zones.append(z)
        self.zones.set_static(zones)
        log.info("%d fence exclusion circles in use", len(zones))

    def _on_command_ack(self, msg: Message) -> None:
        result = int(msg["result"])
        cmd = int(msg["command"])
        if cmd not in _OUR_COMMANDS:
            self.stats.reject("command_ack_not_ours")
            return
        if cmd == mc.MAV_CMD_GUIDED_CHANGE_SPEED:
            self.speed_acks += 1  # any answer: retrying cannot change it
        if result not in (mc.MAV_RESULT_ACCEPTED, mc.MAV_RESULT_IN_PROGRESS):
            key = f"command_{cmd}_result_{result}"
            seen = self.stats.rejected
            if key not in seen and len(seen) < MAX_REJECT_REASONS:
                # A stream the autopilot cannot produce (WIND on a non-ArduPilot) is benign.
                level = logging.INFO if cmd == mc.MAV_CMD_SET_MESSAGE_INTERVAL else logging.WARNING
                log.log(level, "autopilot refused command %d (result %d)", cmd, result)
            self.stats.reject(key)


# ----------------------------------------------------------------------------------
# One decision cycle
# ----------------------------------------------------------------------------------


class DecisionCycle:
    """Fuse, decide, command: the only user of the guidance core.

    For the state of decision instant k*T: every pending radar measurement up to that
    time is fused (each with the UAV state latest at/before it), the policy runs in a
    worker thread, the clamped setpoints go out (only when the autopilot may be
    commanded), and the decision is reported to the ground and to the sinks.
    """

    def __init__(self, config: FieldConfig, view: VehicleView, outbox: Outbox,
                 stats: ServiceStats, sinks: Sequence[DecisionSink], *,
                 clock: Callable[[], float]) -> None:
        self.config = config
        self.core = GuidanceCore(config.guidance_config())
        self.view = view
        self.outbox = outbox
        self.stats = stats
        self.announcer = ModeAnnouncer(outbox)
        self.setpoint: Setpoint | None = None
        self.last_record: DecisionRecord | None = None
        self._sinks = tuple(sinks)
        self._clock = clock
        self._fault: str | None = None
        self._last_fused_us: int | None = None  # time of the last radar measurement fused

    def reset(self) -> None:
        """Forget the track and the setpoint (the autopilot clock restarted)."""
        self.core.reset()
        self.setpoint = None
        self._last_fused_us = None

    def fuse_until(self, t_us: int) -> None:
        """Fuse every pending radar measurement up to ``t_us``, in time order.

        A measurement stamped like the last one fused is a duplicate (the link repeated
        it) and is dropped. Each is paired with the UAV state at its time: the state
        latest at/before it carried forward (gap <= MAX_STATE_GAP_S), else the state on
        the turn joining the states either side (a position was lost).
        """
        for m_us, meas in self.view.take_radar(t_us):
            if m_us == self._last_fused_us:
                self.stats.reject("radar_duplicate")
                continue
            sample = self.view.history.at_or_before(m_us)
            if sample is None:
                self.stats.reject("radar_before_history")
                continue
            gap = (m_us - sample.t_ms * 1000) * 1e-6
            uav = (_carry(sample.state, gap) if gap <= MAX_STATE_GAP_S
                   else self.view.history.between(m_us, MAX_STATE_BRACKET_S))
            if uav is None:
                self.stats.reject("radar_no_recent_state")
                continue
            try:
                fused = self.core.on_radar(meas, uav)
            except Exception:  # a filter failure costs the measurement, never the loop
                first = not self.stats.rejected["radar_filter_error"]
                log.log(logging.ERROR if first else logging.DEBUG,
                        "radar measurement at t=%.3f s could not be fused", meas.time,
                        exc_info=True)
                self.stats.reject("radar_filter_error")
                continue
            if fused:
                self.stats.radar_fused += 1
                self._last_fused_us = m_us
            else:
                self.stats.reject("radar_rejected_by_filter")

    def _track_lost(self, t: float) -> bool:
        tracker = self.core.tracker
        silence = t - tracker.last_measurement_time
        return tracker.initialised and silence > self.config.tracker.lost_after_s

    def _level(self) -> Decision:
        return Decision(Control(0.0, 0.0), IDLE, math.nan,
                        np.zeros((2, self.config.guidance.horizon)))

    async def run(self, sample: StateSample) -> DecisionRecord:
        """One whole cycle on ``sample``, the UAV state at the decision instant."""
        self.fuse_until(sample.t_ms * 1000)
        t = sample.t_ms * 1e-3
        zones = self.view.zones.in_view(t)
        notes: list[str] = []
        lost = self._track_lost(t)
        if lost:
            # No target to steer by; obstacle avoidance goes on (the escape of (17)-(19)).
            escape = self.core.avoid_only(t, sample.state, zones)
            decision = escape if escape is not None else self._level()
            notes.append("target lost: " + ("avoiding" if escape else "wings level"))
        else:
            try:
                decision = await asyncio.to_thread(self.core.decide, t, sample.state, zones)
            except Exception as exc:  # the loop must survive any solver failure
                self.stats.faults += 1
                log.exception("decision failed at t=%.3f", t)
                self._report_fault(f"decision failed: {type(exc).__name__}")
                decision = self._level()
                notes.append("fault: wings level")
            else:
                self._fault = None
        self.stats.decisions += 1
        return self._emit(sample, decision, zones, lost, tuple(notes))

    def _report_fault(self, text: str) -> None:
        if text != self._fault:
            self._fault = text
            self.outbox.statustext(f"FAULT {text}", mc.MAV_SEVERITY_ERROR)

    def _emit(self, sample: StateSample, decision: Decision, zones: tuple[Zone, ...],
              lost: bool, notes: tuple[str, ...]) -> DecisionRecord:
        t = sample.t_ms * 1e-3
        uav = sample.state
        lim = self.core.config.limits
        # Within the limits, and a non-finite control becomes 0 (wings level, hold speed).
        control = clamp_control(decision.control, lim)
        accel, bank = control.accel, control.bank
        airspeed = airspeed_setpoint(uav, accel, lim, self.config.guidance.decision_period_s,
                                     self.view.wind)
        command = self.view.watch.may_command
        estimate = self.core.estimate(t)
        self.announcer.update(*self._mode(decision, command, lost, estimate is None))
        frame = self.view.origin.frame
        if estimate is not None and frame is not None:
            self.outbox.send("FOLLOW_TARGET",
                             **follow_target_fields(estimate, frame, sample.t_ms, frame.alt_m))
        self.outbox.named_float(mc.NAMED_VALUE_DECISION_TIME, decision.solve_time, sample.t_ms)
        self.outbox.named_float(mc.NAMED_VALUE_INFO_GAIN, decision.info_gain, sample.t_ms)
        if command:
            self.outbox.change_speed(airspeed, abs(accel))
            fields = attitude_target_fields(bank, sample.t_ms)
            self.outbox.attitude(fields)
            now = self._clock()
            self.setpoint = Setpoint(fields, decided_at=now, sent_at=now,
                                     speed=(airspeed, abs(accel)),
                                     speed_acks=self.view.speed_acks)
            self.stats.commands += 1
        else:
            self.setpoint = None
        record = DecisionRecord(
            time=t, mode=self.announcer.mode or IDLE, policy_mode=decision.mode,
            commanded=command, uav=uav, altitude_m=sample.altitude_m, estimate=estimate,
            zones=zones, control=Control(accel, bank), airspeed_cmd=airspeed,
            objective=decision.objective, info_gain=decision.info_gain,
            decision_time_s=decision.solve_time, threats=decision.threats, notes=notes,
        )
        self.last_record = record
        for sink in self._sinks:
            try:
                sink(record)
            except Exception:  # a broken display or log must not stop the flying
                log.exception("decision sink %r failed", sink)
        return record

    def _mode(self, decision: Decision, command: bool, lost: bool,
              no_track: bool) -> tuple[str, str]:
        """(mode, reason) to announce for this cycle."""
        if not command:
            return IDLE, self.view.watch.why_not()
        if lost:
            if decision.mode == "AVOID":
                return "AVOID", "target lost"
            return IDLE, "target lost, wings level"
        if decision.mode == IDLE:
            return IDLE, "fault, wings level"
        if decision.mode == "COAST":
            return "COAST", "no track yet" if no_track else "radar stale"
        return decision.mode, ""


# ----------------------------------------------------------------------------------
# The service
# ----------------------------------------------------------------------------------


class CompanionService:
    """The companion over one link: reader, decider, resender, heartbeat and watchdog."""

    def __init__(self, config: FieldConfig, link: Link, *, sinks: Sequence[DecisionSink] = (),
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self.link = link
        self.stats = ServiceStats()
        self._clock = clock
        self._period_ms = round(config.guidance.decision_period_s * 1000.0)
        self._next_ms = 0
        self._reset_pending = False
        self._overrun_logged = -math.inf
        self._suspect_logged = 0
        self._suspect_log_at = -math.inf
        self._trigger: asyncio.Queue[StateSample] = asyncio.Queue(maxsize=1)
        self._stop = asyncio.Event()
        self.outbox = Outbox(link, self._target)
        self.view = VehicleView(config, self.stats, self.outbox, clock=clock,
                                on_vehicle=lambda sysid: _adopt_system_id(link, sysid),
                                on_link_up=self._on_link_up, on_state=self._on_state,
                                on_clock_reset=self._on_clock_reset)
        self.cycle = DecisionCycle(config, self.view, self.outbox, self.stats, sinks,
                                   clock=clock)
        if config.mavlink.system_id is not None:
            _adopt_system_id(link, config.mavlink.system_id)

    # -- public ---------------------------------------------------------------------

    @property
    def policy_name(self) -> str:
        return self.cycle.core.policy_name

    @property
    def mode(self) -> str | None:
        return self.cycle.announcer.mode

    @property
    def last_record(self) -> DecisionRecord | None:
        return self.cycle.last_record

    def stop(self) -> None:
        """Ask :meth:`run` to finish (safe from a signal handler)."""
        self._stop.set()

    async def run(self) -> None:
        """Run until :meth:`stop` (or a task fails: its error propagates)."""
        g = self.config.guidance
        log.info("companion starting: policy %s, T = %.3f s, H = %d", self.policy_name,
                 g.decision_period_s, g.horizon)
        self._announce_policy()
        tasks = [asyncio.create_task(coro, name=f"companion-{name}") for name, coro in (
            ("reader", self._reader()), ("decider", self._decider()),
            ("heartbeat", self._heartbeat()), ("resender", self._resender()),
            ("watchdog", self._watchdog()))]
        stopper = asyncio.create_task(self._stop.wait())
        try:
            done, _ = await asyncio.wait([*tasks, stopper], return_when=asyncio.FIRST_COMPLETED)
            for t in done:
                exc = None if t is stopper or t.cancelled() else t.exception()
                if exc is not None:
                    raise exc
        finally:
            for t in (*tasks, stopper):
                t.cancel()
            await asyncio.gather(*tasks, stopper, return_exceptions=True)
            log.info("companion stopped: %d decisions (%d commanded, %d skipped), rejected %s, "
                     "link rejected %s", self.stats.decisions, self.stats.commands,
                     self.stats.decisions_skipped, dict(self.stats.rejected),
                     dict(self.link.stats.rejected))

    # -- wiring ---------------------------------------------------------------------

    def _target(self) -> tuple[int, int]:
        return (self.view.vehicle_id or 0), self.config.mavlink.autopilot_component

    def _announce_policy(self) -> None:
        self.outbox.statustext(f"{mc.STATUSTEXT_POLICY_PREFIX}{self.policy_name}")

    def _on_link_up(self, first: bool) -> None:
        if first:
            log.info("autopilot %d/%d found", *self._target())
        else:
            log.warning("autopilot link restored")
            self.outbox.statustext("link restored", mc.MAV_SEVERITY_NOTICE)
        self._announce_policy()
        self._request_streams()

    def _request_streams(self) -> None:
        """Ask for the streams (and HOME_POSITION while the origin is unknown)."""
        interval_us = 1e6 / self.config.mavlink.stream_rate_hz
        for msg_id in STREAM_IDS.values():
            self.outbox.command_long(mc.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        self.outbox.command_long(mc.MAV_CMD_SET_MESSAGE_INTERVAL, HEARTBEAT_ID, 1e6)
        if self.view.origin.frame is None:
            self.outbox.command_long(mc.MAV_CMD_REQUEST_MESSAGE, HOME_POSITION_ID)

    def _on_state(self, sample: StateSample) -> None:
        """A new UAV state: the one reaching the next instant k*T triggers a decision."""
        if sample.t_ms < self._next_ms:
            return
        self._next_ms = (sample.t_ms // self._period_ms + 1) * self._period_ms
        if self._trigger.full():
            self._trigger.get_nowait()  # decide on the newest state, not a stale one
            self.stats.decisions_skipped += 1
            now = self._clock()
            if now - self._overrun_logged >= OVERRUN_LOG_PERIOD_S:
                self._overrun_logged = now
                log.warning("decision overrun: %d decision instants skipped so far "
                            "(decisions slower than T)", self.stats.decisions_skipped)
        self._trigger.put_nowait(sample)

    def _on_clock_reset(self) -> None:
        """The autopilot clock restarted (a reboot): decisions restart on its new clock,
        the track is reset before the next one, and the streams are asked for again (a
        rebooted autopilot forgets SET_MESSAGE_INTERVAL)."""
        self._next_ms = 0
        self._reset_pending = True
        self.stats.clock_resets += 1
        while not self._trigger.empty():
            self._trigger.get_nowait()
        self.outbox.statustext("FAULT autopilot clock restarted: track reset",
                               mc.MAV_SEVERITY_WARNING)
        self._request_streams()

    # -- tasks ----------------------------------------------------------------------

    async def _reader(self) -> None:
        while True:
            self.view.dispatch(await self.link.recv())

    async def _decider(self) -> None:
        while True:
            sample = await self._trigger.get()
            if self._reset_pending:
                self._reset_pending = False
                self.cycle.reset()
            await self.view.await_radar(sample.t_ms, self._period_ms)
            await self.cycle.run(sample)

    async def _heartbeat(self) -> None:
        while True:
            self.outbox.heartbeat(active=self.view.watch.may_command)
            await asyncio.sleep(1.0)

    async def _watchdog(self) -> None:
        while True:
            now = self._clock()
            if self.view.watch.check(now):
                self.stats.link_losses += 1
                log.warning("autopilot heartbeat lost for > %.1f s: commanding stopped",
                            self.view.watch.timeout_s)
                self.cycle.announcer.update(IDLE, "autopilot link lost")
            self.view.fence.tick(now)
            self._report_link_rejects(now)
            await asyncio.sleep(0.2)

    def _report_link_rejects(self, now: float) -> None:
        """Warn (at most every LINK_REJECT_LOG_PERIOD_S) while frames failing signing or
        arriving from a stranger's address are being dropped: someone may be injecting."""
        rej = self.link.stats.rejected
        count = sum(rej[r] for r in _SUSPECT_LINK_REJECTS)
        if count > self._suspect_logged and now - self._suspect_log_at >= LINK_REJECT_LOG_PERIOD_S:
            log.warning("link rejected %s so far (unsigned, wrongly signed, replayed or "
                        "foreign-address MAVLink input)",
                        {r: rej[r] for r in _SUSPECT_LINK_REJECTS if rej[r]})
            self._suspect_logged = count
            self._suspect_log_at = now

    async def _resender(self) -> None:
        period = 1.0 / self.config.setpoints.bank_resend_hz
        hold = self.config.guidance.decision_period_s + self.config.setpoints.max_hold_s
        while True:
            sp = self.cycle.setpoint
            now = self._clock()
            if sp is None or not self.view.watch.may_command or now - sp.decided_at > hold:
                await asyncio.sleep(period)
                continue
            due = sp.sent_at + period
            if now >= due:
                sp.resends += 1
                if (sp.speed is not None and self.view.speed_acks == sp.speed_acks
                        and sp.resends % SPEED_RETRY_EVERY == 0
                        and sp.speed_retries < SPEED_RETRIES):
                    self.outbox.change_speed(*sp.speed)  # unacknowledged: lost?
                    sp.speed_retries += 1
                    self.stats.speed_retries += 1
                self.outbox.attitude(sp.fields)
                sp.sent_at = now
                self.stats.resends += 1
            else:
                await asyncio.sleep(due - now)


def _along_turn(s0: StateSample, s1: StateSample, t_us: int) -> UAVState:
    """The UAV at ``t_us`` between ``s0`` and ``s1``: a constant-rate turn at the mean
    speed from ``s0``, its end mismatch with ``s1`` spread linearly (exact at both ends)."""
    span = (s1.t_ms - s0.t_ms) * 1e-3
    tau = t_us * 1e-6 - s0.t_ms * 1e-3
    w = tau / span
    a, b = s0.state, s1.state
    rate = wrap_pi(b.course - a.course) / span
    v = 0.5 * (a.speed + b.speed)

    def arc(t: float) -> tuple[float, float]:
        if abs(rate) < 1e-9:
            return (a.north + v * t * math.cos(a.course), a.east + v * t * math.sin(a.course))
        c1 = a.course + rate * t
        return (a.north + v / rate * (math.sin(c1) - math.sin(a.course)),
                a.east + v / rate * (math.cos(a.course) - math.cos(c1)))

    n, e = arc(tau)
    n_end, e_end = arc(span)
    return UAVState(n + w * (b.north - n_end), e + w * (b.east - e_end),
                    a.speed + w * (b.speed - a.speed), wrap_pi(a.course + rate * tau))


def _carry(state: UAVState, dt: float) -> UAVState:
    """``state`` carried ``dt`` seconds forward in a straight line (dt = 0: itself)."""
    if dt <= 0.0:
        return state
    return UAVState(state.north + state.speed * dt * math.cos(state.course),
                    state.east + state.speed * dt * math.sin(state.course),
                    state.speed, state.course)


# ----------------------------------------------------------------------------------
# Running it for real
# ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CompanionRun:
    """What a finished run leaves behind: its counters and its log directory."""

    stats: ServiceStats
    log_dir: Path | None
    decisions_path: Path | None


async def run_companion(config: FieldConfig, *, sinks: Sequence[DecisionSink] = (),
                        stop: asyncio.Event | None = None,
                        install_signals: bool = True) -> CompanionRun:
    """Open the configured link (signing, tlog), run the service until stopped, clean up.

    SIGINT / SIGTERM (when ``install_signals``) or ``stop`` end the run: the tasks are
    cancelled, the decision log flushed and closed, the link closed.
    """
    from companion.link.mavlink import SigningConfig, open_link, parse_url

    mav = config.mavlink
    if mav.url is None:
        raise ConfigError("required (give --mavlink URL or mavlink.url)", key="mavlink.url")
    parse_url(mav.url)  # a malformed URL is bad input: fail before creating any log
    signing = None
    if mav.signing.key_file is not None:
        signing = SigningConfig.from_key_file(mav.signing.key_file, mav.signing.require)
    dlog = DecisionLog(config.logging.dir, decisions=config.logging.decisions)
    tlog = dlog.tlog_path if config.logging.tlog else None
    try:
        link = await open_link(mav.url, mav.system_id or 1, mav.component_id,
                               signing=signing, tlog_path=tlog)
    except BaseException:
        dlog.close()
        raise
    service = CompanionService(config, link, sinks=(dlog, *sinks))
    loop = asyncio.get_running_loop()
    installed: list[signal.Signals] = []
    if install_signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, service.stop)
                installed.append(sig)
    watcher = asyncio.create_task(_relay_stop(stop, service)) if stop is not None else None
    try:
        await service.run()
    finally:
        if watcher is not None:
            watcher.cancel()
        for sig in installed:
            loop.remove_signal_handler(sig)
        dlog.close()
        await link.close()
    return CompanionRun(service.stats, dlog.run_dir, dlog.decisions_path)


async def _relay_stop(stop: asyncio.Event, service: CompanionService) -> None:
    await stop.wait()
    service.stop()
