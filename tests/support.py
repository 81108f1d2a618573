"""Helpers shared by several test modules (imported as ``support``, like ``faultproxy``)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def load_benchmark(stem: str) -> ModuleType:
    """Import ``benchmarks/<stem>.py`` (not a package) once, by path."""
    name = f"{stem}_harness"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{stem}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def short_scenario(name: str, duration_s: float, obstacle: tuple[float, float] = (0.0, 280.0),
                   **extra: Any) -> dict[str, Any]:
    """A short reference-like scenario whose UAV track crosses a small zone at ``obstacle``
    (north, east), with randomized starts."""
    north, east = obstacle
    return {
        "name": name,
        **extra,
        "duration_s": duration_s,
        "origin": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
        "uav": {"north": -200, "east": -100, "speed": 20, "heading_deg": 90, "altitude_m": 120,
                "limits": {"speed_min": 12, "speed_max": 30, "accel_max": 3,
                           "bank_max_deg": 35}},
        "target": {"north": 0, "east": 0, "vel_north": 0, "vel_east": 15,
                   "accel_noise_std": 0.05},
        "radar": {"sigma_r": 0.01, "sigma_phi": 0.0001, "period_s": 1.0},
        "obstacle_detection_range_m": 500,
        "obstacles": [{"north": north, "east": east, "r_nofly": 25, "r_danger": 60}],
        "randomize": {"uav_position_std_m": 20, "obstacle_position_std_m": 15},
    }
