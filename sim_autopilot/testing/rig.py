"""The whole loop behind the fault proxy: the sim and the companion as processes.

:class:`Rig` starts the sim autopilot and the companion as real processes with a
:class:`~sim_autopilot.testing.faultproxy.FaultProxy` between them; the fault cases built
on it (:func:`run_network`, :func:`run_link_loss`, :func:`run_radar_silence`,
:func:`run_companion_kill`, :func:`run_clock_restart`) each return an :class:`Outcome`
(the sim's run summary, the proxy's counters and record, the companion's decision
logs). ``tests/system/test_faults.py`` and ``benchmarks/fault_matrix.py`` run them.
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

from companion.demo import free_udp_port, scenario_overrides
from companion.mavlink import constants as mc
from companion.mavlink.message import Message
from sim_autopilot.testing.faultproxy import (
    DIRECTIONS,
    TO_CLIENT,
    TO_SERVER,
    ClockRestart,
    FaultProxy,
    Faults,
    Wire,
    radar_silence,
)
from sim_autopilot.testing.processes import LOCALHOST, child_env, scenario_file, write_field_config

__all__ = ["NETWORK_CLOCK", "Clock", "Outcome", "Rig", "both",
           "first", "run_clock_restart", "run_companion_kill", "run_link_loss", "run_network",
           "run_radar_silence"]


@dataclass(frozen=True, slots=True)
class Clock:
    """How the sim runs: lockstep (with its decision timeout) or real time at a speedup."""

    lockstep: bool = True
    decision_timeout_s: float = 5.0
    speedup: float = 5.0

    def args(self) -> list[str]:
        if self.lockstep:
            return ["--lockstep", "--decision-timeout", f"{self.decision_timeout_s:g}"]
        # Real time starts once the companion is heard, as lockstep does, so runs do
        # not differ by how fast the companion process happened to boot.
        return ["--speedup", f"{self.speedup:g}", "--wait-for-peer"]

    def companion_overrides(self) -> dict[str, Any]:
        """Real time at speedup X: the companion's wall-clock timings divided by X
        (link timeout 3 s, re-sends 10 Hz, hold 2.5 s of simulated time), so the run
        is a 1x flight played X times faster, the decision's compute time apart."""
        if self.lockstep:
            return {}
        x = self.speedup
        return {"mavlink.link_timeout_s": 3.0 / x, "setpoints.max_hold_s": 2.5 / x,
                "setpoints.bank_resend_hz": min(50.0, 10.0 * x)}

    def describe(self) -> str:
        return (f"lockstep (timeout {self.decision_timeout_s:g} s)" if self.lockstep
                else f"real time x{self.speedup:g}")


