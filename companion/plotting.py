"""Drawing helpers shared by every plot of the project (demo, campaign, reports).

Plots are drawn in (east, north) axes, so a map reads as seen from above with north up.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["add_zone"]

#: Styles of the two boundaries of a zone: danger dashed, no-fly shaded.
DANGER_STYLE: dict[str, Any] = {"fill": False, "ls": "--", "ec": "tab:red", "lw": 1}
NOFLY_STYLE: dict[str, Any] = {"fc": "tab:red", "alpha": 0.3, "ec": "tab:red", "lw": 0.5}


def add_zone(ax: Any, north: float, east: float, r_danger: float, r_nofly: float, *,
             minor_ratio: float = 1.0, orientation: float = 0.0, alpha: float = 1.0) -> None:
    """Draw a zone's danger and no-fly boundaries (circle or ellipse) on ``ax``.

    ``orientation`` (rad) is the major axis clockwise from north, which makes an angle
    90 deg - orientation with the east axis; ``minor_ratio`` outside (0, 1) is a circle.
    """
    from matplotlib.patches import Ellipse

    ratio = minor_ratio if 0.0 < minor_ratio < 1.0 else 1.0
    angle = 90.0 - math.degrees(orientation)
    for radius, style in ((r_danger, DANGER_STYLE), (r_nofly, NOFLY_STYLE)):
        kw = {**style, "alpha": style.get("alpha", 1.0) * alpha}
        ax.add_patch(Ellipse((east, north), 2 * radius, 2 * radius * ratio, angle=angle, **kw))
