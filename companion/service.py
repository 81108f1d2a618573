"""The asyncio companion service: a vehicle port wired to the decision loop.

The service takes any :class:`~companion.vehicle.port.VehiclePort`; :func:`run_companion`
(and :func:`mavlink_service`) hand it the MAVLink one (:mod:`companion.mavlink.connect`).
Two concerns run side by side: the port's own I/O (:meth:`VehiclePort.run`; over
MAVLink: reader, heartbeat, bank re-sender, watchdog) and the **decider**, the only
task that touches the decision step. It runs one decision per period T *on the
autopilot's clock*: the first UAV state whose time reaches the next instant k*T
triggers it; the decision waits briefly for a radar measurement due then, and
:class:`~companion.loop.DecisionLoop` fuses, decides (in a worker thread, so the link
never stalls) and commands. This order is what makes a lockstep MAVLink run agree
with the in-process campaign of the same seed.

The safety rules are written out once, in :mod:`companion.step`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Generic, TypeVar

from companion.config import FieldConfig
from companion.decision_log import DecisionLog, DecisionRecord
from companion.errors import ConfigError
from companion.guidance import GuidanceConfig
from companion.loop import DecisionLoop, DecisionSink
from companion.mavlink.connect import mavlink_vehicle, open_vehicle
from companion.mavlink.transports.base import Link
from companion.mavlink.vehicle import MavlinkVehicle
from companion.params import ParamTable, params_path
from companion.stats import ServiceStats
from companion.step import DecisionStep
from companion.types import Mode
from companion.vehicle.port import VehiclePort

log = logging.getLogger(__name__)

__all__ = ["CompanionRun", "CompanionService", "DecisionSink", "mavlink_service",
           "run_companion"]

PortT = TypeVar("PortT", bound=VehiclePort)


class CompanionService(Generic[PortT]):
    """The companion over one vehicle port: the port's tasks and the decider.

    ``params`` holds the field config with the GUID_* parameters (the port serves
    them, the decider applies their changes); ``stats`` are the counters the port and
    the decision step share.
    """

    def __init__(self, vehicle: PortT, params: ParamTable, stats: ServiceStats, *,
                 sinks: Sequence[DecisionSink] = ()) -> None:
        self.params = params
        config = params.config  # with the saved GUID_* parameters
        self.config = config
        self.stats = stats
        self._period_ms = round(config.guidance.decision_period_s * 1000.0)
        self._stop = asyncio.Event()
        self.vehicle = vehicle
        self._flown = config  # with the GUID_* parameters set since
        self.step = DecisionStep(self._guidance_config(config), stats=self.stats)
        self.loop = DecisionLoop(self.step, self.vehicle, sinks)

    @property
    def policy_name(self) -> str:
        return self.step.policy_name

    @property
    def mode(self) -> Mode | None:
        return self.loop.announcer.mode

    @property
    def last_record(self) -> DecisionRecord | None:
        return self.loop.last_record

    def stop(self) -> None:
        """Ask :meth:`run` to finish (safe from a signal handler)."""
        self._stop.set()

    async def run(self) -> None:
        """Run until :meth:`stop` (or a task fails: its error propagates)."""
        g = self.config.guidance
        log.info("companion starting: policy %s, T = %.3f s, H = %d", self.policy_name,
                 g.decision_period_s, g.horizon)
        self.vehicle.report_policy(self.policy_name)
        tasks = [asyncio.create_task(coro, name=f"companion-{name}") for name, coro in (
            ("vehicle", self.vehicle.run()), ("decider", self._decider()),
            ("link-monitor", self._link_monitor()))]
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
                     dict(self.vehicle.link_rejected()))

    async def _decider(self) -> None:
        """One decision per instant k*T of the autopilot clock (see the module docstring)."""
        epoch = self.vehicle.epoch
        while True:
            sample = await self.vehicle.next_decision_state()
            if self.vehicle.epoch != epoch:  # the autopilot rebooted: a new clock, no track
                epoch = self.vehicle.epoch
                self.step.reset()
            await self.vehicle.await_radar(sample.t_ms, self._period_ms)
            self._apply_params()
            changed = self.vehicle.take_limits_changed()  # the autopilot's, read at start
            notes = self.vehicle.take_notes()
            if changed or notes:
                self.step.reconfigure(self._guidance_config(self._flown),
                                      notes or ["autopilot limits applied"])
            await self.loop.cycle_async(sample)

    def _apply_params(self) -> None:
        """Parameters set since the last decision apply from this one (noted in its record)."""
        change = self.params.take_change()
        if change is None:
            return
        policy = self.step.policy_name
        self._flown = change.config
        self.step.reconfigure(self._guidance_config(change.config), change.notes)
        if self.step.policy_name != policy:
            self.vehicle.report_policy(self.step.policy_name)

    def _guidance_config(self, config: FieldConfig) -> GuidanceConfig:
        """``config``'s guidance with the vehicle limits within the autopilot's."""
        gc = config.guidance_config()
        return replace(gc, limits=self.vehicle.within_limits(gc.limits))

    async def _link_monitor(self) -> None:
        while True:
            await self.vehicle.wait_link_lost()
            self.loop.announcer.update(Mode.IDLE, "autopilot link lost")


def mavlink_service(config: FieldConfig, link: Link, *, sinks: Sequence[DecisionSink] = (),
                    clock: Callable[[], float] = time.monotonic,
                    params: ParamTable | None = None) -> CompanionService[MavlinkVehicle]:
    """The service over an open MAVLink ``link`` (GUID_* parameters from ``params``,
    default: ``config``'s, not persisted)."""
    params = params if params is not None else ParamTable(config)
    stats = ServiceStats()
    return CompanionService(mavlink_vehicle(params, link, stats, clock=clock), params, stats,
                            sinks=sinks)


@dataclass(frozen=True, slots=True)
class CompanionRun:
    """What a finished run leaves behind: its counters and its log directory."""

    stats: ServiceStats
    log_dir: Path | None
    decisions_path: Path | None


async def run_companion(config: FieldConfig, *, sinks: Sequence[DecisionSink] = (),
                        stop: asyncio.Event | None = None, install_signals: bool = True,
                        params_file: Path | None = None) -> CompanionRun:
    """Open the configured link (signing, tlog), run the service until stopped, clean up.

    GUID_* parameters persist in ``params_file`` (default: ``params.yaml`` in the log
    directory), applied at start.

    SIGINT / SIGTERM (when ``install_signals``) or ``stop`` end the run: the tasks are
    cancelled, the decision log flushed and closed, the link closed.
    """
    from companion.mavlink.signing import SigningConfig
    from companion.mavlink.transports import parse_url

    mav = config.mavlink
    if mav.url is None:
        raise ConfigError("required (give --mavlink URL or mavlink.url)", key="mavlink.url")
    parse_url(mav.url)  # a malformed URL is bad input: fail before creating any log
    params = ParamTable.open(config, params_file or params_path(None, config.logging.dir))
    config = params.config
    signing = None
    if mav.signing.key_file is not None:
        signing = SigningConfig.from_key_file(mav.signing.key_file, mav.signing.require)
    if config.guidance.solver == "compiled":
        from companion.maths.kernels import warm_up

        warm_up()  # compiled or loaded before the link opens: never a stall of its reads
    dlog = DecisionLog(config.logging.dir, decisions=config.logging.decisions)
    tlog = dlog.tlog_path if config.logging.tlog else None
    stats = ServiceStats()
    try:
        vehicle = await open_vehicle(params, stats, signing=signing, tlog_path=tlog)
    except BaseException:
        dlog.close()
        raise
    service = CompanionService(vehicle, params, stats, sinks=(dlog, *sinks))
    loop = asyncio.get_running_loop()
    installed: list[signal.Signals] = []
    if install_signals:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, service.stop)
                installed.append(sig)
    watcher = asyncio.create_task(_relay_stop(stop, service.stop)) if stop is not None else None
    try:
        await service.run()
    finally:
        if watcher is not None:
            watcher.cancel()
        for sig in installed:
            loop.remove_signal_handler(sig)
        dlog.close()
        await vehicle.close()
    return CompanionRun(service.stats, dlog.run_dir, dlog.decisions_path)


async def _relay_stop(stop: asyncio.Event, halt: Callable[[], None]) -> None:
    await stop.wait()
    halt()