class Rig:
    """The sim autopilot and the companion as processes, with a :class:`FaultProxy`
    between them. Use as ``async with Rig(...) as rig:``; every process is killed on
    exit if still running."""

    def __init__(self, workdir: Path, *, scenario: str = "reference",
                 duration_s: float | None = None, seed: int = 1, clock: Clock = Clock(),
                 policy: str = "hierarchical", companion: dict[str, Any] | None = None,
                 to_server: Faults | None = None, to_client: Faults | None = None,
                 proxy_seed: int = 0, record: bool = True,
                 companion_args: Sequence[str] = ()) -> None:
        self.dir = workdir
        self.dir.mkdir(parents=True, exist_ok=True)
        self.scenario_path, self.scenario = scenario_file(self.dir, scenario, duration_s)
        self.seed = seed
        self.clock = clock
        self.sim_port = free_udp_port()
        self.proxy = FaultProxy((LOCALHOST, self.sim_port), to_server=to_server,
                                to_client=to_client, seed=proxy_seed, record=record)
        self.overrides = {**scenario_overrides(self.scenario), "guidance.policy": policy,
                          **clock.companion_overrides(), **(companion or {})}
        self.config_path = write_field_config(self.dir / "field.yaml", self.overrides)
        self.summary_path = self.dir / "summary.json"
        self.companion_args = list(companion_args)
        self.sim: asyncio.subprocess.Process | None = None
        self.companions: list[asyncio.subprocess.Process] = []
        self._logs: list[IO[bytes]] = []
        self.t_start = 0.0

    async def __aenter__(self) -> Rig:
        await self.proxy.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def _spawn(self, args: list[str], log_name: str) -> asyncio.subprocess.Process:
        log = open(self.dir / log_name, "ab")  # noqa: SIM115 - closed in stop()
        self._logs.append(log)
        return await asyncio.create_subprocess_exec(
            sys.executable, *args, stdin=asyncio.subprocess.DEVNULL, stdout=log,
            stderr=asyncio.subprocess.STDOUT, env=child_env(), cwd=self.dir)

    async def start_sim(self) -> None:
        self.t_start = time.monotonic()
        self.sim = await self._spawn(
            ["-m", "sim_autopilot", "--mavlink", f"udpin:{LOCALHOST}:{self.sim_port}",
             "--scenario", str(self.scenario_path), "--seed", str(self.seed),
             "--summary", str(self.summary_path), *self.clock.args()], "sim.log")

    async def start_companion(self) -> asyncio.subprocess.Process:
        n = len(self.companions)
        proc = await self._spawn(
            ["-m", "companion", "--mavlink", f"udpout:{LOCALHOST}:{self.proxy.port}",
             "--config", str(self.config_path), "--log-dir", str(self.dir / f"logs{n}"),
             *self.companion_args],
            f"companion{n}.log")
        self.companions.append(proc)
        return proc

    async def start(self) -> None:
        await self.start_sim()
        await self.start_companion()

    def kill_companion(self) -> None:
        """SIGKILL the running companion (the newest one)."""
        proc = self.companions[-1]
        if proc.returncode is None:
            proc.kill()

    async def wait_sim(self, timeout: float) -> dict[str, Any]:
        """Wait for the sim to finish; its run summary."""
        assert self.sim is not None
        try:
            code = await asyncio.wait_for(self.sim.wait(), timeout)
        except asyncio.TimeoutError:
            raise AssertionError(f"sim did not finish within {timeout:g} s:\n"
                                 + self.log_tail("sim.log")) from None
        if code != 0:
            raise AssertionError(f"sim exited {code}:\n" + self.log_tail("sim.log"))
        return dict(json.loads(self.summary_path.read_text()))

    async def stop_companion(self, timeout: float = 15.0) -> int | None:
        """SIGTERM the newest companion; its exit code."""
        proc = self.companions[-1]
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.terminate()
            try:
                await asyncio.wait_for(proc.wait(), timeout)
            except asyncio.TimeoutError:
                proc.kill()
                await proc.wait()
        return proc.returncode

    async def stop(self) -> None:
        for proc in (*self.companions, self.sim):
            if proc is not None and proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()
        await self.proxy.close()
        for f in self._logs:
            f.close()
        self._logs.clear()

    def log_tail(self, name: str, lines: int = 40) -> str:
        path = self.dir / name
        if not path.exists():
            return ""
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    def decisions(self, index: int = 0) -> list[dict[str, Any]]:
        """The decision log of companion ``index`` (0 = the first one started)."""
        runs = sorted((self.dir / f"logs{index}").glob("*/decisions.jsonl"))
        if not runs:
            return []
        return [json.loads(line) for line in runs[-1].read_text().splitlines() if line.strip()]

    # -- reading the proxy record ---------------------------------------------------

    def messages(self, direction: str, msg_id: int, *, session: int | None = None,
                 delivered: bool | None = True) -> list[tuple[float, Message]]:
        """(proxy time, decoded message) of the recorded datagrams."""
        out = []
        for p in self.proxy.where(direction, msg_id, session, delivered):
            msg = _WIRE.decode(p.data)
            if msg is not None:
                out.append((p.t, msg))
        return out

    def statustexts(self, *, session: int | None = None, delivered: bool | None = True
                    ) -> list[tuple[float, str]]:
        texts = self.messages(TO_SERVER, mc.MSG_ID_STATUSTEXT, session=session,
                              delivered=delivered)
        return [(t, str(m["text"])) for t, m in texts]

    def sim_clock(self) -> Callable[[float], float]:
        """Proxy time -> sim time (s), from the GLOBAL_POSITION_INT stream (any session)."""
        pts = [(t, int(m["time_boot_ms"]) * 1e-3) for t, m in
               self.messages(TO_CLIENT, mc.MSG_ID_GLOBAL_POSITION_INT, delivered=None)]
        ts = [t for t, _ in pts]

        def at(t: float) -> float:
            i = bisect.bisect_right(ts, t)
            return pts[i - 1][1] if i > 0 else 0.0
        return at


