"""The companion in-process with wire fidelity, every command it sends checked; the soak.

:class:`Harness` runs a :class:`~companion.service.CompanionService` over a
:class:`~companion.testing.memory_link.MemoryLink` with the real codec: datagrams go in
through its ``feed`` as a UDP link takes them, and every frame the companion sends
is decoded again by :class:`CommandChecker` at the instant it is sent: the bank of the
quaternion and the airspeed of the speed command within the limits the autopilot
reported (:mod:`~companion.testing.wire_limits`; the field config's until it has),
ramp within ``accel_max``, commands only while the vehicle's own autopilot says
armed + GUIDED. :func:`soak` feeds it fuzz events interleaved with a valid vehicle,
which reports its limits, for a while.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import struct
import time
from collections import Counter
from collections.abc import AsyncIterator, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from companion.config import FieldConfig
from companion.guidance.shield import FELL_BACK
from companion.mavlink import constants as mc
from companion.mavlink.codec import Codec
from companion.mavlink.message import Message
from companion.mavlink.messages import quaternion_bank
from companion.mavlink.params import param_id
from companion.mavlink.signing import SigningConfig
from companion.mavlink.transports import VirtualBus
from companion.service import CompanionService, mavlink_service
from companion.testing.fake_autopilot import WAIT, FakeAutopilot
from companion.testing.memory_link import MemoryLink
from companion.testing.site import COMPANION_COMP, SYS, field_config
from companion.testing.wire_frames import corpus, random_frames
from companion.testing.wire_limits import (
    PARAMS,
    SOAK_PARAMS,
    AutopilotReport,
    judge_attitude,
    judge_speed,
)
from companion.types import UAVState, Zone

__all__ = ["CommandChecker", "Harness", "SoakResult", "check_record",
           "make_config", "on_bus", "soak", "watch_decisions"]


@contextlib.asynccontextmanager
async def on_bus(config: FieldConfig, *, sinks: tuple[Any, ...] = (), acks: bool = False,
                 heartbeat: bool = False
                 ) -> AsyncIterator[tuple[CompanionService, FakeAutopilot]]:
    """A running companion on one end of a :class:`VirtualBus`, a fake on the other
    (which has sent an armed GUIDED heartbeat if ``heartbeat``)."""
    bus = VirtualBus((SYS, COMPANION_COMP), (SYS, mc.MAV_COMP_ID_AUTOPILOT1))
    service = mavlink_service(config, bus.a, sinks=sinks)
    task = asyncio.create_task(service.run())
    fake = FakeAutopilot(bus.b, acks=acks)
    if heartbeat:
        fake.heartbeat()
    try:
        yield service, fake
    finally:
        service.stop()
        await asyncio.wait_for(task, WAIT)


def make_config(**overrides: Any) -> FieldConfig:
    """A companion config for the fuzz: fixed origin, no fence download, quick decisions."""
    return field_config(**{"guidance.starts": 1, "guidance.max_iter": 15,
                           "mavlink.system_id": SYS, **overrides})


@dataclass
class CommandChecker:
    """Decodes what the companion sent and checks every command against the limits.

    The oracle for "may command" is independent of the service: the last HEARTBEAT the
    service accepted from the vehicle's autopilot component (``observe``) must say
    armed and GUIDED. The limits are the autopilot's once the service has taken all of
    its PARAM_VALUEs (``report``), the field config's before.
    """

    config: FieldConfig
    signing: SigningConfig | None = None
    violations: list[str] = field(default_factory=list)
    attitudes: int = 0
    speeds: int = 0
    max_abs_bank_deg: float = 0.0
    speed_range: tuple[float, float] = (math.inf, -math.inf)
    autopilot_guided: bool = False
    max_wind: float = 0.0  # the strongest valid WIND the vehicle reported
    params: dict[str, float] = field(default_factory=dict)  # the autopilot's, as taken
    requested: list[str] = field(default_factory=list)  # PARAM_REQUEST_READ names sent

    def __post_init__(self) -> None:
        self._decoder = Codec(SYS, 1, None if self.signing is None
                              else SigningConfig(self.signing.key, require=True))

    def observe(self, msg: Message) -> None:
        """A message the service accepted (to know what the real autopilot said)."""
        mav = self.config.mavlink
        if (msg.name == "HEARTBEAT" and msg.src_system == SYS
                and msg.src_component == mav.autopilot_component
                and int(msg["autopilot"]) != mc.MAV_AUTOPILOT_INVALID
                and int(msg["type"]) not in (mc.MAV_TYPE_GCS, mc.MAV_TYPE_ONBOARD_CONTROLLER)):
            self.autopilot_guided = bool(int(msg["base_mode"]) & mc.MAV_MODE_FLAG_SAFETY_ARMED
                                         and int(msg["custom_mode"]) == mc.PLANE_MODE_GUIDED)
        elif (msg.name == "PARAM_VALUE" and msg.src_system == SYS
              and msg.src_component == mav.autopilot_component):
            name = param_id(msg.fields)
            if name in PARAMS and math.isfinite(float(msg["param_value"])):
                self.params[name] = float(msg["param_value"])
        elif msg.name == "WIND" and msg.src_system == SYS:
            speed = float(msg["speed"])
            if math.isfinite(speed) and math.isfinite(float(msg["direction"])):
                self.max_wind = max(self.max_wind, min(abs(speed), 100.0))

    def check(self, frames: Iterable[bytes]) -> None:
        for frame in frames:
            self.check_frame(frame)

    def check_frame(self, frame: bytes) -> None:
        """One frame the companion sends (call it at send time: the oracle is "now")."""
        for msg in self._decoder.decode(frame):
            if msg.src_system != SYS or msg.src_component != COMPANION_COMP:
                self.violations.append(f"sent as {msg.src_system}/{msg.src_component}")
            if msg.name == "SET_ATTITUDE_TARGET":
                self._check_attitude(msg)
            elif msg.name == "COMMAND_INT" and msg["command"] == mc.MAV_CMD_GUIDED_CHANGE_SPEED:
                self._check_speed(msg)
            elif msg.name == "PARAM_REQUEST_READ":
                self.requested.append(param_id(msg.fields))

    @property
    def report(self) -> AutopilotReport | None:
        """The autopilot's limits, once all were taken (None before)."""
        return AutopilotReport.of(self.params)

    def _check_attitude(self, msg: Message) -> None:
        self.attitudes += 1
        self._command_allowed(msg)
        q = [float(v) for v in msg["q"]]
        if not all(math.isfinite(v) for v in q):
            self.violations.append(f"non-finite q {q}")
            return
        bank = quaternion_bank(q)
        self.max_abs_bank_deg = max(self.max_abs_bank_deg, abs(math.degrees(bank)))
        if abs(bank) > math.radians(self.config.vehicle.bank_max_deg) + 1e-6:
            self.violations.append(f"bank {math.degrees(bank):.3f} deg")
        report = self.report
        if report is not None:
            why = judge_attitude(msg.fields, report, self.config.vehicle.speed_min)
            if why:
                self.violations.append(why)
        if msg["type_mask"] != 0xC6:
            self.violations.append(f"type_mask {msg['type_mask']:#x}")
        if (msg["target_system"], msg["target_component"]) != (
                SYS, self.config.mavlink.autopilot_component):
            self.violations.append("attitude target not the autopilot")

    def _check_speed(self, msg: Message) -> None:
        lim = self.config.vehicle
        self.speeds += 1
        self._command_allowed(msg)
        p1, p2, p3 = float(msg["param1"]), float(msg["param2"]), float(msg["param3"])
        lo, hi = self.speed_range
        self.speed_range = (min(lo, p2), max(hi, p2))
        # Airspeed = |ground velocity - wind|: with no wind reported, the ground speed
        # itself (limits +- float32 rounding); else within the wind of them.
        slack = self.max_wind + 1e-3
        if p1 != mc.SPEED_TYPE_AIRSPEED or not math.isfinite(p2) or not (
                max(0.0, lim.speed_min - slack) <= p2 <= lim.speed_max + slack):
            self.violations.append(f"speed command {p1} {p2} (wind {self.max_wind})")
        report = self.report
        if report is not None:  # ArduPlane refuses anything outside its own range
            why = judge_speed(msg.fields, report)
            if why:
                self.violations.append(why)
        if not (0.0 <= p3 <= lim.accel_max + 1e-5):
            self.violations.append(f"ramp {p3}")

    def _command_allowed(self, msg: Message) -> None:
        if not self.autopilot_guided:
            self.violations.append(f"{msg.name} while the autopilot was not armed+GUIDED")


