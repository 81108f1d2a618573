"""Transitional: the names ``test_bad_input.py`` and ``test_security.py`` still take from
the fuzz benchmark (``load_benchmark("fuzz_soak")``), now in :mod:`companion.testing`.
Delete this file once they import :mod:`companion.testing` themselves."""

from __future__ import annotations

from types import ModuleType, SimpleNamespace
from typing import Any

from companion.mavlink import constants as mc
from companion.mavlink.signing import SigningConfig
from companion.testing import fake_autopilot, frames, harness, site
from companion.testing.fake_autopilot import FakeAutopilot, FrameLink


class _Vehicle(FakeAutopilot):
    """The benchmark's old ``Vehicle``: its frames returned, not sent anywhere."""

    def __init__(self, signing: SigningConfig | None = None) -> None:
        super().__init__(FrameLink(signing))

    def heartbeat(self, armed: bool = True, mode: int = mc.PLANE_MODE_GUIDED,
                  **kwargs: Any) -> bytes:
        super().heartbeat(armed=armed, mode=mode, **kwargs)
        return self.take()[0]

    def step(self, t_ms: int, *args: Any, **kwargs: Any) -> list[bytes]:
        super().step(t_ms, *args, **kwargs)
        return self.take()


def load_benchmark(stem: str) -> SimpleNamespace:
    """The names the old ``benchmarks/<stem>.py`` offered (only ``fuzz_soak``)."""
    assert stem == "fuzz_soak", stem
    modules: tuple[ModuleType, ...] = (site, fake_autopilot, frames, harness)
    names = {k: getattr(m, k) for m in modules for k in m.__all__}
    return SimpleNamespace(**names, Vehicle=_Vehicle, _heartbeat=fake_autopilot.heartbeat_fields)
