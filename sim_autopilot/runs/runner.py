"""Runs the simulated ArduPlane: world + GUIDED mode machine + MAVLink endpoint.

Two clocks:

* **Real time** with a speedup X: simulated time runs X times faster than the wall
  clock; telemetry streams, the radar (every ``radar.period_s``) and the obstacle
  sensor (every decision period) follow simulated time
  (:meth:`~sim_autopilot.runs.schedule.DecisionSchedule.tick`).
* **Lockstep** (docs/mavlink.md, the software autopilot): for decision step k the sim publishes, at
  autopilot time ``k*T``, the radar measurements due, the zones in sensor range, the
  due streams and last ``GLOBAL_POSITION_INT`` (the companion decides on the position
  message), after a settle time (default 1 s wall) once the companion is first heard.
  It then holds simulated time until it receives a ``SET_ATTITUDE_TARGET``
  stamped with that ``time_boot_ms``, or a wall timeout (default 5 s, a missed
  decision), applies it and advances by T. The publishing order is the one
  :class:`~sim_autopilot.runs.schedule.DecisionSchedule` (shared with the in-process
  campaign), so both agree for one seed.

What the companion reports feeds the run summary (docs/conventions.md, Output schemas):
its policy from a ``STATUSTEXT`` ``"policy=<name>"`` (sent once at start), decision times
from ``NAMED_VALUE_FLOAT`` ``"dec_time"`` (seconds), and target estimates from
``FOLLOW_TARGET``, compared with the truth at their timestamps. Setpoints stamped
older than the newest one seen are dropped (``attitude_stale``) so a late re-send
cannot undo a decision.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.errors import ConfigError, GuidanceError
from companion.mavlink import constants as mc
from companion.mavlink.message import Message
from companion.mavlink.transports.base import Link
from companion.types import RadarMeasurement, Zone
from sim_autopilot.autopilot.modes import GuidedModeMachine
from sim_autopilot.mavlink.endpoint import SimEndpoint
from sim_autopilot.mavlink.reports import CompanionReports, TruthHistory
from sim_autopilot.runs.schedule import DecisionSchedule
from sim_autopilot.world.airframe import GuidedAirframe, mode_machine_for
from sim_autopilot.world.scenario import Scenario, load_scenario
from sim_autopilot.world.world import World

log = logging.getLogger(__name__)

#: 1 Hz. In real time on the simulated clock (as ArduPilot SITL: at --speedup X the
#: vehicle heartbeats X times a wall second), never slower than 1 Hz of wall time; in
#: lockstep, where simulated time is held while a decision is awaited, on the wall clock.
HEARTBEAT_PERIOD_S = 1.0
_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class RunOptions:
    """How to run: clock, pacing, timeouts and where to write results."""

    lockstep: bool = False
    speedup: float = 1.0
    decision_period: float = 1.0
    decision_timeout: float = 5.0
    connect_timeout: float = 60.0
    settle_time: float = 1.0
    physics_rate_hz: float = 50.0
    roll_time_constant: float = 0.0
    fence: bool = False
    summary_path: str | os.PathLike[str] | None = None
    wait_for_peer: bool = False  # real time: start the clock once the companion is heard

    def __post_init__(self) -> None:
        if not (self.speedup > 0 and self.decision_period > 0 and self.decision_timeout > 0):
            raise ConfigError("speedup, decision period and decision timeout must be > 0")
        if self.settle_time < 0 or self.connect_timeout <= 0:
            raise ConfigError("settle time must be >= 0 and the connect timeout > 0")
        if not (self.physics_rate_hz > 0 and self.roll_time_constant >= 0):
            raise ConfigError("physics rate must be > 0 and the roll time constant >= 0")


class _RecordingAirframe(GuidedAirframe):
    """The airframe, recording the target truth after every segment for the runner."""

    def __init__(self, world: World, modes: GuidedModeMachine, runner: SimRunner) -> None:
        super().__init__(world, modes)
        self._runner = runner

    def on_segment(self) -> None:
        self._runner._record_truth()

class _LockstepPublisher:
    """A decision step's data to the endpoint: the due streams go just before the
    position, and the position's stamp is the one the runner then waits for."""

    def __init__(self, runner: SimRunner) -> None:
        self._runner = runner
        self._endpoint = runner.endpoint

    def publish_radar(self, measurement: RadarMeasurement) -> None:
        self._endpoint.publish_radar(measurement)

    def publish_zones(self, zones: Sequence[Zone]) -> None:
        self._endpoint.publish_zones(zones)

    def publish_position(self) -> None:
        self._endpoint.poll_streams(skip=frozenset({mc.MSG_ID_GLOBAL_POSITION_INT}))
        self._runner.await_stamp(self._endpoint.time_boot_ms)
        self._endpoint.publish_position()


