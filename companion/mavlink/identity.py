"""Which sender is the vehicle's autopilot: its address and system id, from its stream.

A stranger must not own the companion by speaking first, so no single frame decides.
:class:`IdentityBook` keeps one :class:`Candidate` per source address (a UDP peer; a
link with one peer, serial or ``udpout``, is one candidate) with the evidence of what
it sent, and :meth:`IdentityBook.decide` applies one rule to it (pure: every method
takes the time, nothing here does I/O besides logging):

* **An autopilot heartbeat** is a HEARTBEAT from the autopilot component whose
  ``autopilot`` is ArduPilot and whose ``type`` is a fixed wing or a VTOL type (what
  ArduPlane reports: ``MAV_TYPE_FIXED_WING`` unless ``Q_MAV_TYPE`` says otherwise),
  from the pinned system id when one is configured.
* **A candidate's system** is the first system heard sending autopilot heartbeats
  there; it is replaced only once it has been silent for ``silence_s`` while another
  one is heard. It is **confirmed** by its position stream: GLOBAL_POSITION_INT from
  the same system and component, within ``window_s`` of a heartbeat.
* **Refused** (an open address only): more than ``max_unparsed`` of its frames fail
  to parse (``mostly_unparsed``; a well-formed frame of a message outside the dialect
  is not a parse failure), frames from more than ``max_systems`` system ids within
  ``window_s`` (``several_systems``; not counted when the system id is pinned), two
  confirmed autopilots (``two_autopilots``), or no autopilot heartbeat within
  ``silence_s`` (``no_autopilot_heartbeat``; a newcomer has ``silence_s`` to send one).
* **The lock**: an unrefused candidate whose system is confirmed and that has been
  heard for ``min_age_s`` is locked onto. Until then the unrefused candidate with the
  latest autopilot heartbeat is the *provisional* peer: it may be sent heartbeats and
  stream requests only (:func:`may_precede_confirmation`), which is what makes a
  lockstep autopilot that waits to hear the companion start its position stream. The
  lock holds while the locked address keeps sending clean traffic; once it has been
  silent for ``silence_s`` another candidate may take over, and its identity is
  learned again from its own stream.
* **Two autopilots on the locked address** (a second system id confirmed while the
  first is still heard): :attr:`Identity.conflict` says so, and the vehicle stands
  down until one of them has been silent for ``window_s`` or the operator pins one.

A stranger that imitates a whole coherent stream (heartbeats and positions, nothing
else) cannot be told from the autopilot this way: pin ``mavlink.system_id`` and
``mavlink.peer``, or require signing (docs/reliability.md, *Threat model*).
"""

from __future__ import annotations

import logging
import math
from collections import Counter, OrderedDict
from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from companion.mavlink import constants as mc
from companion.mavlink.message import Message

log = logging.getLogger(__name__)

__all__ = ["LINK", "PLANE_TYPES", "Candidate", "Identity", "IdentityBook", "Rules",
           "autopilot_heartbeat_refusal", "format_address", "may_precede_confirmation",
           "parse_peer", "reports_autopilot_state"]

#: The one candidate of a link with a single peer (serial, tcp, udpout, a pinned peer).
LINK = "link"
#: HEARTBEAT types ArduPlane reports: fixed wing (the default, ``Q_MAV_TYPE`` 0) and
#: the VTOL types 19-25 (VTOL_TAILSITTER_DUOROTOR .. VTOL_RESERVED5).
PLANE_TYPES = frozenset({mc.MAV_TYPE_FIXED_WING, *range(19, 26)})
#: What may be sent to a provisional peer: heartbeats and stream requests.
_PROVISIONAL_MESSAGES = frozenset({"HEARTBEAT", "REQUEST_DATA_STREAM"})
_PROVISIONAL_COMMANDS = frozenset({mc.MAV_CMD_SET_MESSAGE_INTERVAL, mc.MAV_CMD_REQUEST_MESSAGE})
_MAX_SYSTEMS_KEPT = 256
_MAX_REFUSAL_LOGS = 50


