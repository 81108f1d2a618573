"""The decision loop: one :class:`~companion.step.DecisionStep` driven over a vehicle port.

The service (asyncio, MAVLink) and the in-process campaign (synchronous, the simulated
world) both run their decisions through :class:`DecisionLoop`, so the order of what
is fused, decided, commanded and reported is written once:

prepare (the port's snapshot and the radar due) -> step -> emit: mode announcement,
fault report, target estimate, decision values, then airspeed before bank (as
ArduPlane wants the speed of the turn first), then the decision sinks.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Sequence
from typing import Protocol

from companion.decision_log import DecisionRecord
from companion.step import DecisionStep, StepResult
from companion.types import Mode
from companion.vehicle.fixes import Fix
from companion.vehicle.history import StateSample
from companion.vehicle.port import Severity, Snapshot, VehiclePort

log = logging.getLogger(__name__)

__all__ = ["DecisionLoop", "DecisionSink", "ModeAnnouncer"]


class DecisionSink(Protocol):
    """Something told about every decision (the decision log, the status line)."""

    def __call__(self, record: DecisionRecord, /) -> None: ...


class ModeAnnouncer:
    """Announces mode changes (TRACK / AVOID / COAST / IDLE) by STATUSTEXT, and so in the
    info log, once they are settled.

    A change is announced at once, except leaving AVOID: that waits until the mode has
    been out of AVOID for ``settle`` consecutive updates (decisions), so an avoidance
    that flickers on and off is announced once, and its end once. IDLE (nothing
    commanded) is always announced at once, as is a new reason within a mode (at INFO
    severity; a new mode at NOTICE). ``mode`` and ``reason`` are the latest given;
    ``changes`` counts the changes of the given mode (the first one included), settled
    or not: the switching itself.
    """

    def __init__(self, port: VehiclePort, settle: int = 3) -> None:
        self._port = port
        self.settle = settle
        self.mode: Mode | None = None
        self.reason = ""
        self.changes = 0
        self.announced: tuple[Mode, str] | None = None
        self._out_of_avoid = 0

    def update(self, mode: Mode, reason: str = "") -> bool:
        """Take the mode of this update; True if a status line was sent."""
        self.changes += int(mode != self.mode)
        self.mode, self.reason = mode, reason
        last = self.announced
        if last == (mode, reason):
            self._out_of_avoid = 0
            return False
        if last is not None and last[0] == Mode.AVOID and mode not in (Mode.AVOID, Mode.IDLE):
            self._out_of_avoid += 1
            if self._out_of_avoid < self.settle:
                return False
        self._out_of_avoid = 0
        changed = last is None or mode != last[0]
        self.announced = (mode, reason)
        text = f"{mode.value}: {reason}" if reason else mode.value
        self._port.report_status(text, Severity.NOTICE if changed else Severity.INFO)
        return True


class DecisionLoop:
    """Prepare, step and emit on one port; the sinks see every record."""

    def __init__(self, step: DecisionStep, port: VehiclePort,
                 sinks: Sequence[DecisionSink] = ()) -> None:
        self.step = step
        self.port = port
        self.announcer = ModeAnnouncer(port)
        self.last_record: DecisionRecord | None = None
        self._sinks = tuple(sinks)
        self._fault: str | None = None

    def prepare(self, sample: StateSample) -> tuple[Snapshot, Sequence[Fix]]:
        """The port's view at ``sample`` and the radar (and beacon) fixes due by then."""
        return self.port.snapshot(sample), self.port.take_radar(sample.t_ms * 1000)

    def cycle(self, sample: StateSample) -> DecisionRecord:
        """One decision, synchronously (the in-process path)."""
        snapshot, fixes = self.prepare(sample)
        return self.emit(self.step(snapshot, fixes))

    async def cycle_async(self, sample: StateSample) -> DecisionRecord:
        """One decision with the policy in a worker thread, so the link never stalls; the
        authority is read again once the policy is done."""
        snapshot, fixes = self.prepare(sample)
        self.step.fuse(fixes)
        proposal = await asyncio.to_thread(self.step.decide, snapshot)
        return self.emit(self.step.conclude(proposal, self.port.authority()))

    def emit(self, result: StepResult) -> DecisionRecord:
        """Send what ``result`` says, in the one order, and tell the sinks."""
        port = self.port
        record = result.record
        stamp = round(record.time * 1000.0)
        if result.fault is not None:
            if result.fault != self._fault:
                self._fault = result.fault
                port.report_status(f"FAULT {result.fault}", Severity.ERROR)
        elif not result.lost:
            self._fault = None
        self.announcer.update(result.mode, result.reason)
        if result.estimate is not None:
            port.report_estimate(result.estimate, stamp)
        port.report_decision(record.decision_time_s, record.info_gain, stamp)
        if result.command is not None:
            port.set_airspeed(result.command.airspeed, result.command.ramp)
            port.set_bank(result.command.bank, stamp)
            self.step.commanded()
        else:
            port.release()
        if result.reposition is not None:
            port.reposition(*result.reposition)
        if result.command is None:
            port.report_no_command(stamp)  # last: a lockstep sim advances on it
        self.last_record = record
        for sink in self._sinks:
            try:
                sink(record)
            except Exception:  # a broken display or log must not stop the flying
                log.exception("decision sink %r failed", sink)
        return record
