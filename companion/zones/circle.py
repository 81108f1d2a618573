"""Circles: the ellipse of equal axes (:mod:`companion.zones.ellipse`), with the exact
Euclidean distance and separation."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from companion.types import FloatArray, ZoneKind
from companion.zones.ellipse import Ellipse


class Circle(Ellipse):
    """The ellipse of equal axes, with the exact Euclidean distance and separation."""

    __slots__ = ()

    kind: ClassVar[ZoneKind] = "circle"

    def signed_distance(self, rel: FloatArray) -> float:
        return float(math.hypot(rel[0], rel[1]) - self.a)

    def signed_distance_xy(self, rx: float, ry: float) -> float:
        return math.hypot(rx, ry) - self.a

    def separation(self, rel: FloatArray) -> FloatArray:
        return np.hypot(rel[..., 0], rel[..., 1])
