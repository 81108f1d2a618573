"""The decision log keeps a fence polygon drawable: absolute vertices and whether it is the
inclusion fence, beside the centre and radii every zone has."""

from __future__ import annotations

from typing import Any

from companion.decision_log import DecisionRecord, record_to_json
from companion.plotting import zone_vertices
from companion.types import Control, UAVState, Zone
from companion.zones import polygon_zone


def test_a_polygon_zone_is_logged_with_absolute_vertices() -> None:
    zone = polygon_zone(7, [(100.0, 200.0), (100.0, 300.0), (160.0, 250.0)], 40.0)
    logged = _logged([zone])[0]
    assert logged["inclusion"] is False
    assert zone_vertices(logged) == [(100.0, 200.0), (100.0, 300.0), (160.0, 250.0)]


def test_a_circle_has_no_vertices() -> None:
    logged = _logged([Zone(1, 10.0, 20.0, 30.0, 60.0)])[0]
    assert "vertices" not in logged and zone_vertices(logged) is None
    assert (logged["north"], logged["r_danger"]) == (10.0, 60.0)


def _logged(zones: list[Zone]) -> list[dict[str, Any]]:
    record = DecisionRecord(0.0, "TRACK", "TRACK", True, UAVState(0.0, 0.0, 20.0, 0.0), 100.0,
                            None, tuple(zones), Control(0.0, 0.0), 20.0, 0.0, 0.0, 0.001)
    obstacles: list[dict[str, Any]] = record_to_json(record)["obstacles"]
    return obstacles