def watch_decisions(service: CompanionService, violations: list[str]) -> None:
    """Flag a policy that returns a non-finite control (the clamp would hide it)."""
    core = service.step.core
    decide = core.decide

    def checked(t: float, uav: UAVState, zones: Sequence[Zone]) -> Any:
        d = decide(t, uav, zones)
        if not (math.isfinite(d.control.accel) and math.isfinite(d.control.bank)):
            violations.append(f"policy returned {d.control} at t={t} for {uav}, {len(zones)} zones")
        return d

    core.decide = checked  # type: ignore[method-assign]


def check_record(service: CompanionService, violations: list[str]) -> None:
    """The last decision as recorded: control clamped, ground-speed target within limits."""
    rec = service.last_record
    if rec is None:
        return
    lim = service.config.vehicle
    a, phi = rec.control.accel, rec.control.bank
    period = service.config.guidance.decision_period_s
    if not (math.isfinite(a) and abs(a) <= lim.accel_max + 1e-9):
        violations.append(f"accel {a}")
    if not (math.isfinite(phi) and abs(phi) <= math.radians(lim.bank_max_deg) + 1e-9):
        violations.append(f"bank {phi}")
    if rec.commanded and math.isfinite(rec.uav.speed):
        v = min(max(rec.uav.speed + a * period, lim.speed_min), lim.speed_max)
        if not lim.speed_min <= v <= lim.speed_max:
            violations.append(f"speed target {v}")
    if not math.isfinite(rec.airspeed_cmd) or rec.airspeed_cmd < 0:
        violations.append(f"airspeed {rec.airspeed_cmd}")


