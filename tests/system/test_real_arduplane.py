"""The companion beside a real ArduPlane (marked ``arduplane``): ArduPlane 4.1's SITL,
from ``ARDUPILOT_SITL``, flown by a pilot to TAKEOFF and GUIDED, then the companion on
its own TCP port for about 200 s of SITL time (no radar: it coasts and keeps the
fallback point). One SITL for the module, stopped always. Without a binary the tier
skips, except under CI (``CI=true``), where it fails.

What it shows of ArduPlane 4.1 (docs/operations.md, "Beside a real ArduPlane"): the
limits read from its names (ARSPD_FBW_*, LIM_ROLL_CD) and said so, the fence download
answered "unsupported" and said so, its modes named, its broadcast COMMAND_ACKs taken
as ours, DO_CHANGE_SPEED only on a change (not one per decision), and the altitude of
the hand-over held.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from arduplane_sitl import TAKEOFF, ArduPlaneSitl, sitl_binary

pytestmark = [pytest.mark.arduplane, pytest.mark.timeout(360)]

log = logging.getLogger(__name__)

RUN_S = 40.0  # wall s of the companion's flight: about 200 s at speedup 5
HANDOVER_ALT_M = 100.0
FIELD_CONFIG = "guidance:\n  solver: slsqp\n"  # no numba build on the way to the test


@dataclass
class Flight:
    """What one companion run beside the SITL left behind."""

    log_text: str
    records: list[dict[str, Any]]
    set_airspeed: int  # "Set airspeed" STATUSTEXTs while the companion flew
    handover_alt_m: float
    altitudes_m: list[float]  # height above home, as the pilot heard it


def _binary() -> Path:
    binary = sitl_binary()
    if binary is None:
        why = "ARDUPILOT_SITL does not name an ArduPlane SITL binary"
        if os.environ.get("CI") == "true":
            pytest.fail(f"{why} (required under CI)")
        pytest.skip(why)
    return binary


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    binary = _binary()
    work = tmp_path_factory.mktemp("arduplane")
    config = work / "field.yaml"
    config.write_text(FIELD_CONFIG)
    sitl = ArduPlaneSitl(binary, instance=4)
    comp: subprocess.Popen[bytes] | None = None
    try:
        sitl.start()
        handover = sitl.fly_to_guided(HANDOVER_ALT_M)
        err = (work / "companion.log").open("wb")
        comp = subprocess.Popen(
            [sys.executable, "-m", "companion", "--mavlink", sitl.companion_url,
             "--config", str(config), "--log-dir", str(work / "logs")],
            stdout=subprocess.DEVNULL, stderr=err)
        start = time.monotonic()
        altitudes: list[float] = []
        while time.monotonic() - start < RUN_S:
            m = sitl.pump(0.5, lambda m: m.get_type() == "GLOBAL_POSITION_INT")
            if m is not None:
                altitudes.append(m.relative_alt * 1e-3)
        sitl.set_mode(TAKEOFF)  # the pilot takes the aircraft back: the companion names it
        sitl.pump(3.0)
        comp.send_signal(signal.SIGTERM)
        comp.wait(20)
        err.close()
        records = [json.loads(line) for p in (work / "logs").glob("*/decisions.jsonl")
                   for line in p.read_text().splitlines() if line.strip()]
        got = Flight((work / "companion.log").read_text(), records,
                     sitl.count_texts(start, "Set airspeed"), handover, altitudes)
        log.info("ArduPlane SITL: %d decisions, %d 'Set airspeed', hand-over %.1f m, "
                 "lowest %.1f m, highest %.1f m above home", len(records), got.set_airspeed,
                 handover, min(altitudes, default=math.nan), max(altitudes, default=math.nan))
        yield got
    finally:
        if comp is not None and comp.poll() is None:
            comp.kill()
            comp.wait(10)
        sitl.stop()


def notes(flight: Flight) -> list[str]:
    return [n for r in flight.records for n in r["notes"]]


def test_the_companion_commanded_until_the_hand_back(flight: Flight) -> None:
    flags = [bool(r["commanded"]) for r in flight.records]
    first = flags.index(True)
    last = len(flags) - flags[::-1].index(True)
    assert last - first >= 80  # decisions (of 1 s SITL time) commanded
    assert all(flags[first:last]) and not any(flags[last:])  # then the pilot's TAKEOFF


def test_limits_are_read_from_the_41_names_and_said_so(flight: Flight) -> None:
    said = [n for n in notes(flight) if n.startswith("autopilot limits applied")]
    assert said and "ARSPD_FBW_MIN" in said[0] and "LIM_ROLL_CD" in said[0]
    assert "autopilot limits applied: airspeed" in flight.log_text
    # plane.parm: ARSPD_FBW_MAX 30 -> no airspeed demand above it
    assert max(r["airspeed_cmd"] for r in flight.records) <= 30.0 + 1e-3


def test_the_fence_download_is_said_unsupported(flight: Flight) -> None:
    assert "fence download unsupported by the autopilot" in flight.log_text
    assert "no answer from the autopilot" not in flight.log_text
    assert any(n.startswith("fence download unsupported") for n in notes(flight))


def test_modes_are_named(flight: Flight) -> None:
    """Mode 13, which the companion did not know, named when the pilot takes over."""
    assert "not GUIDED (TAKEOFF)" in flight.log_text
    assert "not GUIDED (mode " not in flight.log_text


def test_broadcast_acks_are_matched(flight: Flight) -> None:
    """ArduPlane 4.1 answers GUIDED_CHANGE_SPEED UNSUPPORTED with target 0/0: taken as
    ours (the fallback to DO_CHANGE_SPEED), and no ACK of ours refused."""
    assert "airspeeds go as DO_CHANGE_SPEED" in flight.log_text
    assert "command_ack_not_ours" not in flight.log_text


def test_airspeed_commands_only_on_a_change(flight: Flight) -> None:
    assert 1 <= flight.set_airspeed <= 0.25 * len(flight.records)


def test_the_hand_over_altitude_is_held(flight: Flight) -> None:
    """Within 10 m of the altitude at the companion's first commanded decision (the one
    every DO_REPOSITION carries), for the whole run, the GUIDED entry's speed-up
    included (ArduPlane's TECS trades height for the airspeed demanded)."""
    alts = [r["uav"]["altitude_m"] for r in flight.records if r["commanded"]]
    assert alts and min(alts) >= alts[0] - 10.0