_WIRE = Wire()


# -- the fault cases ----------------------------------------------------------------------


@dataclass(slots=True)
class Outcome:
    """What one fault case produced."""

    name: str
    clock: Clock
    summary: dict[str, Any] | None
    completed: bool
    wall_s: float
    notes: list[str] = field(default_factory=list)
    proxy: dict[str, dict[str, Any]] = field(default_factory=dict)
    rig: Rig | None = None
    checks: dict[str, Any] = field(default_factory=dict)

    def finished(self) -> tuple[Rig, dict[str, Any]]:
        """The rig and the sim's summary (the case must have run to its end)."""
        assert self.rig is not None and self.summary is not None, self.name
        return self.rig, self.summary

    @property
    def nofly(self) -> int | None:
        return None if self.summary is None else int(self.summary["nofly_waypoints"])

    @property
    def error_m(self) -> float | None:
        if self.summary is None or self.summary.get("mean_distance_error_m") is None:
            return None
        return float(self.summary["mean_distance_error_m"])

    def decisions_missed(self, steps: int) -> int | None:
        """Lockstep: the sim's count; real time: decision instants without a fresh
        setpoint applied (steps - decisions_applied)."""
        if self.summary is None:
            return None
        if self.clock.lockstep:
            return int(self.summary["decisions_missed"])
        return max(0, steps - int(self.summary["decisions_applied"]))

    @property
    def rejected(self) -> int | None:
        if self.summary is None:
            return None
        return sum(int(v) for v in self.summary["commands_rejected"].values())


def both(faults: Faults) -> dict[str, Faults]:
    """The same faults (independent copies) in both directions."""
    return {d: replace(faults, blackouts=list(faults.blackouts)) for d in DIRECTIONS}


#: The clock the network faults are run on. Real time, because lockstep distorts
#: them: simulated time is held while a decision is awaited, so a position lost costs
#: a whole decision (a 10 Hz stream costs 0.1 s) and 200 ms of wall-clock jitter
#: delays a radar report or a speed command by several decision periods. At speedup
#: X the proxy's jitter and the companion's wall-clock timings are divided by X.
NETWORK_CLOCK = Clock(lockstep=False, speedup=5.0)


def _outcome(name: str, rig: Rig, summary: dict[str, Any] | None, t0: float) -> Outcome:
    return Outcome(name, rig.clock, summary, summary is not None, time.monotonic() - t0,
                   proxy={d: c.as_dict() for d, c in rig.proxy.counters.items()}, rig=rig)


def _budget(rig: Rig) -> float:
    """Wall seconds the sim may take (generously)."""
    sim_s = rig.scenario.duration_s
    c = rig.clock
    return 60 + (sim_s * (c.decision_timeout_s + 0.5) if c.lockstep else sim_s / c.speedup)


async def run_network(workdir: Path, faults: Faults | None, *, duration_s: float | None = None,
                      seed: int = 1, scenario: str = "reference", proxy_seed: int = 0,
                      clock: Clock = NETWORK_CLOCK,
                      name: str = "network", policy: str = "hierarchical") -> Outcome:
    """A whole run with ``faults`` in both directions (None: a clean run).

    In real time at speedup X the jitter and the reorder hold (times) are applied in
    simulated time, i.e. divided by X, as the companion's wall-clock timings are.
    """
    dirs: dict[str, Faults] = {}
    if faults is not None:
        scale = 1.0 if clock.lockstep else 1.0 / clock.speedup
        dirs = both(replace(faults, jitter_s=faults.jitter_s * scale,
                            reorder_hold_s=faults.reorder_hold_s * scale))
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed, clock=clock,
                   policy=policy, proxy_seed=proxy_seed, to_server=dirs.get(TO_SERVER),
                   to_client=dirs.get(TO_CLIENT)) as rig:
        await rig.start()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        return _outcome(name, rig, summary, t0)


async def _await(rig: Rig, pred: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}\n" + rig.log_tail("sim.log"))
        if rig.sim is not None and rig.sim.returncode is not None:
            raise AssertionError(f"sim ended while waiting for {what}")
        await asyncio.sleep(0.02)