class Harness:
    """A companion over a :class:`MemoryLink`, with its commands checked as they are sent.

    ``stamps`` holds the ``time_boot_ms`` of every attitude target sent;
    :meth:`autopilot` gives a :class:`FakeAutopilot` whose frames reach the companion.
    """

    def __init__(self, config: FieldConfig | None = None, *,
                 signing: SigningConfig | None = None) -> None:
        self.config = config or make_config()
        self.signing = signing
        self.checker = CommandChecker(self.config, signing)
        self.link = MemoryLink(Codec(SYS, COMPANION_COMP, signing), on_send=self._sent,
                               keep=10_000)
        self.service = mavlink_service(self.config, self.link)
        self.stamps: set[int] = set()
        dispatch = self.service.vehicle.dispatch

        def observed(msg: Message) -> None:
            self.checker.observe(msg)
            dispatch(msg)

        self.service.vehicle.dispatch = observed  # type: ignore[method-assign]
        watch_decisions(self.service, self.checker.violations)

    def _sent(self, frame: bytes) -> None:
        self.checker.check_frame(frame)
        if len(frame) > 12 and frame[7:10] == b"\x52\x00\x00":  # SET_ATTITUDE_TARGET
            self.stamps.add(struct.unpack_from("<I", frame, 10)[0])

    @property
    def violations(self) -> list[str]:
        return self.checker.violations

    def autopilot(self, signing: SigningConfig | None = None, **kwargs: Any) -> FakeAutopilot:
        """A fake vehicle feeding this companion (signed with ``signing`` if given)."""
        return FakeAutopilot.on_wire(self.link.feed, signing=signing, **kwargs)

    def dispatch_datagram(self, datagram: bytes) -> int:
        """Decode one datagram and hand its messages to the vehicle port synchronously."""
        msgs = self.link.codec.decode(datagram)
        for msg in msgs:
            self.service.vehicle.dispatch(msg)
        return len(msgs)

    async def decided(self, t_ms: int, timeout: float = WAIT) -> bool:
        """Whether the companion commanded (SET_ATTITUDE_TARGET) the instant ``t_ms``."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while t_ms not in self.stamps and loop.time() < end:
            await asyncio.sleep(0.005)
        return t_ms in self.stamps

    async def reported(self, t_ms: int, timeout: float = WAIT) -> bool:
        """Whether the decision of instant ``t_ms`` was made (commanded or not)."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout
        while loop.time() < end:
            rec = self.service.last_record
            if rec is not None and round(rec.time * 1000) >= t_ms:
                return True
            await asyncio.sleep(0.005)
        return False


@dataclass
class SoakResult:
    """What a soak did: its traffic, outcome, the service's counts and the limits seen."""

    datagrams: int = 0
    frames: int = 0  # accepted by the codec
    live: bool = False  # the real vehicle obeyed again once the fuzz stopped
    crashed: str | None = None
    decisions: int = 0
    commands: int = 0
    faults: int = 0
    skipped: int = 0
    violations: list[str] = field(default_factory=list)
    link_rejected: Counter[str] = field(default_factory=Counter)
    service_rejected: Counter[str] = field(default_factory=Counter)
    max_abs_bank_deg: float = 0.0
    speed_range: tuple[float, float] = (math.nan, math.nan)
    wall_s: float = 0.0