def format_address(address: Hashable | None) -> str:
    """``host:port`` for a UDP address, the name otherwise."""
    if isinstance(address, tuple) and len(address) == 2:
        host, port = address
        return f"[{host}]:{port}" if ":" in str(host) else f"{host}:{port}"
    return "-" if address is None else str(address)


def parse_peer(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 in brackets, as ``mavlink.peer`` is validated) as (host, port)."""
    host, _, port = text.rpartition(":")
    return host.strip("[]"), int(port)


def autopilot_heartbeat_refusal(msg: Message, autopilot_component: int) -> str | None:
    """Why ``msg`` (a HEARTBEAT) is not an ArduPlane autopilot's; None when it is."""
    try:
        autopilot, kind = int(msg["autopilot"]), int(msg["type"])
    except (KeyError, TypeError, ValueError):
        return "heartbeat_malformed"
    if msg.src_system == 0:
        return "bad_system_id"
    if msg.src_component != autopilot_component:
        return "heartbeat_not_autopilot_component"
    if autopilot != mc.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "heartbeat_not_ardupilot"
    if kind not in PLANE_TYPES:
        return "heartbeat_not_a_plane"
    return None


def reports_autopilot_state(msg: Message, autopilot_component: int) -> bool:
    """Whether a HEARTBEAT of the vehicle's system gives its autopilot's mode and arming:
    from the autopilot component, not a GCS or an onboard controller. (Adopting the
    identity takes more: :func:`autopilot_heartbeat_refusal`.)"""
    return (msg.src_component == autopilot_component
            and int(msg["autopilot"]) != mc.MAV_AUTOPILOT_INVALID
            and int(msg["type"]) not in (mc.MAV_TYPE_GCS, mc.MAV_TYPE_ONBOARD_CONTROLLER))


def may_precede_confirmation(name: str, fields: Mapping[str, Any]) -> bool:
    """Whether ``name`` may go to a provisional peer (heartbeats, stream requests)."""
    if name in _PROVISIONAL_MESSAGES:
        return True
    return name == "COMMAND_LONG" and fields.get("command") in _PROVISIONAL_COMMANDS


@dataclass(frozen=True, slots=True)
class Rules:
    """The thresholds of the rule (see the module docstring)."""

    silence_s: float = 3.0
    window_s: float = 10.0
    min_age_s: float = 0.5
    decay_s: float = 5.0  # time constant of the parsed / unparsed frame counts
    max_systems: int = 3
    max_unparsed: float = 0.25
    min_unparsed: int = 3  # unparsed frames before the ratio counts
    max_candidates: int = 64
    forget_s: float = 60.0  # a candidate silent this long is forgotten


@dataclass(frozen=True, slots=True)
class Identity:
    """The decision: the autopilot's system id and address, and how sure it is.

    ``trusted``: the address is given (configuration, a link with one peer) or locked
    by its stream, so anything may be sent there; a provisional peer is neither.
    ``conflict``: why the vehicle must stand down (two autopilots), or empty.
    """

    system: int | None = None
    address: Hashable | None = None
    confirmed: bool = False
    trusted: bool = False
    conflict: str = ""

    @property
    def usable(self) -> bool:
        """Whether the vehicle may act on this system's traffic (not command: see
        :meth:`why_not`)."""
        return self.system is not None and (self.confirmed or self.trusted)

    def why_not(self) -> str:
        """Why commanding is off for identity reasons ("" when it is not)."""
        if self.conflict:
            return self.conflict
        if self.system is None:
            return "no autopilot yet"
        return "" if self.confirmed else "autopilot not confirmed"

    def describe(self) -> str:
        if self.system is None:
            return "none"
        state = ("conflict" if self.conflict else "confirmed" if self.confirmed
                 else "provisional")
        return f"system {self.system} at {format_address(self.address)} ({state})"


