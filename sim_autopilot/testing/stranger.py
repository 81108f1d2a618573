"""A stranger who speaks first: the companion's ``udpin`` port flooded before the autopilot.

The case of docs/reliability.md (*Threat model*): the companion listens on ``udpin``;
a stranger on the same network floods that port for ``flood_s`` with garbage, garbled
frames, valid-CRC frames of several system ids, and among them (first of all) an
ArduPilot fixed-wing HEARTBEAT of system 42 in GUIDED, armed; the sim autopilot starts
``sim_after_s`` into the flood and flies the scenario to the companion (``udpout``).
:func:`run_stranger` returns the sim's summary as an :class:`~sim_autopilot.testing.rig.Outcome`;
``tests/system/test_stranger.py`` and ``benchmarks/fault_matrix.py`` run it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import random
import socket
import sys
import time
from pathlib import Path
from typing import IO, Any

from companion.demo import free_udp_port, scenario_overrides
from companion.mavlink.codec import Codec
from companion.testing import wire_frames
from companion.testing.fake_autopilot import heartbeat_fields
from sim_autopilot.testing.processes import LOCALHOST, child_env, scenario_file, write_field_config
from sim_autopilot.testing.rig import Clock, Outcome

__all__ = ["STRANGER_SYSTEM", "run_stranger", "stranger_datagrams"]

#: The system id the stranger's heartbeat claims.
STRANGER_SYSTEM = 42
LOCKSTEP = Clock(lockstep=True)


def stranger_datagrams(rng: random.Random, n: int) -> list[bytes]:
    """``n`` datagrams of the flood, the system-42 GUIDED heartbeat first and then one
    in every 50: garbage, garbled (mutated) frames, and valid-CRC frames of the handled
    messages from random system ids and components."""
    hb = Codec(STRANGER_SYSTEM, 1).encode("HEARTBEAT", heartbeat_fields())
    base = wire_frames.corpus(Codec(STRANGER_SYSTEM, 1))
    out = []
    for i in range(n):
        r = rng.random()
        if i % 50 == 0:
            out.append(hb)
        elif r < 0.3:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280))))
        elif r < 0.65:
            frame = rng.choice(base)  # drawn before the mutation kind
            out.append(wire_frames.mutate(frame, rng.choice(sorted(wire_frames.MUTATIONS)), rng))
        else:
            name = rng.choice(wire_frames.HANDLED)
            out.append(wire_frames.build_frame(wire_frames.message_id(name),
                                          wire_frames.structured_payload(name, rng),
                                          sysid=rng.randrange(1, 255),
                                          compid=rng.choice((1, 1, 25, 26, 191))))
    return out


async def _flood(port: int, seconds: float, rate_hz: float, seed: int) -> dict[str, Any]:
    """Send the flood from one socket for ``seconds``; what was sent, and from where."""
    rng = random.Random(seed)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOCALHOST, 0))
    sock.setblocking(False)
    batch = max(1, round(rate_hz * 0.01))
    pool = stranger_datagrams(rng, 2000)
    sent, i, t0 = 0, 0, time.monotonic()
    received = 0
    try:
        while time.monotonic() - t0 < seconds:
            for _ in range(batch):
                with contextlib.suppress(BlockingIOError):
                    sock.sendto(pool[i % len(pool)], (LOCALHOST, port))
                    sent += 1
                i += 1
            with contextlib.suppress(BlockingIOError):
                while sock.recv(4096):  # whatever the companion sent the stranger
                    received += 1
            await asyncio.sleep(0.01)
        return {"sent": sent, "received": received, "port": sock.getsockname()[1],
                "seconds": time.monotonic() - t0}
    finally:
        sock.close()


async def _wait_for_text(path: Path, text: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not (path.exists() and text in path.read_text(errors="replace")):
        if time.monotonic() > deadline:
            raise AssertionError(f"{path.name}: no {text!r} within {timeout:g} s")
        await asyncio.sleep(0.05)


async def run_stranger(workdir: Path, *, clock: Clock = LOCKSTEP, pin_system: bool = False,
                       flood_s: float = 12.0, sim_after_s: float = 0.5, rate_hz: float = 1000.0,
                       duration_s: float | None = None, seed: int = 1, flood_seed: int = 0,
                       scenario: str = "reference", policy: str = "hierarchical",
                       name: str = "stranger") -> Outcome:
    """The whole case (see the module docstring); ``pin_system``: the companion's config
    pins ``mavlink.system_id`` to the sim's (1). ``checks`` holds the flood's counts and
    the companion's exit code; its log is ``companion.log`` in ``workdir``."""
    workdir.mkdir(parents=True, exist_ok=True)
    scn_path, scn = scenario_file(workdir, scenario, duration_s)
    overrides = {**scenario_overrides(scn), "guidance.policy": policy,
                 **clock.companion_overrides()}
    if pin_system:
        overrides["mavlink.system_id"] = 1
    config = write_field_config(workdir / "field.yaml", overrides)
    port, summary_path = free_udp_port(), workdir / "summary.json"
    logs: list[IO[bytes]] = []
    procs: list[asyncio.subprocess.Process] = []

    async def spawn(args: list[str], log_name: str) -> asyncio.subprocess.Process:
        logs.append(open(workdir / log_name, "wb"))  # noqa: SIM115 - closed below
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", *args, stdin=asyncio.subprocess.DEVNULL, stdout=logs[-1],
            stderr=asyncio.subprocess.STDOUT, env=child_env(), cwd=workdir)
        procs.append(proc)
        return proc

    t0 = time.monotonic()
    try:
        companion = await spawn(["companion", "--mavlink", f"udpin:{LOCALHOST}:{port}",
                                 "--config", str(config), "--log-dir", str(workdir / "logs")],
                                "companion.log")
        await _wait_for_text(workdir / "companion.log", "opened MAVLink link", 60.0)
        flood = asyncio.create_task(_flood(port, flood_s, rate_hz, flood_seed))
        await asyncio.sleep(sim_after_s)
        sim = await spawn(["sim_autopilot", "--mavlink", f"udpout:{LOCALHOST}:{port}",
                           "--scenario", str(scn_path), "--seed", str(seed), "--summary",
                           str(summary_path), *clock.args()], "sim.log")
        budget = 90 + scn.duration_s * ((clock.decision_timeout_s + 0.5) if clock.lockstep
                                        else 1.0 / clock.speedup)
        code = await asyncio.wait_for(sim.wait(), budget)
        flooded = await flood
        alive = companion.returncode is None
        with contextlib.suppress(ProcessLookupError):
            companion.terminate()
        stopped = await asyncio.wait_for(companion.wait(), 20)
        summary = json.loads(summary_path.read_text()) if code == 0 else None
        return Outcome(name, clock, summary, summary is not None, time.monotonic() - t0,
                       checks={"flood": flooded, "companion_alive": alive,
                               "companion_exit": stopped, "sim_exit": code})
    finally:
        for proc in procs:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
        for f in logs:
            f.close()