def _sim_time_now(rig: Rig) -> float:
    pkts = rig.proxy.where(TO_CLIENT, mc.MSG_ID_GLOBAL_POSITION_INT, delivered=None)
    msg = _WIRE.decode(pkts[-1].data) if pkts else None
    return int(msg["time_boot_ms"]) * 1e-3 if msg is not None else 0.0


async def _until_sim_time(rig: Rig, t_s: float) -> None:
    await _await(rig, lambda: _sim_time_now(rig) >= t_s, 60, f"sim time {t_s:g} s")


async def run_link_loss(workdir: Path, *, at_s: float = 15.0, blackout_s: float = 8.0,
                        clock: Clock = NETWORK_CLOCK, duration_s: float | None = 60.0,
                        seed: int = 1, scenario: str = "reference") -> Outcome:
    """Real time: both directions black out at sim time ``at_s`` for ``blackout_s``
    seconds of simulated time (no heartbeat for longer than the 3 s link timeout)."""
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock) as rig:
        await rig.start()
        await _until_sim_time(rig, at_s)
        wall = blackout_s / (1.0 if clock.lockstep else clock.speedup)
        window = rig.proxy.block("both", wall)
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome(f"autopilot link lost {blackout_s:g} s", rig, summary, t0)
        out.checks["blackout"] = (window.start_s, window.end_s)
        return out


async def run_radar_silence(workdir: Path, *, start_s: float = 15.0, end_s: float = 35.0,
                            duration_s: float | None = 50.0, seed: int = 1,
                            scenario: str = "reference", clock: Clock | None = None) -> Outcome:
    """Every radar measurement stamped in [start_s, end_s) of sim time is dropped
    (lockstep by default: the window is defined on the autopilot clock anyway)."""
    clock = clock or Clock(lockstep=True, decision_timeout_s=2.0)
    t0 = time.monotonic()
    down = Faults(drop=radar_silence(start_s, end_s))
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock, to_client=down) as rig:
        await rig.start()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome(f"radar silent {end_s - start_s:g} s", rig, summary, t0)
        out.checks["silence"] = (start_s, end_s)
        return out


async def run_companion_kill(workdir: Path, *, kill_at_s: float = 15.0,
                             dead_for_s: float = 6.0, clock: Clock = NETWORK_CLOCK,
                             duration_s: float | None = 60.0, seed: int = 1,
                             scenario: str = "reference") -> Outcome:
    """Real time: SIGKILL the companion at sim time ``kill_at_s``; ``dead_for_s`` sim
    seconds later start a new one with the same URL (so from a new source port)."""
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock) as rig:
        await rig.start()
        await _until_sim_time(rig, kill_at_s)
        rig.kill_companion()
        t_kill = rig.proxy.now()
        await rig.companions[0].wait()
        await asyncio.sleep(dead_for_s / (1.0 if clock.lockstep else clock.speedup))
        await rig.start_companion()
        t_restart = rig.proxy.now()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome("companion SIGKILL, restarted", rig, summary, t0)
        out.checks.update(t_kill=t_kill, t_restart=t_restart)
        return out


async def run_clock_restart(workdir: Path, *, at_s: float = 20.0,
                            duration_s: float | None = 50.0, seed: int = 1,
                            scenario: str = "reference", clock: Clock | None = None) -> Outcome:
    """The autopilot's clock restarts near 0 at sim time ``at_s`` (a reboot as the
    companion sees it; the proxy maps the companion's stamps back for the sim)."""
    clock = clock or Clock(lockstep=True, decision_timeout_s=1.0)
    restart = ClockRestart(at_s)
    t0 = time.monotonic()
    async with Rig(workdir, scenario=scenario, duration_s=duration_s, seed=seed,
                   clock=clock, to_client=Faults(rewrite=restart.down),
                   to_server=Faults(rewrite=restart.up)) as rig:
        await rig.start()
        summary = await rig.wait_sim(timeout=_budget(rig))
        await rig.stop_companion()
        out = _outcome("autopilot clock restart", rig, summary, t0)
        out.checks.update(at_s=at_s, offset_ms=restart.offset_ms)
        return out


def first(items: Sequence[tuple[float, Any]], pred: Callable[[Any], bool] = lambda m: True,
          after: float = -math.inf) -> tuple[float, Any] | None:
    """The first (t, msg) after ``after`` satisfying ``pred``."""
    for t, m in items:
        if t > after and pred(m):
            return t, m
    return None
