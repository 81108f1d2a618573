"""Tuning the companion from MAVProxy, as a user would, through the parameter protocol.

The sim autopilot (real time), the companion and MAVProxy run as processes; a small
router joins them as mavlink-router (or ArduPilot's own routing) does on a vehicle:
every datagram from one endpoint goes to the others. In MAVProxy, ``vehicle 1:191``
selects the companion's component; ``param fetch`` gets its GUID_* parameters,
``param set GUID_POLICY 3`` applies from the next decision (noted in its record), a
refused value is answered with the old one, and ``GUID_ENABLE 0`` stops every forced
roll within one decision period. The values set persist beside the field config.
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from companion.decision_log import read_decisions
from companion.mavlink import constants as mc
from sim_autopilot.testing.processes import (
    LOCALHOST,
    Output,
    ProcessLoop,
    child_env,
    mavproxy_path,
    stop,
)

MSG_ID_PARAM_SET = 23
GUID_PARAMS = 7  # GUID_ENABLE, _POLICY, _HORIZON, _MARGIN, _HYST, _SENS_RNG, _PEN_ALPHA


def msg_id(datagram: bytes) -> int | None:
    """The message id of the first MAVLink frame of a datagram."""
    if len(datagram) >= 10 and datagram[0] == 0xFD:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    if len(datagram) >= 6 and datagram[0] == 0xFE:
        return datagram[5]
    return None


class Router:
    """mavlink-router in miniature on 127.0.0.1: the sim (a udpin port), and two ports
    the companion and the ground station send to (their address learned from their
    first datagram); every datagram goes to every other endpoint. Records when the
    companion's SET_ATTITUDE_TARGETs and the ground station's PARAM_SETs passed."""

    def __init__(self, sim_port: int) -> None:
        self.sockets: dict[str, socket.socket] = {}
        self.peers: dict[str, tuple[str, int] | None] = {
            "sim": (LOCALHOST, sim_port), "companion": None, "gcs": None}
        for name in self.peers:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind((LOCALHOST, 0))
            sock.setblocking(False)
            self.sockets[name] = sock
        self.bank_sent: list[float] = []
        self.param_sets: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def port(self, name: str) -> int:
        return int(self.sockets[name].getsockname()[1])

    def start(self) -> Router:
        self._thread.start()
        return self

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        for name, sock in self.sockets.items():
            sel.register(sock, selectors.EVENT_READ, name)
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.1):
                name = key.data
                try:
                    data, addr = key.fileobj.recvfrom(65535)  # type: ignore[union-attr]
                except OSError:
                    continue
                if name != "sim":
                    self.peers[name] = addr
                mid = msg_id(data)
                if name == "companion" and mid == mc.MSG_ID_SET_ATTITUDE_TARGET:
                    self.bank_sent.append(time.monotonic())
                if name == "gcs" and mid == MSG_ID_PARAM_SET:
                    self.param_sets.append(time.monotonic())
                for other, peer in self.peers.items():
                    if other != name and peer is not None:
                        with contextlib.suppress(OSError):
                            self.sockets[other].sendto(data, peer)
        sel.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        for sock in self.sockets.values():
            sock.close()


def say(gcs: subprocess.Popen[str], line: str) -> None:
    assert gcs.stdin is not None
    gcs.stdin.write(line + "\n")
    gcs.stdin.flush()


def wait_records(decisions: Path, pred: Any, timeout: float) -> list[dict[str, Any]]:
    """The decision records once ``pred(records)`` holds (or at the timeout)."""
    deadline = time.monotonic() + timeout
    records: list[dict[str, Any]] = []
    while time.monotonic() < deadline:
        records = read_decisions(decisions) if decisions.exists() else []
        if pred(records):
            break
        time.sleep(0.2)
    return records


def notes_with(records: list[dict[str, Any]], text: str) -> list[int]:
    return [i for i, r in enumerate(records) if any(text in n for n in r.get("notes", ()))]


@pytest.mark.sitl
@pytest.mark.timeout(170)
def test_mavproxy_tunes_and_stands_down_the_companion(tmp_path: Path) -> None:
    mavproxy = mavproxy_path()
    if mavproxy is None:
        pytest.skip("mavproxy.py is not installed (pip install MAVProxy)")
    loop = ProcessLoop(tmp_path, "reference", duration_s=120.0, seed=2, lockstep=False,
                       speedup=1.0, companion=False)
    router = Router(loop.port).start()
    logs = tmp_path / "logs"
    companion: subprocess.Popen[bytes] | None = None
    gcs: subprocess.Popen[str] | None = None
    companion_log = open(tmp_path / "companion.log", "wb")  # noqa: SIM115 - closed below
    try:
        companion = subprocess.Popen(
            [sys.executable, "-m", "companion", "--mavlink",
             f"udpout:{LOCALHOST}:{router.port('companion')}", "--config", str(loop.field),
             "--log-dir", str(logs)],
            stdout=subprocess.DEVNULL, stderr=companion_log, cwd=tmp_path, env=child_env())
        gcs = subprocess.Popen(
            [sys.executable, mavproxy, f"--master=udpout:{LOCALHOST}:{router.port('gcs')}",
             "--no-state", "--default-modules=param,mode"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=tmp_path, env=child_env())
        out = Output(gcs)
        assert out.wait_for(r"Mode GUIDED", 40), out.text[-3000:]

        # Select the companion's component and fetch its parameters.
        say(gcs, "vehicle 1:191")
        assert out.wait_for(r"Set vehicle 1:191", 10), out.text[-3000:]
        say(gcs, "param fetch")
        assert out.wait_for(rf"Received {GUID_PARAMS} parameters", 20), out.text[-3000:]
        say(gcs, "param show GUID_*")
        assert out.wait_for(r"GUID_POLICY\s+2(\.0)?\b", 10), out.text[-3000:]
        assert out.wait_for(r"GUID_ENABLE\s+1(\.0)?\b", 5), out.text[-3000:]
        assert out.wait_for(r"GUID_MARGIN\s+15", 5), out.text[-3000:]
        runs = list(logs.iterdir())
        assert len(runs) == 1
        decisions = runs[0] / "decisions.jsonl"

        # GUID_POLICY 3: constrained from the next decision, noted in its record.
        before = len(wait_records(decisions, lambda r: len(r) > 3, 20))
        say(gcs, "param set GUID_POLICY 3")
        records = wait_records(decisions, lambda r: bool(notes_with(r, "GUID_POLICY=3")), 10)
        marked = notes_with(records, "GUID_POLICY=3")
        assert marked, records[-3:]
        assert "guidance.policy = constrained" in " ".join(records[marked[0]]["notes"])
        assert marked[0] >= before - 1 and marked[0] <= before + 2  # the next decision
        say(gcs, "param fetch GUID_POLICY")
        assert out.wait_for(r"GUID_POLICY = 3", 10), out.text[-3000:]

        # A bad value is refused: the old value comes back, nothing changes.
        say(gcs, "param set GUID_HORIZON 99")
        assert out.wait_for(r"Failed to set GUID_HORIZON to 99 \(invalid returned value 5", 15), \
            out.text[-3000:]

        # GUID_ENABLE 0: no forced roll from the next decision on.
        assert router.bank_sent, "the companion never commanded"
        sets = len(router.param_sets)
        say(gcs, "param set GUID_ENABLE 0")
        deadline = time.monotonic() + 10
        while len(router.param_sets) == sets and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(router.param_sets) > sets
        t_set = router.param_sets[sets]
        records = wait_records(decisions, lambda r: len(notes_with(r, "GUID_ENABLE=0")) == 1
                               and len(r) > notes_with(r, "GUID_ENABLE=0")[0] + 3, 15)
        first = notes_with(records, "GUID_ENABLE=0")[0]
        assert all(not r["commanded"] and r["mode"] == "IDLE" for r in records[first:])
        late = [t - t_set for t in router.bank_sent if t > t_set]
        assert not late or max(late) < 1.0, late  # within one decision period (T = 1 s)
        assert len(router.bank_sent) > 10

        saved = yaml.safe_load((tmp_path / "field.params.yaml").read_text())
        assert saved == {"GUID_POLICY": 3, "GUID_ENABLE": 0}
    finally:
        for proc in (gcs, companion):
            if proc is not None:
                stop(proc)
        companion_log.close()
        loop.close()
        router.close()
