"""The fallback loiter point's altitude: the one at the GUIDED hand-over, held (or
``fallback.altitude_m``), never the aircraft's current one (height lost in turns would
never be recovered: ArduPlane climbs back only to the altitude it is sent)."""

from __future__ import annotations

import math
from dataclasses import replace

from companion.guidance import GuidanceConfig
from companion.guidance.fallback import FallbackSettings
from companion.loop import DecisionLoop
from companion.step import DecisionStep
from companion.testing.ports import RecordingPort
from companion.testing.site import PAPER_LIMITS
from companion.types import UAVState
from companion.vehicle import Authority, StateSample


def fly(altitudes: list[float], fallback: FallbackSettings | None = None,
        denied_at: int | None = None) -> list[float]:
    """Decisions each second, the aircraft 100 m further east each time (so the
    point moves and is sent every time) at ``altitudes``; the altitudes sent."""
    config = GuidanceConfig(limits=PAPER_LIMITS)
    if fallback is not None:
        config = replace(config, fallback=fallback)
    port = RecordingPort()
    loop = DecisionLoop(DecisionStep(config), port)
    for k, alt in enumerate(altitudes):
        port.auth = Authority(False, "not GUIDED (FBWA)") if k == denied_at else Authority(True)
        loop.cycle(StateSample(k * 1000, UAVState(0.0, 100.0 * k, 20.0, math.pi / 2), alt))
    return [a for _, _, a in port.of("reposition")]


def test_every_point_carries_the_hand_over_altitude() -> None:
    assert fly([600.0, 590.0, 570.0, 550.0]) == [600.0, 600.0, 600.0, 600.0]


def test_a_new_hand_over_takes_the_altitude_then() -> None:
    # commanding, out of GUIDED at the third decision, back in at 550 m
    assert fly([600.0, 590.0, 570.0, 550.0, 540.0], denied_at=2) == [600.0, 600.0, 550.0,
                                                                     550.0]


def test_a_configured_altitude_wins() -> None:
    sent = fly([600.0, 590.0], FallbackSettings(altitude_m=650.0))
    assert sent == [650.0, 650.0]