def answer_params(vehicle: FakeAutopilot, checker: CommandChecker,
                  params: dict[str, float]) -> None:
    """The vehicle answers the PARAM_REQUEST_READs the companion sent (as ArduPilot does;
    an unknown name gets no answer)."""
    names, checker.requested = checker.requested, []
    for name in dict.fromkeys(names):
        if name in params:
            vehicle.send("PARAM_VALUE", {"param_id": name, "param_value": params[name],
                                         "param_type": mc.MAV_PARAM_TYPE_REAL32,
                                         "param_count": len(params),
                                         "param_index": list(params).index(name)})


async def soak(seconds: float, seed: int, *, signing: bool = False,
               flood_max: int = 2000, params: dict[str, float] | None = None) -> SoakResult:
    """Fuzz events for ``seconds`` with the real vehicle once per decision instant, then
    whether the vehicle is obeyed again at once (``live``).

    The vehicle reports ``params`` (default :data:`SOAK_PARAMS`) before its first
    position and answers every request for them; commands are judged against them.
    """
    params = dict(SOAK_PARAMS if params is None else params)
    rng = random.Random(seed)
    key = SigningConfig(bytes(range(32)), require=True) if signing else None
    h = Harness(signing=key)
    link, service, checker = h.link, h.service, h.checker
    wire = MemoryLink(Codec(SYS, 1, key), on_send=link.feed)
    vehicle, codec = FakeAutopilot(wire), wire.codec
    base = corpus(codec)
    # Another signer of the vehicle's system (its own link id: its own replay stream).
    signer = Codec(SYS, 1, SigningConfig(key.key, True, link_id=1)) if key else None
    task = asyncio.create_task(service.run())
    result = SoakResult()
    t_end = time.monotonic() + seconds
    t0 = time.monotonic()
    t_ms = 0
    loop = asyncio.get_running_loop()
    next_step = loop.time()
    vehicle.heartbeat()
    checker.requested = list(params)  # reported at once, before the first position
    answer_params(vehicle, checker, params)
    try:
        while time.monotonic() < t_end and not task.done():
            if loop.time() >= next_step:  # the real vehicle, once per decision instant
                next_step = loop.time() + 0.05
                vehicle.heartbeat()
                answer_params(vehicle, checker, params)
                vehicle.step(t_ms)
                t_ms += 1000
                base = corpus(codec, t_ms)
            for d in random_frames(rng, base, signer=signer if rng.random() < 0.3 else None,
                                   flood_max=flood_max, t_ms=t_ms):
                result.frames += link.feed(d)
                result.datagrams += 1
            link.take()
            vehicle.take()
            check_record(service, checker.violations)
            await asyncio.sleep(0)
        # Liveness: once the garbage stops, the real vehicle is obeyed again at once
        # (a step or two may go to out-of-order positions the fuzz dated ahead). A fuzzed
        # heartbeat of the vehicle's own may have reported a failsafe (system_status
        # CRITICAL): the companion then stands down until a fresh hand-over, as it must
        # (AutopilotWatch). So the pilot hands over again first: out of GUIDED, and back.
        async def released(t: int) -> bool:
            """Decided at ``t`` and rightly sent no bank: fuzzed zones around the aircraft
            (kept while they can matter) left no fallback the shield could verify."""
            if not await h.reported(t, 1.0):
                return False
            rec = service.last_record
            return rec is not None and round(rec.time * 1000) == t and rec.shield == FELL_BACK

        vehicle.heartbeat(mode=mc.PLANE_MODE_LOITER)
        await asyncio.sleep(0.05)
        t_ms += 10_000
        for _ in range(8):
            if task.done():
                break
            vehicle.heartbeat()
            vehicle.step(t_ms)
            if await h.decided(t_ms, 3.0) or await released(t_ms):
                result.live = True
                break
            t_ms += 1000
        if not result.live:
            checker.violations.append("the service stopped deciding after the fuzz")
        if checker.report is None:
            checker.violations.append(f"the autopilot's limits never taken: {checker.params}")
    finally:
        service.stop()
        try:
            await asyncio.wait_for(task, 10)
        except Exception as exc:  # the service died: that is the failure we look for
            result.crashed = f"{type(exc).__name__}: {exc}"
    result.wall_s = time.monotonic() - t0
    stats = service.stats
    result.decisions, result.commands = stats.decisions, stats.commands
    result.faults, result.skipped = stats.faults, stats.decisions_skipped
    result.violations = checker.violations
    if stats.rejected["radar_filter_error"]:
        result.violations.append(f"{stats.rejected['radar_filter_error']} accepted "
                                 "radar measurements broke the filter")
    result.link_rejected = Counter(link.stats.rejected)
    result.service_rejected = Counter(stats.rejected)
    result.max_abs_bank_deg = checker.max_abs_bank_deg
    result.speed_range = checker.speed_range
    return result
