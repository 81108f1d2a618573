"""A real ArduPlane SITL for the ``arduplane`` test tier: started in its own temporary
folder on 127.0.0.1 (instance ``-I N``), flown to GUIDED by a pilot on SERIAL0, stopped
always. The binary comes from ``ARDUPILOT_SITL``, its defaults from
``ARDUPILOT_SITL_DEFAULTS`` (else ``plane.parm`` beside the binary)."""

from __future__ import annotations

import logging
import os
import socket
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink import mavutil

log = logging.getLogger(__name__)

HOME = "47.397742,8.545594,488,90"
SPEEDUP = 5
#: ArduPlane's mode numbers the pilot uses (ArduPlane/mode.h, Mode::Number).
TAKEOFF, GUIDED = 13, 15


def sitl_binary() -> Path | None:
    """``ARDUPILOT_SITL`` when it names an executable file, else None."""
    path = os.environ.get("ARDUPILOT_SITL", "")
    return Path(path) if path and os.access(path, os.X_OK) else None


def _wait_port(port: int, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise TimeoutError(f"SITL port {port} did not open")


class ArduPlaneSitl:
    """One SITL process and its pilot link (pymavlink, SERIAL0); the companion connects
    to SERIAL1 (:attr:`companion_url`)."""

    def __init__(self, binary: Path, instance: int = 5, speedup: int = SPEEDUP) -> None:
        self.binary = binary
        self.instance = instance
        self.speedup = speedup
        defaults = os.environ.get("ARDUPILOT_SITL_DEFAULTS") or str(binary.parent / "plane.parm")
        self.defaults = defaults
        self._dir = tempfile.TemporaryDirectory(prefix="arduplane-")
        self.proc: subprocess.Popen[bytes] | None = None
        self.pilot: Any = None
        self.texts: list[tuple[float, str]] = []  # STATUSTEXTs heard by the pilot (wall s)
        self.seen: list[Any] = []  # every message the pilot took, when recording

    @property
    def base_port(self) -> int:
        return 5760 + 10 * self.instance

    @property
    def companion_url(self) -> str:
        return f"tcp:127.0.0.1:{self.base_port + 2}"

    def start(self) -> None:
        cmd = [str(self.binary), "--model", "plane", "--speedup", str(self.speedup),
               "--defaults", self.defaults, "--home", HOME, f"-I{self.instance}"]
        self.proc = subprocess.Popen(cmd, cwd=self._dir.name, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        _wait_port(self.base_port, 20.0)
        self.pilot = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.base_port}",
                                                source_system=250, source_component=190)
        if self.pilot.wait_heartbeat(timeout=30) is None:
            raise TimeoutError("no heartbeat from SITL")
        self.pilot.mav.request_data_stream_send(1, 1, 0, 4, 1)  # all streams at 4 Hz

    def stop(self) -> None:
        if self.pilot is not None:
            self.pilot.close()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._dir.cleanup()

    # -- the pilot --------------------------------------------------------------------

    def pump(self, seconds: float, until: Callable[[Any], bool] | None = None) -> Any:
        """Read the pilot link for ``seconds`` (wall), keeping STATUSTEXTs; the first
        message ``until`` accepts is returned (None: none did)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = self.pilot.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            if m.get_type() == "STATUSTEXT":
                self.texts.append((time.monotonic(), str(m.text)))
            self.seen.append(m)
            if len(self.seen) > 20000:
                del self.seen[:10000]
            if until is not None and until(m):
                return m
        return None

    def set_param(self, name: str, value: float) -> None:
        self.pilot.mav.param_set_send(1, 1, name.encode(), float(value),
                                      mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        got = self.pump(5.0, lambda m: m.get_type() == "PARAM_VALUE"
                        and m.param_id == name)
        if got is None:
            raise TimeoutError(f"PARAM_SET {name} not echoed")

    def param(self, name: str) -> float | None:
        self.pilot.mav.param_request_read_send(1, 1, name.encode(), -1)
        got = self.pump(3.0, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
        return None if got is None else float(got.param_value)

    def set_mode(self, mode: int) -> None:
        for _ in range(5):
            self.pilot.mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                         mode)
            if self.pump(2.0, lambda m: m.get_type() == "HEARTBEAT"
                         and m.get_srcComponent() == 1 and m.custom_mode == mode):
                return
        raise TimeoutError(f"mode {mode} not entered")

    def relative_alt_m(self) -> float:
        m = self.pump(3.0, lambda m: m.get_type() == "GLOBAL_POSITION_INT")
        if m is None:
            raise TimeoutError("no GLOBAL_POSITION_INT")
        return float(m.relative_alt) * 1e-3

    def fly_to_guided(self, takeoff_alt_m: float = 100.0) -> float:
        """Arm (ARMING_CHECK 0), TAKEOFF to ``takeoff_alt_m``, then GUIDED; the height
        above home at the hand-over (m)."""
        self.set_param("ARMING_CHECK", 0)
        self.set_param("TKOFF_ALT", takeoff_alt_m)
        # With ARMING_CHECK 0 it arms at once, GPS or not: wait until the EKF uses GPS
        # (about 15-20 s of SITL time).
        if not any("using GPS" in text for _, text in self.texts) and self.pump(
                60.0, lambda m: m.get_type() == "STATUSTEXT" and "using GPS" in m.text) is None:
            raise TimeoutError("the EKF never used GPS")
        end = time.monotonic() + 60.0
        while time.monotonic() < end:
            self.pilot.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                             0, 1, 0, 0, 0, 0, 0, 0)
            if self.pump(1.0, lambda m: m.get_type() == "HEARTBEAT"
                         and m.get_srcComponent() == 1
                         and m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED):
                break
        else:
            raise TimeoutError("SITL would not arm")
        self.set_mode(TAKEOFF)
        end = time.monotonic() + 120.0
        while time.monotonic() < end:
            if self.relative_alt_m() >= 0.8 * takeoff_alt_m:  # TKOFF_ALT, near enough
                break
        else:
            raise TimeoutError("TAKEOFF did not climb")
        self.set_mode(GUIDED)
        return self.relative_alt_m()

    def count_texts(self, start: float, prefix: str) -> int:
        return sum(1 for t, text in self.texts if t >= start and text.startswith(prefix))
