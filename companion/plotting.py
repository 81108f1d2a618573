"""Drawing helpers shared by every plot of the project (demo, campaign, reports).

Plots are drawn in (east, north) axes, so a map reads as seen from above with north up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["add_polygon", "add_zone"]

#: Styles of the two boundaries of a zone: danger dashed, no-fly shaded.
DANGER_STYLE: dict[str, Any] = {"fill": False, "ls": "--", "ec": "tab:red", "lw": 1}
NOFLY_STYLE: dict[str, Any] = {"fc": "tab:red", "alpha": 0.3, "ec": "tab:red", "lw": 0.5}


def add_zone(ax: Any, north: float, east: float, r_danger: float, r_nofly: float, *,
             minor_ratio: float = 1.0, orientation: float = 0.0, alpha: float = 1.0,
             vertices: Sequence[Sequence[float]] | None = None,
             inclusion: bool = False) -> None:
    """Draw a zone's danger and no-fly boundaries (circle, ellipse or polygon) on ``ax``.

    ``orientation`` (rad) is the major axis clockwise from north, which makes an angle
    90 deg - orientation with the east axis; ``minor_ratio`` outside (0, 1) is a circle.
    ``vertices`` ((north, east) offsets from the centre) make it a polygon
    (:func:`add_polygon`).
    """
    if vertices is not None:
        pts = [(north + float(v[0]), east + float(v[1])) for v in vertices]
        add_polygon(ax, pts, r_danger - r_nofly, inclusion=inclusion, alpha=alpha)
        return
    from matplotlib.patches import Ellipse

    ratio = minor_ratio if 0.0 < minor_ratio < 1.0 else 1.0
    angle = 90.0 - math.degrees(orientation)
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
