"""Drawing helpers shared by every plot of the project (demo, campaign, reports).

Plots are drawn in (east, north) axes, so a map reads as seen from above with north up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["add_polygon", "add_zone", "zone_vertices"]

#: Styles of the two boundaries of a zone: danger dashed, no-fly shaded.
DANGER_STYLE: dict[str, Any] = {"fill": False, "ls": "--", "ec": "tab:red", "lw": 1}
NOFLY_STYLE: dict[str, Any] = {"fc": "tab:red", "alpha": 0.3, "ec": "tab:red", "lw": 0.5}


def zone_vertices(zone: Mapping[str, Any]) -> list[tuple[float, float]] | None:
    """A polygon zone's absolute (north, east) vertices, or None for a circle or an ellipse.

    A zone (as :func:`companion.decision_log.zone_to_json` writes it) carrying
    ``vertices`` (or ``polygon``) as ``[[north, east], ...]`` is that polygon.
    """
    pts = zone.get("vertices", zone.get("polygon"))
    if not isinstance(pts, list) or len(pts) < 3:
        return None
    try:
        return [(float(p[0]), float(p[1])) for p in pts]
    except (TypeError, ValueError, IndexError):
        return None


def _number(zone: Mapping[str, Any], key: str, default: float = math.nan) -> float:
    v = zone.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default


def add_zone(ax: Any, zone: Mapping[str, Any], *, alpha: float = 1.0,
             shift: tuple[float, float] = (0.0, 0.0)) -> None:
    """Draw a zone's danger and no-fly boundaries (circle, ellipse or polygon) on ``ax``.

    ``zone`` is a zone as :func:`companion.decision_log.zone_to_json` writes it (the
    decision log's and the campaign's one schema), moved by ``shift`` (north, east m).
    ``orientation_deg`` is the major axis clockwise from north, which makes an angle
    90 deg - orientation with the east axis; ``minor_ratio`` outside (0, 1) is a
    circle. A zone without a finite centre and danger radius is not drawn.
    """
    dn, de = shift
    r_danger, r_nofly = _number(zone, "r_danger"), _number(zone, "r_nofly", 0.0)
    r_nofly = r_nofly if math.isfinite(r_nofly) else 0.0
    verts = zone_vertices(zone)
    if verts is not None:
        pts = [(n + dn, e + de) for n, e in verts]
        add_polygon(ax, pts, r_danger - r_nofly, inclusion=bool(zone.get("inclusion")),
                    alpha=alpha)
        return
    north, east = _number(zone, "north") + dn, _number(zone, "east") + de
    if not all(math.isfinite(v) for v in (north, east, r_danger)):
        return
    from matplotlib.patches import Ellipse

    minor_ratio = _number(zone, "minor_ratio", 1.0)
    ratio = minor_ratio if 0.0 < minor_ratio < 1.0 else 1.0
    angle = 90.0 - _number(zone, "orientation_deg", 0.0)
    for radius, style in ((r_danger, DANGER_STYLE), (r_nofly, NOFLY_STYLE)):
        kw = {**style, "alpha": style.get("alpha", 1.0) * alpha}
        ax.add_patch(Ellipse((east, north), 2 * radius, 2 * radius * ratio, angle=angle, **kw))


def add_polygon(ax: Any, vertices: Sequence[tuple[float, float]], margin: float, *,
                inclusion: bool = False, alpha: float = 1.0) -> None:
    """A polygon zone: an exclusion polygon shaded, or an inclusion fence as a solid edge
    (outside is no-fly); the danger boundary dashed, the zero contour of the zone's
    signed distance less ``margin`` (rounded corners outside, the band inside a fence)."""
    from matplotlib.patches import Polygon

    from companion.zones.polygon import polygon_distance

    v = np.asarray(vertices, dtype=float)
    style = {**NOFLY_STYLE, "alpha": NOFLY_STYLE["alpha"] * alpha}
    if inclusion:
        style = {"fill": False, "ec": "tab:red", "lw": 2.0, "alpha": alpha}
    ax.add_patch(Polygon(v[:, ::-1], closed=True, **style))
    if margin <= 0.0:
        return
    lo, hi = v.min(axis=0) - 1.5 * margin, v.max(axis=0) + 1.5 * margin
    n = np.linspace(lo[0], hi[0], 240)
    e = np.linspace(lo[1], hi[1], 240)
    grid = np.stack(np.meshgrid(n, e, indexing="ij"), axis=-1)
    d = polygon_distance(v, grid)[0] * (-1.0 if inclusion else 1.0) - margin
    ax.contour(e, n, d, levels=[0.0], colors=DANGER_STYLE["ec"], linestyles="--",
               linewidths=DANGER_STYLE["lw"], alpha=alpha)
