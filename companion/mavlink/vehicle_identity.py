"""The vehicle port's side of the identity rule: which book, and following its decision.

A ``multi_peer`` link (a listening UDP socket) chooses its peer by an
:class:`~companion.mavlink.identity.IdentityBook` (or has it pinned by ``mavlink.peer``);
any other link has one peer, whose messages are fed to a book of one candidate here.
:class:`VehicleIdentity` reads the decision, logs every change (learned, confirmed,
re-established, dropped, conflict), times the stream requests to a provisional peer
and warns, now and then, about refused senders.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

from companion.config import MavlinkSection
from companion.mavlink.identity import LINK, Identity, IdentityBook, Rules, parse_peer
from companion.mavlink.message import Message
from companion.mavlink.transports.base import Link

log = logging.getLogger(__name__)

__all__ = ["SUSPECT_LINK_REJECTS", "IdentityChange", "VehicleIdentity"]

#: Link rejections that suggest injection (vs. line noise); warned about periodically,
#: with the ``peer_<reason>`` refusals of the identity book.
SUSPECT_LINK_REJECTS = ("unsigned", "bad_signature", "replay", "foreign_peer")
LINK_REJECT_LOG_PERIOD_S = 10.0
#: Stream requests go to a provisional peer this often until its positions confirm it.
PROVISIONAL_REQUEST_PERIOD_S = 1.0


@dataclass(frozen=True, slots=True)
class IdentityChange:
    """What the port must do about a change: drop the setpoint held (a conflict, or
    no identity), and reset the track (another vehicle than before)."""

    old: Identity
    new: Identity
    stand_down: bool
    new_vehicle: bool


class VehicleIdentity:
    """The identity decision as the vehicle port follows it (see the module docstring).

    ``vehicle_id`` is the system id the port speaks to and listens to: the pinned one,
    else the decision's (the link speaks as it too).
    """

    def __init__(self, link: Link, mav: MavlinkSection) -> None:
        self.link = link
        self.pinned = self.vehicle_id = mav.system_id
        if mav.system_id is not None:
            link.set_system_id(mav.system_id)
        self._last_system: int | None = None
        self._read: Callable[[float], Identity] | None = None
        if link.multi_peer and mav.peer is None:
            self.book = IdentityBook(open_=True, system_id=mav.system_id,
                                     autopilot_component=mav.autopilot_component,
                                     rules=Rules(silence_s=link.relock_after_s))
            link.use_identity(self.book)
            self._read = lambda _now: link.current_identity()
        else:
            if link.multi_peer:
                link.pin_peer(*parse_peer(str(mav.peer)))
            elif mav.peer is not None:
                log.warning("mavlink.peer %s ignored: only a udpin link has a choice of peer",
                            mav.peer)
            self.book = IdentityBook(open_=False, system_id=mav.system_id,
                                     autopilot_component=mav.autopilot_component)
        self.current = Identity()
        self._asked_at = -math.inf
        self._suspect_logged = 0
        self._suspect_log_at = -math.inf

    def observe(self, msg: Message, now: float) -> None:
        """Feed one message of a link with one peer (a listening UDP link feeds itself)."""
        if self._read is None:
            self.book.observe(LINK, now, (msg,))

    def update(self, now: float) -> IdentityChange | None:
        """Read the decision and follow it; what changed (each change logged), if any."""
        new = self.book.decide(now) if self._read is None else self._read(now)
        old, self.current = self.current, new
        if new == old:
            return None
        if new.conflict != old.conflict:
            if new.conflict:
                log.warning("standing down, nothing commanded: %s (%s); pin "
                            "mavlink.system_id", new.conflict, new.describe())
            else:
                log.warning("autopilot conflict over: %s", new.describe())
        if (new.system, new.address) != (old.system, old.address):
            if new.system is None:
                log.warning("vehicle identity %s dropped: its autopilot is gone or refused",
                            old.describe())
            elif old.system is not None and new.system != old.system:
                log.warning("vehicle identity changed: system %d -> %s", old.system,
                            new.describe())
            else:
                log.info("vehicle system id %d learned from the autopilot stream: %s",
                         new.system, new.describe())
        elif new.confirmed and not old.confirmed:
            log.info("vehicle identity confirmed by its position stream: %s", new.describe())
        new_vehicle = (new.system is not None and self._last_system is not None
                       and new.system != self._last_system)
        if new.system is None:
            self.vehicle_id = self.pinned
        else:
            if new.system != self.vehicle_id:
                self.link.set_system_id(new.system)
            self.vehicle_id = self._last_system = new.system
        return IdentityChange(old, new, bool(new.conflict) or new.system is None, new_vehicle)

    def streams_due(self, now: float) -> bool:
        """Whether to (re-)request the streams of a provisional peer now."""
        ident = self.current
        if ident.system is None or ident.usable:
            return False
        if now - self._asked_at < PROVISIONAL_REQUEST_PERIOD_S:
            return False
        self._asked_at = now
        return True

    def report_link_rejects(self, rejected: Counter[str], now: float) -> None:
        """Warn (at most every LINK_REJECT_LOG_PERIOD_S) while frames failing signing,
        arriving from a stranger's address or from a refused peer are being dropped:
        someone may be injecting. Names the refused peers and why."""
        suspect = {r: n for r, n in rejected.items()
                   if r in SUSPECT_LINK_REJECTS or r.startswith("peer_")}
        count = sum(suspect.values())
        if count <= self._suspect_logged or now - self._suspect_log_at < LINK_REJECT_LOG_PERIOD_S:
            return
        log.warning("link rejected %s so far (unsigned, wrongly signed, replayed or "
                    "foreign-address MAVLink input)", suspect)
        refused = [p for p in self.book.report() if p["refused"]]
        if refused:
            log.warning("peers refused so far: %s", "; ".join(
                f"{p['peer']} (system {p['system']}, {p['datagrams']} datagrams): "
                f"{p['refused']}" for p in refused[:8]))
        self._suspect_logged = count
        self._suspect_log_at = now
