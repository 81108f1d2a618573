"""The outbox's messages as the autopilot and the operator receive them: the fallback
loiter point (DO_REPOSITION), the target estimate (FOLLOW_TARGET), a COMMAND_LONG's
seven parameters in order, and the log lines an operator reads when sending fails."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from companion.frames import LocalFrame
from companion.mavlink import constants as mc
from companion.mavlink.outbox import Outbox, reposition_params
from companion.testing.memory_link import MemoryLink
from companion.types import TargetEstimate

FRAME = LocalFrame(47.397742, 8.545594, 488.0)


def test_the_loiter_point_goes_as_degE7_with_no_mode_change_and_the_radius() -> None:
    """handle_command_int_do_reposition(): speed -1 (unchanged), flags 0 (no mode change:
    accepted only in GUIDED), param3 the loiter radius, x/y degE7, z AMSL."""
    lat, lon, _ = FRAME.to_geodetic(300.0, -150.0)
    assert reposition_params(300.0, -150.0, 608.0, FRAME, 60.0) == (
        -1.0, 0.0, 60.0, 0.0, round(lat * 1e7), round(lon * 1e7), 608.0)
    north = reposition_params(1000.0, 0.0, 608.0, FRAME, 60.0)
    assert north[4] > round(FRAME.lat_deg * 1e7) and north[5] == round(FRAME.lon_deg * 1e7)


def test_the_reposition_is_a_command_int_in_global_int_to_the_autopilot() -> None:
    link = MemoryLink()
    params = reposition_params(300.0, -150.0, 608.0, FRAME, 60.0)
    Outbox(link, lambda: (3, 1)).reposition(params)
    assert link.sent == [("COMMAND_INT", {
        "target_system": 3, "target_component": 1, "frame": mc.MAV_FRAME_GLOBAL_INT,
        "command": mc.MAV_CMD_DO_REPOSITION, "current": 0, "autocontinue": 0,
        "param1": -1.0, "param2": 0.0, "param3": 60.0, "param4": 0.0,
        "x": params[4], "y": params[5], "z": 608.0})]
    (_, f), = link.sent
    assert type(f["x"]) is int and type(f["y"]) is int and type(f["z"]) is float


def test_the_target_estimate_goes_as_follow_target_at_the_origins_altitude() -> None:
    link = MemoryLink()
    est = TargetEstimate(12.0, np.array([200.0, 100.0, 3.0, 15.0]), np.diag([4.0, 9.0, 1, 1]))
    Outbox(link, lambda: (3, 1)).follow_target(est, FRAME, 12_000)
    (name, f), = link.sent
    lat, lon, _ = FRAME.to_geodetic(200.0, 100.0)
    assert name == "FOLLOW_TARGET" and "target_system" not in f  # a broadcast
    assert (f["timestamp"], f["lat"], f["lon"], f["alt"]) == (
        12_000, round(lat * 1e7), round(lon * 1e7), 488.0)
    assert f["vel"] == [3.0, 15.0, 0.0] and f["position_cov"] == [4.0, 9.0, 0.0]


def test_command_long_keeps_every_parameter_in_its_place() -> None:
    link = MemoryLink()
    box = Outbox(link, lambda: (1, 1))
    box.command_long(511, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    box.command_long(512)
    full, empty = (f for _, f in link.sent)
    assert [full[f"param{i}"] for i in range(1, 8)] == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert [empty[f"param{i}"] for i in range(1, 8)] == [0.0] * 7


def test_a_failed_send_is_logged_with_the_message_and_the_error(
        caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, "companion.mavlink.outbox")
    box = Outbox(MemoryLink(fail=True), lambda: (1, 1))
    assert not box.send("HEARTBEAT")
    assert [r.getMessage() for r in caplog.records] == ["could not send HEARTBEAT: link down"]


def test_every_status_text_is_in_the_info_log(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, "companion.mavlink.outbox")
    Outbox(MemoryLink(), lambda: (1, 1)).statustext("AVOID: target lost")
    assert [(r.levelno, r.getMessage()) for r in caplog.records] == [
        (logging.INFO, "STATUSTEXT AVOID: target lost")]

