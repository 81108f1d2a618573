"""The sim autopilot and the companion as real processes on 127.0.0.1.

:class:`ProcessLoop` starts the pair (the sim on ``udpin``, the companion on ``udpout``
of one free port) with their logs, the run summary and the field config in one
directory; :func:`child_env`, :func:`scenario_file` and :func:`write_field_config`
serve anything else that starts them.
"""

from __future__ import annotations

import asyncio
import json
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import yaml

import companion
from companion.config import nested_overrides
from companion.demo import (
    DemoOptions,
    DemoResult,
    free_udp_port,
    run_demo,
    scenario_overrides,
    sim_command,
)
from companion.testing.site import short_scenario

__all__ = ["LOCALHOST", "ProcessLoop", "child_env", "scenario_file", "write_field_config"]

LOCALHOST = "127.0.0.1"
#: The directory holding the ``companion`` package (a source checkout's root).
_PACKAGE_ROOT = str(Path(companion.__file__).resolve().parent.parent)


def child_env() -> dict[str, str]:
    """This process's environment with the package's root first on PYTHONPATH."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (_PACKAGE_ROOT, env.get("PYTHONPATH")) if p)
    return env


def scenario_file(directory: Path, name: str = "reference", duration_s: float | None = None
                  ) -> tuple[Path, Any]:
    """Write scenario ``name`` (bundled or a file; optionally shortened) as YAML in
    ``directory``; (path, scenario model)."""
    from sim_autopilot.world.scenario import load_scenario

    scenario = load_scenario(name)
    if duration_s is not None:
        scenario = scenario.model_copy(update={"duration_s": float(duration_s)})
    data = scenario.model_dump(mode="json", exclude_none=True)
    path = directory / f"{scenario.name}-{scenario.duration_s:g}s.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, load_scenario(str(path))


def write_field_config(path: Path, overrides: dict[str, Any]) -> Path:
    """The dotted ``overrides`` as a field-config YAML file at ``path``."""
    path.write_text(yaml.safe_dump(nested_overrides(overrides)))
    return path


class ProcessLoop:
    """The sim and (unless ``companion=False``) the companion as processes.

    ``scenario`` is a bundled name or a file, shortened to ``duration_s`` if given; the
    companion's config describes it (``overrides``, plus ``policy``). ``sim.log``,
    ``companion.log``, ``summary.json`` and ``field.yaml`` land in ``workdir``. Use as
    a context manager, or call :meth:`close`: both processes are killed if still running.
    """

    def __init__(self, workdir: Path, scenario: str = "reference", *,
                 duration_s: float | None = None, seed: int = 1, policy: str = "hierarchical",
                 lockstep: bool = True, speedup: float = 1.0, sim_args: Sequence[str] = (),
                 companion: bool = True, log_dir: Path | None = None) -> None:
        from sim_autopilot.world.scenario import load_scenario

        self.dir = workdir
        if duration_s is None:
            self.scenario, scenario_arg = load_scenario(scenario), scenario
        else:
            path, self.scenario = scenario_file(workdir, scenario, duration_s)
            scenario_arg = str(path)
        self.overrides = {**scenario_overrides(self.scenario), "guidance.policy": policy}
        self.field = write_field_config(workdir / "field.yaml", self.overrides)
        self.port = free_udp_port()
        self.summary = workdir / "summary.json"
        self._logs: list[IO[bytes]] = []
        cmd = sim_command(scenario_arg, seed, self.port, self.summary, lockstep=lockstep,
                          speedup=speedup)
        self.sim = self._spawn([*cmd, *sim_args], "sim.log")
        self.companion: subprocess.Popen[bytes] | None = None
        if companion:
            logs = ["--log-dir", str(log_dir)] if log_dir is not None else []
            self.companion = self._spawn(
                [sys.executable, "-m", "companion", "--mavlink",
                 f"udpout:{LOCALHOST}:{self.port}", "--config", str(self.field), *logs],
                "companion.log")

    def _spawn(self, cmd: list[str], log_name: str) -> subprocess.Popen[bytes]:
        log = open(self.dir / log_name, "wb")  # noqa: SIM115 - closed in close()
        self._logs.append(log)
        return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=child_env(),
                                cwd=self.dir)

    def log(self, name: str, chars: int = 3000) -> str:
        """The end of log ``name`` ("sim" or "companion")."""
        path = self.dir / f"{name}.log"
        return path.read_text(errors="replace")[-chars:] if path.exists() else ""

    def sim_summary(self, timeout: float) -> dict[str, Any]:
        """Wait for the sim to exit (it must succeed); its run summary."""
        assert self.sim.wait(timeout) == 0, self.log("sim")
        return dict(json.loads(self.summary.read_text()))

    def finish(self, timeout: float) -> dict[str, Any]:
        """The sim's summary once it ends, then the companion stopped by SIGTERM (it
        must exit 0)."""
        summary = self.sim_summary(timeout)
        assert self.companion is not None
        self.companion.send_signal(signal.SIGTERM)
        assert self.companion.wait(15) == 0, self.log("companion")
        return summary

    def close(self) -> None:
        for proc in (self.sim, self.companion):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(10)
        for log in self._logs:
            log.close()
        self._logs.clear()

    def __enter__(self) -> ProcessLoop:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def mavproxy_path() -> str | None:
    """``mavproxy.py`` on the PATH or beside this interpreter (installed by the test extra)."""
    found = shutil.which("mavproxy.py")
    if found:
        return found
    beside = Path(sys.executable).parent / "mavproxy.py"
    return str(beside) if beside.exists() else None


class Output:
    """A process's stdout, read in a thread, so that waits for a line are bounded."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.text = ""
        self._chunks: queue.Queue[str] = queue.Queue()
        assert proc.stdout is not None
        threading.Thread(target=self._pump, args=(proc.stdout,), daemon=True).start()

    def _pump(self, stream: IO[str]) -> None:
        for chunk in iter(lambda: stream.read(1), ""):
            self._chunks.put(chunk)

    def wait_for(self, pattern: str, timeout: float, start: int = 0) -> re.Match[str] | None:
        """The first match of ``pattern`` in the output from ``start`` on (None at timeout)."""
        deadline = time.monotonic() + timeout
        while True:
            while not self._chunks.empty():
                self.text += self._chunks.get_nowait()
            match = re.compile(pattern).search(self.text, start)
            if match or time.monotonic() >= deadline:
                return match
            time.sleep(0.05)


def stop(proc: subprocess.Popen[Any]) -> None:
    """Terminate ``proc`` (kill it after 5 s) and reap it."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def short_demo(directory: Path, *, seed: int, duration_s: float = 30.0) -> DemoResult:
    """``companion demo`` on a short reference-like scenario, into ``directory/out``."""
    scenario = directory / "short.yaml"
    scenario.write_text(yaml.safe_dump(short_scenario("short", duration_s)))
    return asyncio.run(run_demo(DemoOptions(scenario=str(scenario), seed=seed,
                                            out=directory / "out", status=False)))