@dataclass(slots=True)
class _Stream:
    """One system's autopilot traffic on one address: last heartbeat and position."""

    heartbeat_at: float = -math.inf
    position_at: float = -math.inf


@dataclass(slots=True)
class Candidate:
    """One source address and the evidence of what it sent."""

    address: Hashable
    trusted: bool
    first_at: float
    last_at: float = -math.inf
    datagrams: int = 0
    parsed: float = 0.0  # decayed counts (time constant Rules.decay_s)
    unparsed: float = 0.0
    system: int | None = None  # the system its autopilot heartbeats name
    confirmed: bool = False
    systems: dict[int, float] = field(default_factory=dict)  # system id -> last seen
    streams: dict[int, _Stream] = field(default_factory=dict)
    refused: Counter[str] = field(default_factory=Counter)  # datagrams, by reason
    heartbeats_refused: Counter[str] = field(default_factory=Counter)
    _decayed_at: float = -math.inf
    _recent_systems: int = 0  # system ids seen within the window, counted at most
    _counted_at: float = -math.inf  # every 0.1 s (a flood must not cost more)

    def observe(self, now: float, messages: Iterable[Message], unparsed: int, rules: Rules,
                pinned: int | None, autopilot_component: int) -> None:
        if self._decayed_at > -math.inf:
            k = math.exp(-max(0.0, now - self._decayed_at) / rules.decay_s)
            self.parsed, self.unparsed = self.parsed * k, self.unparsed * k
        self._decayed_at = self.last_at = now
        self.datagrams += 1
        self.unparsed += unparsed
        for msg in messages:
            self.parsed += 1
            sysid = msg.src_system
            if sysid not in self.systems:
                self._counted_at = -math.inf
            if sysid in self.systems or len(self.systems) < _MAX_SYSTEMS_KEPT:
                self.systems[sysid] = now
            if pinned is not None and sysid != pinned:
                if msg.name == "HEARTBEAT":
                    self.heartbeats_refused["heartbeat_not_pinned_system"] += 1
                continue
            if msg.name == "HEARTBEAT":
                why = autopilot_heartbeat_refusal(msg, autopilot_component)
                if why is None:
                    self._stream(sysid).heartbeat_at = now
                else:
                    self.heartbeats_refused[why] += 1
            elif (msg.name == "GLOBAL_POSITION_INT" and sysid != 0
                  and msg.src_component == autopilot_component):
                self._stream(sysid).position_at = now
        self._elect(now, rules)

    def _stream(self, sysid: int) -> _Stream:
        st = self.streams.get(sysid)
        if st is None:
            st = self.streams[sysid] = _Stream()
        return st

    def _elect(self, now: float, rules: Rules) -> None:
        heard = {s: st.heartbeat_at for s, st in self.streams.items()
                 if now - st.heartbeat_at <= rules.silence_s}
        if heard and (self.system is None or self.system not in heard):
            latest = max(heard, key=lambda s: heard[s])
            if latest != self.system:
                self.system, self.confirmed = latest, False
        if self.system is not None and not self.confirmed:
            self.confirmed = self.coherent(self.system, now, rules)

    def coherent(self, sysid: int, now: float, rules: Rules) -> bool:
        """Heartbeats and positions of ``sysid`` both heard within the window."""
        st = self.streams.get(sysid)
        return (st is not None and now - st.heartbeat_at <= rules.window_s
                and now - st.position_at <= rules.window_s)

    def rival(self, now: float, rules: Rules) -> int | None:
        """Another confirmed autopilot system while ours is still heard, if any."""
        own = self.streams.get(self.system) if self.system is not None else None
        if own is None or now - own.heartbeat_at > rules.window_s:
            return None
        others = [s for s in self.streams if s != self.system and self.coherent(s, now, rules)]
        return min(others) if others else None

    def dirt(self, now: float, rules: Rules, pinned: int | None) -> str | None:
        """Why this address's traffic does not look like one autopilot's, if it does not."""
        if self.trusted:
            return None
        bad, total = self.unparsed, self.unparsed + self.parsed
        if bad >= rules.min_unparsed and bad > rules.max_unparsed * total:
            return "mostly_unparsed"
        if pinned is None and self._systems_within(now, rules.window_s) > rules.max_systems:
            return "several_systems"
        return None

    def _systems_within(self, now: float, window: float) -> int:
        if now - self._counted_at > 0.1 or now < self._counted_at:
            self._recent_systems = sum(now - t <= window for t in self.systems.values())
            self._counted_at = now
        return self._recent_systems

    def verdict(self, now: float, rules: Rules, pinned: int | None) -> str | None:
        """Why this candidate may not be the peer now; None when it may."""
        dirt = self.dirt(now, rules, pinned)
        if dirt is not None:
            return dirt
        st = self.streams.get(self.system) if self.system is not None else None
        if st is None:  # no autopilot heartbeat yet: a newcomer may still send one
            young = now - self.first_at <= rules.silence_s and not self.heartbeats_refused
            return None if young else "no_autopilot_heartbeat"
        if now - st.heartbeat_at > rules.silence_s:
            return "no_autopilot_heartbeat"
        if not self.trusted and self.rival(now, rules) is not None:
            return "two_autopilots"
        return None


