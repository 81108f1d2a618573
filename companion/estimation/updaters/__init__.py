"""The target filter's measurement updates by ``tracker.method``: a new one is one
:class:`~companion.estimation.updaters.base.Updater` module and its entry here."""

from __future__ import annotations

from companion.estimation.updaters.base import Updater
from companion.estimation.updaters.converted import ConvertedUpdater
from companion.estimation.updaters.ekf import EkfUpdater

#: The updates by name (``tracker.method``).
UPDATERS: dict[str, type[Updater]] = {cls.name: cls for cls in (ConvertedUpdater, EkfUpdater)}

__all__ = ["UPDATERS", "Updater"]