class SimRunner:
    """One run of the simulated autopilot over ``link`` (see the module docstring)."""

    def __init__(
        self, scenario: Scenario, seed: int, link: Link, options: RunOptions | None = None
    ) -> None:
        self.options = options or RunOptions()
        self.scenario = scenario
        self.seed = seed
        self.link = link
        self.world = World(scenario, seed, self.options.physics_rate_hz,
                           self.options.roll_time_constant)
        self.modes = mode_machine_for(self.world, scenario.uav.speed)
        self.airframe = _RecordingAirframe(self.world, self.modes, self)
        self.endpoint = SimEndpoint(link, self.world, self.modes, fence=self.options.fence)
        self.truth = TruthHistory()
        self.reports = CompanionReports(self.world, self.truth)
        self.max_airspeed_cmd = 0.0  # the largest GUIDED_CHANGE_SPEED airspeed received
        self.decisions_applied = 0
        self.decisions_missed = 0
        self.decisions_released = 0  # lockstep: decided without a bank (NAMED_VALUE no_cmd)
        self._awaited_stamp: int | None = None
        self._stamp_arrived = asyncio.Event()
        self._heard_companion = asyncio.Event()
        self._wall_start = 0.0
        self._record_truth()

    # -- top level ------------------------------------------------------------------

    async def run(self) -> dict[str, Any]:
        """Fly the scenario to its end; return (and write, if asked) the run summary."""
        self._wall_start = time.monotonic()
        tasks = [asyncio.create_task(self._receive_loop(), name="sim-rx"),
                 asyncio.create_task(self._heartbeat_loop(), name="sim-heartbeat")]
        try:
            if self.options.lockstep:
                await self._run_lockstep()
            else:
                await self._run_realtime()
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
        summary = self.summary()
        if self.options.summary_path is not None:
            write_summary(summary, self.options.summary_path)
        return summary

    def summary(self) -> dict[str, Any]:
        """The run summary (docs/conventions.md, Output schemas; NaN / infinity written as null)."""
        per_run = self.world.metrics.per_run()
        out: dict[str, Any] = {
            "scenario": self.scenario.name,
            "run": 0,
            "seed": self.seed,
            **per_run,
            "policy": self.reports.policy,
            "decisions_applied": self.decisions_applied,
            "decisions_missed": self.decisions_missed,
            "decisions_released": self.decisions_released,
            "estimates_received": self.reports.estimates_received,
            "commands_rejected": dict(sorted(self.modes.rejected.items())),
            "guided_timeouts": self.modes.guided_timeouts,
            "max_abs_bank_deg_applied": math.degrees(self.modes.max_abs_bank),
            "max_airspeed_cmd_mps": self.max_airspeed_cmd,  # GUIDED_CHANGE_SPEED received
            "sim_time_s": self.world.time,
            "wall_time_s": time.monotonic() - self._wall_start,
            "lockstep": self.options.lockstep,
            "link_rejected": dict(sorted(self.link.stats.rejected.items())),
        }
        return {k: _json_number(v) for k, v in out.items()}

    # -- clocks ---------------------------------------------------------------------

    async def _await_companion(self, needs: str) -> None:
        """Wait for the first MAVLink peer, then the settle time."""
        opts = self.options
        try:
            await asyncio.wait_for(self._heard_companion.wait(), opts.connect_timeout)
        except asyncio.TimeoutError:
            raise _NoCompanion(
                f"no MAVLink peer heard within {opts.connect_timeout:g} s; {needs} needs one"
            ) from None
        # Let the companion finish its start-up requests (home, fence, streams) first:
        # a position it cannot place yet (no origin) would cost step 0.
        await asyncio.sleep(opts.settle_time)

    async def _run_lockstep(self) -> None:
        opts = self.options
        await self._await_companion("lockstep")
        schedule = DecisionSchedule(self.world, opts.decision_period)
        out = _LockstepPublisher(self)
        for k, t in enumerate(schedule.instants()):
            schedule.publish(t, out)
            try:
                await asyncio.wait_for(self._stamp_arrived.wait(), opts.decision_timeout)
            except asyncio.TimeoutError:
                self.decisions_missed += 1
                log.info("step %d (t=%.3f s): no decision within %g s", k, t,
                         opts.decision_timeout)
            self._awaited_stamp = None
            self._advance_to(round(t + schedule.period, 9))
            await asyncio.sleep(0)

    def await_stamp(self, stamp_ms: int) -> None:
        """Lockstep: the decision stamped ``stamp_ms`` is the one to wait for."""
        self._awaited_stamp = stamp_ms
        self._stamp_arrived.clear()

    async def _run_realtime(self) -> None:
        opts = self.options
        if opts.wait_for_peer:  # a start independent of how fast the companion boots
            await self._await_companion("--wait-for-peer")
        loop = asyncio.get_running_loop()
        dt = 1.0 / opts.physics_rate_hz
        duration = self.scenario.duration_s
        schedule = DecisionSchedule(self.world, opts.decision_period)
        wall0 = loop.time()
        while True:
            sim_target = min(duration, (loop.time() - wall0) * opts.speedup)
            chunks = 0
            while True:
                now = self.world.time
                schedule.tick(self.endpoint)
                self.endpoint.poll_streams()
                if now >= sim_target - _EPS or now >= duration - _EPS:
                    break
                self._advance_to(min(round(now + dt, 9), duration))
                chunks += 1
                if chunks % 200 == 0:
                    await asyncio.sleep(0)  # let the receiver run at high speedups
            if self.world.time >= duration - _EPS:
                return
            await asyncio.sleep(min(0.01, dt / opts.speedup))

    def _advance_to(self, t_end: float) -> None:
        self.airframe.advance_to(t_end)

    def _record_truth(self) -> None:
        pos = self.world.target.position
        self.truth.record(self.world.time, float(pos[0]), float(pos[1]))

    # -- tasks ----------------------------------------------------------------------

    async def _receive_loop(self) -> None:
        while True:
            try:
                msg = await self.link.recv()
            except GuidanceError as exc:
                log.warning("link closed: %s", exc)
                return
            self._heard_companion.set()
            if msg.name == "COMMAND_INT" and msg.get("command") == mc.MAV_CMD_GUIDED_CHANGE_SPEED:
                self.max_airspeed_cmd = max(self.max_airspeed_cmd, float(msg.get("param2", 0.0)))
            if msg.name == "SET_ATTITUDE_TARGET":
                self._on_attitude_target(msg)
            else:
                if msg.name == "NAMED_VALUE_FLOAT" and \
                        str(msg.get("name", "")) == mc.NAMED_VALUE_NO_COMMAND:
                    self._on_no_command(int(msg.get("time_boot_ms", -1)))
                self.endpoint.handle(msg)
                self.reports.observe(msg)

    def _on_attitude_target(self, msg: Message) -> None:
        newest = self.endpoint.newest_setpoint_ms
        accepted = self.endpoint.apply_setpoint(msg)
        stamp = self.endpoint.setpoint_ms
        if stamp is None:  # dropped unread (the endpoint counted why)
            return
        fresh = stamp > newest
        if self.options.lockstep:
            if stamp == self._awaited_stamp and not self._stamp_arrived.is_set():
                self.decisions_applied += int(accepted)
                self._stamp_arrived.set()
        elif fresh and accepted:
            self.decisions_applied += 1
            self.airframe.apply_setpoint()

    def _on_no_command(self, stamp: int) -> None:
        """Lockstep: the decision of ``stamp`` is made and commands no bank (a release):
        simulated time goes on, the autopilot flying what it has."""
        if self.options.lockstep and stamp == self._awaited_stamp and \
                not self._stamp_arrived.is_set():
            self.decisions_released += 1
            self._stamp_arrived.set()

    async def _heartbeat_loop(self) -> None:
        opts = self.options
        period = HEARTBEAT_PERIOD_S / (1.0 if opts.lockstep else max(1.0, opts.speedup))
        while True:
            try:
                self.endpoint.send_heartbeat()
            except GuidanceError as exc:
                log.debug("heartbeat not sent: %s", exc)
            await asyncio.sleep(period)