class IdentityBook:
    """The candidates of one link and the rule over them (see the module docstring).

    ``open_``: addresses compete (a ``udpin`` link); otherwise the link has one given
    peer, :data:`LINK`, trusted as an address (its system id still comes from its
    stream). ``system_id``: the pinned system id, or None.
    """

    def __init__(self, *, open_: bool = True, system_id: int | None = None,
                 autopilot_component: int = mc.MAV_COMP_ID_AUTOPILOT1,
                 rules: Rules | None = None) -> None:
        self.open = open_
        self.pinned = system_id
        self.autopilot_component = autopilot_component
        self.rules = rules or Rules()
        self.candidates: OrderedDict[Hashable, Candidate] = OrderedDict()
        self.locked: Hashable | None = None
        self.current = Identity()
        self._logged: set[tuple[Hashable, str]] = set()

    def _candidate(self, address: Hashable, now: float) -> Candidate:
        c = self.candidates.get(address)
        if c is None:
            if len(self.candidates) >= self.rules.max_candidates:
                keep = (self.locked, self.current.address)
                victim = next((a for a in self.candidates if a not in keep), None)
                if victim is not None:
                    del self.candidates[victim]
            c = self.candidates[address] = Candidate(address, not self.open, now)
            if not self.open:
                self.locked = address
        else:
            self.candidates.move_to_end(address)
        return c

    def observe(self, address: Hashable, now: float, messages: Iterable[Message],
                unparsed: int = 0) -> str | None:
        """Take one datagram (or one message) from ``address``: its accepted messages
        and how many frames in it failed to parse. Returns the candidate's verdict
        (None: it may be the peer), counted by reason when it is a refusal."""
        c = self._candidate(address, now)
        c.observe(now, messages, unparsed, self.rules, self.pinned, self.autopilot_component)
        verdict = c.verdict(now, self.rules, self.pinned)
        if verdict is not None and address != self.locked:
            c.refused[verdict] += 1
            self._log_refusal(c, verdict)
        return verdict

    def drop_unread(self, address: Hashable, now: float) -> None:
        """Count a datagram from ``address`` dropped unread (another peer is locked)."""
        c = self._candidate(address, now)
        c.last_at = now
        c.datagrams += 1
        c.refused["peer_locked"] += 1

    def live_lock(self, now: float) -> Hashable | None:
        """The locked address while it is heard (others need not even be read)."""
        c = self.candidates.get(self.locked) if self.locked is not None else None
        if c is None or now - c.last_at > self.rules.silence_s:
            return None
        return self.locked

    def decide(self, now: float) -> Identity:
        """The identity now (see the module docstring); logs each change."""
        r = self.rules
        self._forget(now)
        locked = self.candidates.get(self.locked) if self.locked is not None else None
        if locked is not None and self.open:
            dirt = locked.dirt(now, r, self.pinned)
            silent = now - locked.last_at
            if dirt is not None:
                log.warning("peer %s unlocked: %s", format_address(locked.address), dirt)
                locked = None
            elif silent > r.silence_s and self._best(now, exclude=locked.address) is not None:
                log.warning("peer %s silent for %.1f s: looking for the autopilot again",
                            format_address(locked.address), silent)
                locked = None
            if locked is None:
                self.locked = None
        if locked is None and self.open:
            best = self._best(now)
            if best is not None and best.confirmed and now - best.first_at >= r.min_age_s:
                self.locked, locked = best.address, best
                log.info("locked onto %s: system %d, confirmed by its heartbeat and "
                         "position stream", format_address(best.address), best.system)
        if locked is not None and locked.system is not None:
            rival = locked.rival(now, r)
            conflict = (f"2 autopilots ({locked.system}, {rival}): pin system_id"
                        if rival is not None else "")
            ident = Identity(locked.system, locked.address, locked.confirmed, True, conflict)
        elif locked is None and (best := self._best(now)) is not None:
            ident = Identity(best.system, best.address)
        else:
            ident = Identity()
        if (ident.system is not None and not ident.trusted
                and (ident.address, "provisional") not in self._logged
                and len(self._logged) < _MAX_REFUSAL_LOGS):
            self._logged.add((ident.address, "provisional"))
            log.info("provisional peer %s (system %s): heartbeats and stream requests "
                     "only, until its position stream confirms it",
                     format_address(ident.address), ident.system)
        self.current = ident
        return ident

    def _best(self, now: float, exclude: Hashable | None = None) -> Candidate | None:
        """The unrefused candidate to prefer: confirmed first, then the latest heartbeat."""
        best: Candidate | None = None
        key: tuple[bool, float] = (False, -math.inf)
        for c in self.candidates.values():
            if c.address == exclude or c.system is None:
                continue
            if c.verdict(now, self.rules, self.pinned) is not None:
                continue
            k = (c.confirmed, c.streams[c.system].heartbeat_at)
            if best is None or k > key:
                best, key = c, k
        return best

    def _forget(self, now: float) -> None:
        stale = [a for a, c in self.candidates.items()
                 if a != self.locked and now - c.last_at > self.rules.forget_s]
        for a in stale:
            del self.candidates[a]

    def _log_refusal(self, c: Candidate, reason: str) -> None:
        if (c.address, reason) in self._logged or len(self._logged) >= _MAX_REFUSAL_LOGS:
            return
        self._logged.add((c.address, reason))
        detail = {"mostly_unparsed": f"{c.unparsed:.0f} of {c.unparsed + c.parsed:.0f} "
                                     "recent frames unparsed",
                  "several_systems": f"{len(c.systems)} system ids seen",
                  "no_autopilot_heartbeat": "heartbeats refused: "
                                            f"{dict(c.heartbeats_refused) or 'none sent'}",
                  }.get(reason, f"system {c.system}")
        log.warning("peer %s refused: %s (%s)", format_address(c.address), reason, detail)

    def report(self) -> list[dict[str, Any]]:
        """Every candidate considered: its state and why it was refused, for the logs."""
        out = []
        for c in self.candidates.values():
            state = ("locked" if c.address == self.locked else
                     "provisional" if c.address == self.current.address else "candidate")
            out.append({"peer": format_address(c.address), "state": state,
                        "system": c.system, "datagrams": c.datagrams,
                        "refused": dict(c.refused), "heartbeats_refused":
                        dict(c.heartbeats_refused)})
        return out
