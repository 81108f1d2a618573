"""The MAVLink vehicle port from the field config: the one place that builds it.

:func:`mavlink_vehicle` builds the port over an open link, :func:`open_vehicle` opens
the configured link first. Whoever runs the companion hands the port to
:class:`companion.service.CompanionService`, which never names MAVLink.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from companion.errors import ConfigError
from companion.mavlink.signing import SigningConfig
from companion.mavlink.transports import open_link
from companion.mavlink.transports.base import Link
from companion.mavlink.vehicle import MavlinkVehicle
from companion.params import ParamTable
from companion.stats import ServiceStats

__all__ = ["mavlink_vehicle", "open_vehicle"]


def mavlink_vehicle(params: ParamTable, link: Link, stats: ServiceStats, *,
                    clock: Callable[[], float] = time.monotonic) -> MavlinkVehicle:
    """The port over ``link``: for the field config with the saved GUID_* parameters of
    ``params`` (whose server it is), counting into ``stats``, on the wall ``clock``."""
    return MavlinkVehicle(params.config, link, stats, clock=clock, params=params)


async def open_vehicle(params: ParamTable, stats: ServiceStats, *,
                       signing: SigningConfig | None = None,
                       tlog_path: str | os.PathLike[str] | None = None,
                       clock: Callable[[], float] = time.monotonic) -> MavlinkVehicle:
    """Open ``mavlink.url`` (as ``mavlink.system_id``, default 1, and
    ``mavlink.component_id``; signed with ``signing``, logged to ``tlog_path``) and
    the port over it (:func:`mavlink_vehicle`)."""
    mav = params.config.mavlink
    if mav.url is None:
        raise ConfigError("required (give --mavlink URL or mavlink.url)", key="mavlink.url")
    link = await open_link(mav.url, mav.system_id or 1, mav.component_id,
                           signing=signing, tlog_path=tlog_path)
    return mavlink_vehicle(params, link, stats, clock=clock)
