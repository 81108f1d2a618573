"""The vehicle port over MAVLink: a facade over identity, routing, handlers and requests.

One reader takes every received message. The vehicle's system id (and a ``udpin``
link's peer) comes from its autopilot stream (:mod:`companion.mavlink.identity`);
only that system is listened to (:mod:`companion.mavlink.router`: others are
rejected and counted; the target's GPS beacon is :mod:`companion.mavlink.beacon`'s),
and commanding waits until its position stream has confirmed it. Bad input is decoded
by :mod:`companion.mavlink.messages`, whose ``ValueError(reason)`` is counted by
reason; the handlers (:mod:`companion.mavlink.handlers`) keep what was learned in the
small state holders of :mod:`companion.vehicle`. Around it run the heartbeat (1 Hz),
the bank re-sender (ArduPlane drops a forced roll after 3 s) and the watchdog
(autopilot link loss, fence download retries, the requests of
:mod:`companion.mavlink.requests` that went unanswered, suspect input).
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Callable, Mapping

from companion.config import FieldConfig
from companion.mavlink import constants as mc
from companion.mavlink import handlers
from companion.mavlink.autopilot_limits import LIMIT_PARAMS, AutopilotLimits
from companion.mavlink.beacon import BeaconInput
from companion.mavlink.fence import FenceDownloader, boundary_summary, boundary_zones
from companion.mavlink.handlers import VehicleState
from companion.mavlink.identity import reports_autopilot_state
from companion.mavlink.message import Message
from companion.mavlink.outbox import BankHold, Outbox, reposition_params
from companion.mavlink.params import PARAM_MESSAGES, ParamServer, ParamTable
from companion.mavlink.requests import WATCHED_STREAMS, Requests
from companion.mavlink.router import Addressing, Route, heartbeat_refusal, route
from companion.mavlink.streams import StreamWatch
from companion.mavlink.transports.base import Link
from companion.mavlink.vehicle_identity import VehicleIdentity
from companion.stats import ServiceStats
from companion.types import TargetEstimate, VehicleLimits
from companion.vehicle.clock import CLOCK_RESET_MS, ClockOrder
from companion.vehicle.fixes import Fix, merge_fixes
from companion.vehicle.history import StateHistory, StateSample
from companion.vehicle.origin import OriginResolver
from companion.vehicle.port import Authority, Severity, Snapshot, VehiclePort
from companion.vehicle.radar import RadarQueue
from companion.vehicle.trigger import DecisionTrigger
from companion.vehicle.watch import AutopilotWatch
from companion.vehicle.zones import ZoneBook, ZoneReach

log = logging.getLogger(__name__)

__all__ = ["MavlinkVehicle"]

MAX_EARLY = 500  # messages kept while waiting for the autopilot's first heartbeat
WATCHDOG_PERIOD_S = 0.2


class MavlinkVehicle(VehiclePort):
    """The port over one MAVLink :class:`Link` (see the module docstring)."""

    def __init__(self, config: FieldConfig, link: Link, stats: ServiceStats, *,
                 clock: Callable[[], float], params: ParamTable | None = None) -> None:
        mav = config.mavlink
        self.config = config
        self.link = link
        self.stats = stats
        self._clock = clock
        self.ident = VehicleIdentity(link, mav)
        self.streams = StreamWatch(WATCHED_STREAMS, mav.stream_rate_hz, mav.link_timeout_s)
        self.outbox = Outbox(link, self._target, clock=clock)
        self.params = ParamServer.over(config, self.outbox, params)  # GUID_* parameters
        self.watch = AutopilotWatch(mav.link_timeout_s)
        self.origin = OriginResolver(
            config.origin.frame() if config.origin is not None else None, mav.home_wait_s)
        g, obs = config.guidance, config.obstacles
        self.zones = ZoneBook(obs.zone_timeout_s, obs.unseen_growth_mps, ZoneReach(
            g.sensor_range_m, config.vehicle.speed_max, (g.horizon + 1) * g.decision_period_s))
        self.history = StateHistory()
        # Slant ranges need the height above home: altitudes here are above sea level.
        self.radar = RadarQueue(self.history, stats, lambda: None if self.origin.frame is None
                                else self.origin.frame.alt_m)
        self.fence = FenceDownloader(self.outbox.to_autopilot)
        self.beacon = BeaconInput(config.target, stats, clock, lambda: self.origin.frame)
        self.autopilot_limits = AutopilotLimits()
        self.requests = Requests(self.outbox, self.streams, self.autopilot_limits, mav, stats)
        self.state = VehicleState()
        self._speed: tuple[float, float] | None = None  # this decision's (airspeed, ramp)
        self._policy: str | None = None
        self._epoch = 0
        self._clock_order = ClockOrder()
        self._early: deque[Message] = deque()
        self.trigger = DecisionTrigger(round(config.guidance.decision_period_s * 1000.0),
                                       stats, clock)
        self._link_lost = asyncio.Event()
        self._handlers = self._handler_table()

    def _handler_table(self) -> dict[str, Callable[[Message], None]]:
        """Each handled message's handler, with the state holders it changes (read when
        it runs: a new vehicle gets a new watch)."""
        cfg, state, stats = self.config, self.state, self.stats

        def mission(m: Message) -> None:
            handlers.on_mission(m, self.fence, self._clock, self.refresh_fence)

        return {
            "GLOBAL_POSITION_INT": self._on_position,
            "RADAR_TARGET_MEASUREMENT": lambda m: handlers.on_radar(
                m, self.radar, cfg.radar.sigma_phi),
            "FOLLOW_TARGET": self.beacon.not_beacon,  # the beacon's: companion.mavlink.beacon
            "NO_FLY_ZONE": lambda m: handlers.on_zone(
                m, self.zones, self.origin.frame, self.autopilot_now(), stats),
            "ADSB_VEHICLE": lambda m: handlers.on_adsb(
                m, self.zones, self.origin.frame, self.autopilot_now(), self.history.latest,
                cfg.obstacles, stats),
            "WIND": lambda m: handlers.on_wind(m, state),
            "HOME_POSITION": lambda m: handlers.on_home(m, self.origin, state,
                                                        self.refresh_fence),
            "MISSION_COUNT": mission,
            "MISSION_ITEM_INT": mission,
            "MISSION_ACK": lambda m: handlers.on_mission_ack(m, self.fence, state, self.outbox),
            "COMMAND_ACK": lambda m: handlers.on_command_ack(m, state, self.outbox, stats),
            "FENCE_STATUS": lambda m: handlers.on_fence_status(m, self.watch, state),
            "PARAM_VALUE": lambda m: handlers.on_param_value(
                m, self.autopilot_limits, state, self.outbox, self.refresh_fence),
        }

    # -- the port: state and sensors --------------------------------------------------

    async def next_decision_state(self) -> StateSample:
        return await self.trigger.next()

    @property
    def epoch(self) -> int:
        return self._epoch

    def authority(self) -> Authority:
        ident, watch = self.ident.current, self.watch  # the first reason that holds
        why = ident.conflict or ("" if watch.may_command else watch.why_not()) or ident.why_not()
        why = self.autopilot_limits.refusal or why
        why = self.params.stand_down or why  # GUID_ENABLE=0 first: the operator's order
        return Authority(not why, why)

    def snapshot(self, sample: StateSample) -> Snapshot:
        here = (sample.state.north, sample.state.east)
        return Snapshot(sample, self.zones.in_view(sample.t_ms * 1e-3, here), self.state.wind,
                        self.authority())

    def take_radar(self, t_us: int) -> list[Fix]:
        return merge_fixes(self.radar.take(t_us), self.beacon.take(t_us))

    async def await_radar(self, t_ms: int, period_ms: int) -> None:
        await self.radar.await_due(t_ms, period_ms)

    async def wait_link_lost(self) -> None:
        """Return once the autopilot's heartbeat has been missing past the timeout."""
        await self._link_lost.wait()
        self._link_lost.clear()

    def link_rejected(self) -> Mapping[str, int]:
        return self.link.stats.rejected

    async def close(self) -> None:
        await self.link.close()

    # -- the port: commands -----------------------------------------------------------

    def set_airspeed(self, airspeed: float, ramp: float) -> None:
        # Within the autopilot's own range once known (ArduPlane refuses anything else),
        # even for a decision planned before the answer came.
        airspeed = self.autopilot_limits.clamp_airspeed(airspeed)
        sent = self.outbox.change_speed(airspeed, ramp)
        self._speed = (airspeed, ramp) if sent else None  # nothing sent: nothing to retry

    def set_bank(self, bank: float, stamp_ms: int) -> None:
        now = self._clock()
        hold = self.state.hold = BankHold.of(bank, stamp_ms, now, self._speed,
                                             self.state.speed_acks)
        self._speed = None
        self.outbox.attitude(hold.fields)

    def release(self) -> None:
        self.state.hold = None
        self._speed = None
        self.outbox.forget_speed()  # commanding again (a hand-over): the speed goes again

    def reposition(self, north: float, east: float, altitude_m: float) -> None:
        frame = self.origin.frame  # the samples' altitudes are AMSL (GLOBAL_POSITION_INT)
        if frame is not None:
            self.outbox.reposition(reposition_params(
                north, east, altitude_m, frame, self.config.fallback.loiter_radius_m))

    # -- the port: reports ------------------------------------------------------------

    def report_estimate(self, estimate: TargetEstimate, stamp_ms: int) -> None:
        frame = self.origin.frame
        if frame is not None:
            self.outbox.follow_target(estimate, frame, stamp_ms)

    def report_decision(self, decision_time_s: float, info_gain: float, stamp_ms: int) -> None:
        self.outbox.named_float(mc.NAMED_VALUE_DECISION_TIME, decision_time_s, stamp_ms)
        self.outbox.named_float(mc.NAMED_VALUE_INFO_GAIN, info_gain, stamp_ms)

    def report_no_command(self, stamp_ms: int) -> None:
        self.outbox.named_float(mc.NAMED_VALUE_NO_COMMAND, 1.0, stamp_ms)

    def report_status(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.outbox.statustext(text, int(severity))

    def report_policy(self, name: str) -> None:
        self._policy = name
        self.outbox.statustext(f"{mc.STATUSTEXT_POLICY_PREFIX}{name}")

    # -- the port: limits -------------------------------------------------------------

    def within_limits(self, limits: VehicleLimits) -> VehicleLimits:
        return self.autopilot_limits.intersect(limits)

    def take_limits_changed(self) -> bool:
        changed, self.state.limits_changed = self.state.limits_changed, False
        return changed

    def take_notes(self) -> list[str]:
        notes, self.state.notes = self.state.notes, []
        return notes

    def _limits_unknown(self) -> None:
        """The requests ran out with the limits unknown: said in the log, to the ground
        station and (through a limits change) in the decision log."""
        log.warning("autopilot limits unknown after %d requests of %s: flying the field "
                    "limits", self.autopilot_limits.requests,
                    ", ".join(n for n in LIMIT_PARAMS if n not in self.autopilot_limits.values))
        self.outbox.statustext("AP limits unknown: field limits", mc.MAV_SEVERITY_WARNING)
        self.state.notes.append(self.autopilot_limits.note)

    # -- tasks ------------------------------------------------------------------------

    async def run(self) -> None:
        """Reader, heartbeat, re-sender and watchdog, until cancelled (or one fails)."""
        tasks = [asyncio.create_task(coro, name=f"vehicle-{name}") for name, coro in (
            ("reader", self._reader()), ("heartbeat", self._heartbeat()),
            ("resender", self._resender()), ("watchdog", self._watchdog()))]
        try:
            await asyncio.gather(*tasks)
        finally:
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    async def _reader(self) -> None:
        while True:
            self.dispatch(await self.link.recv())

    async def _heartbeat(self) -> None:
        while True:
            self.outbox.heartbeat(active=self.authority().may_command)
            await asyncio.sleep(1.0)

    async def _watchdog(self) -> None:
        while True:
            now = self._clock()
            if self.watch.check(now):
                self.stats.link_losses += 1
                log.warning("autopilot heartbeat lost for > %.1f s: commanding stopped",
                            self.watch.timeout_s)
                self._link_lost.set()
            self._sync_identity(now)
            self.fence.tick(now)
            if self.watch.up:
                self.requests.ask_limits(now)
                if self.autopilot_limits.gave_up(now):
                    self._limits_unknown()
                self._re_request_streams(now)
            self.ident.report_link_rejects(self.link.stats.rejected, now)
            await asyncio.sleep(WATCHDOG_PERIOD_S)

    async def _resender(self) -> None:
        period = 1.0 / self.config.setpoints.bank_resend_hz
        hold_s = self.config.guidance.decision_period_s + self.config.setpoints.max_hold_s
        while True:
            sp = self.state.hold
            now = self._clock()
            if sp is None or not self.authority().may_command or now - sp.decided_at > hold_s:
                await asyncio.sleep(period)
                continue
            due = sp.sent_at + period
            if now < due:
                await asyncio.sleep(due - now)
                continue
            sp.resends += 1
            if sp.speed is not None and sp.speed_retry_due(self.state.speed_acks):
                self.outbox.change_speed(*sp.speed, force=True)  # unacknowledged: lost?
                sp.speed_retries += 1
                self.stats.speed_retries += 1
            self.outbox.attitude(sp.fields)
            sp.sent_at = now
            self.stats.resends += 1

    @property
    def vehicle_id(self) -> int | None:  # pinned, else the identity decision's
        return self.ident.vehicle_id

    def _sync_identity(self, now: float) -> None:
        """Follow the identity decision (a new vehicle resets the track)."""
        change = self.ident.update(now)
        if change is not None and change.stand_down:
            self.state.hold = None
        if change is not None and change.new_vehicle:
            self._early.clear()
            self._reset_track(0)
            self.watch = AutopilotWatch(self.config.mavlink.link_timeout_s)
        if self.ident.streams_due(now):
            self._request_streams()

    # -- routing ----------------------------------------------------------------------

    def _target(self) -> tuple[int, int]:
        return (self.vehicle_id or 0), self.config.mavlink.autopilot_component

    def dispatch(self, msg: Message) -> None:
        """Take one received message (bad input is counted, never raised), after the
        identity decision. Until the autopilot's first HEARTBEAT (mode, arming) the other
        messages wait in a short buffer, replayed in order after it: the first decision
        instant is not lost to a late heartbeat."""
        now = self._clock()
        self.ident.observe(msg, now)
        self._sync_identity(now)
        self._route(msg)

    def _route(self, msg: Message) -> None:
        if msg.name == "HEARTBEAT":
            self._guarded(self._on_heartbeat, msg)
            return
        if msg.name in PARAM_MESSAGES:  # a ground station's, from any system
            if self.params.handle(msg, self.vehicle_id):
                self.state.hold = None  # GUID_ENABLE=0: the forced roll stops at once
            return
        if msg.name in self.streams:
            self.requests.seen(msg, self.vehicle_id, self._autopilot_time())
        handler = self._handlers.get(msg.name)
        if handler is None:
            return
        if not self.watch.ever_seen:
            if len(self._early) >= MAX_EARLY:
                self._early.popleft()
                self.stats.reject("before_autopilot_overflow")
            self._early.append(msg)
            return
        mav = self.config.mavlink
        verdict = route(msg, Addressing(self.vehicle_id, mav.component_id,
                                        mav.autopilot_component,
                                        self.config.obstacles.adsb_receiver_sysids))
        if verdict is Route.HANDLE:
            self._guarded(handler, msg)
        elif verdict is Route.BEACON:
            self._guarded(self.beacon.handler(msg, self.vehicle_id), msg)
        else:
            self.stats.reject(verdict)

    def _guarded(self, handler: Callable[[Message], None], msg: Message) -> None:
        try:
            handler(msg)
        except ValueError as exc:
            self.stats.reject(str(exc).replace(" ", "_") or f"{msg.name.lower()}_bad")
        except (KeyError, TypeError, OverflowError):
            self.stats.reject(f"{msg.name.lower()}_malformed")

    def autopilot_now(self) -> float:
        """The latest autopilot time known (s), from the last accepted UAV state."""
        t = self._autopilot_time()
        return 0.0 if t is None else t

    # -- handlers ---------------------------------------------------------------------

    def _on_heartbeat(self, msg: Message) -> None:
        wrong = heartbeat_refusal(msg, self.vehicle_id)
        if wrong:
            self.stats.reject(wrong)
            return
        if not self.ident.current.usable:
            return  # the identity book has taken it into account
        if not reports_autopilot_state(msg, self.config.mavlink.autopilot_component):
            return  # another component of the vehicle (a camera, the radar, a relay)
        first = not self.watch.ever_seen
        if handlers.on_heartbeat(msg, self.watch, self._clock):  # the autopilot appeared
            self._link_up(first)
            early, self._early = self._early, deque()
            for m in early:
                self._route(m)
        if self.watch.stand_down:
            self.state.hold = None  # a failsafe or the fence: the forced roll stops at once

    def _link_up(self, first: bool) -> None:
        now = self._clock()
        if self.origin.frame is None:
            self.origin.start(now)
        if self.config.obstacles.use_fence and not self.fence.active:
            self.fence.start(now)
        self.outbox.forget_speed()  # a reconnect: the autopilot's airspeed may not be ours
        if first:
            log.info("autopilot %d/%d found", *self._target())
        else:
            log.warning("autopilot link restored")
            self.outbox.statustext("link restored", mc.MAV_SEVERITY_NOTICE)
        if self._policy is not None:
            self.report_policy(self._policy)
        self._request_streams()
        self.requests.ask_limits(now)  # at once: the first decision should know them

    def _request_streams(self) -> None:
        """Ask for the streams (a new connection or autopilot clock: the watch starts
        over), and HOME_POSITION while it has not come."""
        now = self._clock()
        self.requests.ask_streams(now, self._autopilot_time(), self.state.home is not None)

    def _re_request_streams(self, now: float) -> None:
        """The requests lost on the link, again (the watchdog's)."""
        self.requests.ask_again(now, self._autopilot_time(), self.state.home is not None)

    def _autopilot_time(self) -> float | None:
        last = self.history.latest
        return last.t_ms * 1e-3 if last is not None else None

    def _on_position(self, msg: Message) -> None:
        sample = handlers.on_position(msg, self.origin, self.config.mavlink.autopilot_component,
                                      self.stats, self._clock, self.refresh_fence)
        if sample is None or not self._in_clock_order(sample):
            return
        self.history.add(sample)
        self.beacon.on_autopilot(sample.t_ms, self._clock())
        self.radar.poke()
        self.trigger.offer(sample)

    def _in_clock_order(self, sample: StateSample) -> bool:
        """Whether ``sample`` goes on the autopilot clock: newer than the last, or the
        confirmed start of a restarted clock (then the track is reset)."""
        last = self.history.latest
        verdict = self._clock_order.judge(sample, last)
        if verdict is None:
            return True
        if isinstance(verdict, str):
            self.stats.reject(verdict)
            return False
        assert last is not None
        log.warning("autopilot clock restarted (%d -> %d ms): reboot? track reset",
                    last.t_ms, sample.t_ms)
        # Radar already stamped on the new clock is kept; the old clock's is not.
        self._reset_track((last.t_ms - CLOCK_RESET_MS) * 1000)
        self.stats.clock_resets += 1
        self.outbox.statustext("FAULT autopilot clock restarted: track reset",
                               mc.MAV_SEVERITY_WARNING)
        self._request_streams()  # a rebooted autopilot forgets SET_MESSAGE_INTERVAL
        for s in verdict.samples[:-1]:
            self.history.add(s)
        return True

    def _reset_track(self, radar_cut_us: int) -> None:
        """A new clock or a new vehicle: no track, no setpoint; radar before the cut goes."""
        self.history.clear()
        self.radar.restart(radar_cut_us)
        self.beacon.restart()
        self.zones.clear_live()
        self.state.hold = None
        self.outbox.forget_speed()
        self._epoch += 1
        self.trigger.restart()

    def refresh_fence(self) -> None:
        frame, radius = self.origin.frame, self.autopilot_limits.fence_radius
        if frame is None or (self.fence.items is None and radius is None):
            return
        home = None if self.state.home is None else frame.to_ned(*self.state.home)[:2]
        zones = boundary_zones(self.fence.items, frame,
                               self.config.obstacles.fence_danger_buffer_m, self.stats,
                               radius, home)
        self.zones.set_static(zones)
        log.info("fence in use: %s", boundary_summary(zones))