class _NoCompanion(GuidanceError):
    """Lockstep could not start: nobody to step with."""


def _json_number(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_summary(summary: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """Write the summary as JSON (atomically: temp file then rename)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp")
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, target)


async def run_sim(
    scenario: Scenario | str | os.PathLike[str],
    seed: int,
    url: str,
    options: RunOptions | None = None,
    *,
    signing: Any = None,
    tlog_path: str | os.PathLike[str] | None = None,
    system_id: int = 1,
) -> dict[str, Any]:
    """Open ``url`` as the autopilot (``system_id``/1), fly ``scenario`` to its end.

    ``signing`` is a :class:`companion.mavlink.signing.SigningConfig` or None. Returns the
    run summary (also written to ``options.summary_path`` if given).
    """
    from companion.mavlink.transports import open_link

    opts = options or RunOptions()
    scn = scenario if isinstance(scenario, Scenario) else load_scenario(os.fspath(scenario))
    link = await open_link(url, system_id, mc.MAV_COMP_ID_AUTOPILOT1, signing=signing,
                           tlog_path=tlog_path)
    try:
        runner = SimRunner(scn, seed, link, opts)
        log.info("sim-autopilot: %s seed %d on %s (%s)", scn.name, seed, url,
                 "lockstep" if opts.lockstep else f"real time x{opts.speedup:g}")
        return await runner.run()
    finally:
        await link.close()
