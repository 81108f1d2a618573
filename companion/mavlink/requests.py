"""What the MAVLink vehicle port asks of the autopilot: its streams, HOME_POSITION and
the parameters of its limits, and again what went unanswered.

Streams go by MAV_CMD_SET_MESSAGE_INTERVAL; the periodic ones are watched
(:mod:`companion.mavlink.streams`) and asked for again while short of their rate.
HOME_POSITION is asked for while it has not come (the origin, unless configured, and
FENCE_RADIUS's centre); the limits by PARAM_REQUEST_READ
(:mod:`companion.mavlink.autopilot_limits`).
"""

from __future__ import annotations

import logging
import math

from companion.config import MavlinkSection
from companion.mavlink import constants as mc
from companion.mavlink.autopilot_limits import AutopilotLimits
from companion.mavlink.message import Message
from companion.mavlink.outbox import Outbox
from companion.mavlink.streams import StreamWatch
from companion.stats import ServiceStats

__all__ = ["STREAM_IDS", "WATCHED_STREAMS", "Requests"]

#: Streams the companion asks for, with MAV_CMD_SET_MESSAGE_INTERVAL.
#: ATTITUDE and VFR_HUD: for the flight report, from the tlog; FENCE_STATUS: the stand-down.
STREAM_IDS = (mc.MSG_ID_GLOBAL_POSITION_INT, mc.MSG_ID_ATTITUDE, mc.MSG_ID_VFR_HUD,
              mc.MSG_ID_WIND, mc.MSG_ID_FENCE_STATUS, mc.MSG_ID_ADSB_VEHICLE)
#: The periodic ones, watched until they come at the rate asked (companion.mavlink.streams).
WATCHED_STREAMS = {"GLOBAL_POSITION_INT": mc.MSG_ID_GLOBAL_POSITION_INT,
                   "ATTITUDE": mc.MSG_ID_ATTITUDE, "VFR_HUD": mc.MSG_ID_VFR_HUD,
                   "WIND": mc.MSG_ID_WIND}

log = logging.getLogger("companion.mavlink.vehicle")


class Requests:
    """The port's requests to the autopilot, through ``outbox``; ``streams`` is the
    watch of what came, ``limits`` what the autopilot said of its limits."""

    def __init__(self, outbox: Outbox, streams: StreamWatch, limits: AutopilotLimits,
                 mav: MavlinkSection, stats: ServiceStats) -> None:
        self.outbox = outbox
        self.streams = streams
        self.limits = limits
        self.mav = mav
        self.stats = stats
        self.home_asked = -math.inf  # wall time of the last HOME_POSITION request

    def ask_limits(self, now: float) -> None:
        """PARAM_REQUEST_READ of the limits still unknown (when due)."""
        for name in self.limits.due(now):
            self.outbox.to_autopilot("PARAM_REQUEST_READ", param_id=name, param_index=-1)

    def ask_streams(self, now: float, autopilot_t: float | None, home_known: bool) -> None:
        """Ask for the streams (and HOME_POSITION unless ``home_known``); a new
        connection or autopilot clock, so the stream watch starts over."""
        for msg_id in STREAM_IDS:
            self._ask_stream(msg_id)
        self.outbox.command_long(mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MSG_ID_HEARTBEAT, 1e6)
        self.streams.asked(WATCHED_STREAMS, autopilot_t, now, fresh=True)
        self._ask_home(now, home_known)

    def ask_again(self, now: float, autopilot_t: float | None, home_known: bool) -> None:
        """Requests lost on the link go again: the streams short of their rate
        (companion.mavlink.streams), and HOME_POSITION while it has not come."""
        names = self.streams.due(autopilot_t, now)
        for name in names:
            self._ask_stream(WATCHED_STREAMS[name])
            self.stats.stream_requests_repeated += 1
        if names:
            self.streams.asked(names, autopilot_t, now)
            log.debug("streams asked for again: %s", ", ".join(names))
        if now - self.home_asked >= self.mav.link_timeout_s:
            self._ask_home(now, home_known)

    def seen(self, msg: Message, vehicle_id: int | None, autopilot_t: float | None) -> None:
        """One arrival of a watched stream: counted when it is the autopilot's, at its
        own stamp where it has one, else at ``autopilot_t`` (the latest position's)."""
        if msg.src_system != vehicle_id or msg.src_component != self.mav.autopilot_component:
            return
        stamp = msg.get("time_boot_ms")
        t = stamp * 1e-3 if isinstance(stamp, int) and stamp >= 0 else autopilot_t
        if t is not None:
            self.streams.seen(msg.name, t)

    def _ask_stream(self, msg_id: int) -> None:
        interval_us = 1e6 / self.mav.stream_rate_hz
        self.outbox.command_long(mc.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def _ask_home(self, now: float, home_known: bool) -> None:
        if not home_known:  # the origin (unless configured) and FENCE_RADIUS's centre
            self.outbox.command_long(mc.MAV_CMD_REQUEST_MESSAGE, mc.MSG_ID_HOME_POSITION)
            self.home_asked = now
