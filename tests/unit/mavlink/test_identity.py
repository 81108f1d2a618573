"""The identity rule (companion/mavlink/identity.py), on explicit times: who is the
autopilot, when a peer is locked onto, refused, replaced, and when two autopilots compete."""

from __future__ import annotations

from typing import Any

import pytest

from companion.mavlink import constants as mc
from companion.mavlink.identity import (
    LINK,
    PLANE_TYPES,
    IdentityBook,
    Rules,
    autopilot_heartbeat_refusal,
    may_precede_confirmation,
    parse_peer,
)
from companion.mavlink.message import Message

STRANGER = ("10.0.0.66", 40000)
AUTOPILOT = ("10.0.0.1", 14550)
OTHER = ("10.0.0.2", 14551)


def hb(sysid: int = 1, comp: int = 1, **over: Any) -> Message:
    fields = {"type": mc.MAV_TYPE_FIXED_WING, "autopilot": mc.MAV_AUTOPILOT_ARDUPILOTMEGA,
              "base_mode": 0x81, "custom_mode": mc.PLANE_MODE_GUIDED, "system_status": 4,
              "mavlink_version": 3, **over}
    return Message("HEARTBEAT", fields, src_system=sysid, src_component=comp)


def pos(sysid: int = 1, comp: int = 1) -> Message:
    return Message("GLOBAL_POSITION_INT", {"time_boot_ms": 0, "lat": 0, "lon": 0},
                   src_system=sysid, src_component=comp)


def msg(sysid: int, name: str = "ATTITUDE") -> Message:
    return Message(name, {}, src_system=sysid, src_component=1)


def stream(book: IdentityBook, addr: Any, t0: float, t1: float, sysid: int = 1,
           dt: float = 0.1) -> float:
    """The autopilot ``sysid`` at ``addr`` from t0 to t1: positions at 10 Hz, 1 Hz heartbeats."""
    t, k = t0, 0
    while t <= t1 + 1e-9:
        book.observe(addr, t, [hb(sysid)] if k % 10 == 0 else [pos(sysid)])
        t, k = round(t + dt, 9), k + 1
    return t


# -- what counts as the autopilot's heartbeat -------------------------------------------


@pytest.mark.parametrize(("over", "comp", "sysid", "why"), [
    ({}, 1, 1, None),
    ({"type": 21}, 1, 1, None),  # VTOL_TILTROTOR (Q_MAV_TYPE 21)
    ({"type": mc.MAV_TYPE_GCS, "autopilot": mc.MAV_AUTOPILOT_INVALID}, 1, 1,
     "heartbeat_not_ardupilot"),
    ({"type": 2}, 1, 1, "heartbeat_not_a_plane"),  # a quadrotor
    ({"autopilot": 12}, 1, 1, "heartbeat_not_ardupilot"),  # PX4
    ({}, 191, 1, "heartbeat_not_autopilot_component"),
    ({}, 1, 0, "bad_system_id"),
])
def test_autopilot_heartbeat(over: dict[str, Any], comp: int, sysid: int,
                             why: str | None) -> None:
    assert autopilot_heartbeat_refusal(hb(sysid, comp, **over), 1) == why


def test_plane_types_are_fixed_wing_and_the_vtol_types() -> None:
    assert {1, 19, 20, 21, 22, 23, 24, 25} == PLANE_TYPES


def test_a_provisional_peer_may_only_be_sent_heartbeats_and_stream_requests() -> None:
    assert may_precede_confirmation("HEARTBEAT", {})
    assert may_precede_confirmation("COMMAND_LONG", {"command": mc.MAV_CMD_SET_MESSAGE_INTERVAL})
    assert may_precede_confirmation("COMMAND_LONG", {"command": mc.MAV_CMD_REQUEST_MESSAGE})
    assert not may_precede_confirmation("COMMAND_LONG", {"command": mc.MAV_CMD_DO_SET_MODE})
    for name in ("SET_ATTITUDE_TARGET", "COMMAND_INT", "STATUSTEXT", "MISSION_REQUEST_LIST"):
        assert not may_precede_confirmation(name, {"command": mc.MAV_CMD_SET_MESSAGE_INTERVAL})


def test_parse_peer() -> None:
    assert parse_peer("192.168.1.10:14550") == ("192.168.1.10", 14550)
    assert parse_peer("[::1]:14550") == ("::1", 14550)


# -- an open address (udpin) ------------------------------------------------------------


def test_one_heartbeat_makes_a_provisional_peer_never_a_lock() -> None:
    book = IdentityBook()
    assert book.observe(AUTOPILOT, 0.0, [hb()]) is None
    ident = book.decide(0.0)
    assert (ident.system, ident.address) == (1, AUTOPILOT)
    assert not ident.confirmed and not ident.trusted and not ident.usable
    assert ident.why_not() == "autopilot not confirmed"
    assert book.locked is None
    for t in (1.0, 2.0):  # heartbeats alone never confirm
        book.observe(AUTOPILOT, t, [hb()])
        assert not book.decide(t).confirmed


def test_the_position_stream_confirms_once_heard_for_min_age() -> None:
    book = IdentityBook(rules=Rules(min_age_s=0.5))
    book.observe(AUTOPILOT, 0.0, [hb()])
    book.observe(AUTOPILOT, 0.1, [pos()])
    assert not book.decide(0.1).confirmed  # a heartbeat and a position 0.1 s apart: not yet
    ident = book.decide(0.6)
    assert ident.confirmed and ident.trusted and ident.usable and ident.why_not() == ""
    assert book.locked == AUTOPILOT and book.live_lock(0.6) == AUTOPILOT


def test_positions_of_another_system_or_component_do_not_confirm() -> None:
    book = IdentityBook(rules=Rules(min_age_s=0.0))
    book.observe(AUTOPILOT, 0.0, [hb(), pos(sysid=2), pos(comp=25)])
    assert not book.decide(1.0).confirmed


def test_a_stranger_speaking_first_with_garbage_is_refused_the_autopilot_locks() -> None:
    book = IdentityBook()
    book.observe(STRANGER, 0.0, [hb(42)])  # a clean ArduPilot GUIDED heartbeat first
    assert book.decide(0.0).system == 42  # provisional for now: nothing may be commanded
    for i in range(6):
        book.observe(STRANGER, 0.01 * (i + 1), [], unparsed=3)  # then garbage
    assert book.observe(STRANGER, 0.1, [hb(42)]) == "mostly_unparsed"
    assert book.decide(0.1).system is None  # 42 is not kept
    t = stream(book, AUTOPILOT, 0.5, 2.0)
    book.observe(STRANGER, t, [hb(42), pos(42)])  # the stranger goes on: refused
    ident = book.decide(t)
    assert (ident.system, ident.address, ident.confirmed) == (1, AUTOPILOT, True)
    assert book.candidates[STRANGER].refused["mostly_unparsed"] >= 2
    report = {r["peer"]: r for r in book.report()}
    assert report["10.0.0.1:14550"]["state"] == "locked"
    assert report["10.0.0.66:40000"]["refused"]["mostly_unparsed"] >= 2


def test_positions_before_the_first_heartbeat_wait_a_sender_without_one_is_refused() -> None:
    book = IdentityBook()
    assert book.observe(AUTOPILOT, 0.0, [pos()]) is None  # an autopilot's stream may start so
    assert book.observe(OTHER, 0.0, [msg(255, "PARAM_VALUE")]) is None
    book.observe(AUTOPILOT, 0.5, [hb()])
    assert book.decide(0.6).confirmed  # the early position counts
    assert book.observe(OTHER, 3.5, [msg(255, "PARAM_VALUE")]) == "no_autopilot_heartbeat"


def test_a_well_formed_stranger_of_several_system_ids_is_refused() -> None:
    book = IdentityBook()
    book.observe(STRANGER, 0.0, [msg(s) for s in (7, 99, 200, 3)] + [hb(42)])
    assert book.observe(STRANGER, 0.1, [hb(42), pos(42)]) == "several_systems"
    assert book.decide(2.0).system is None


def test_a_peer_may_carry_a_few_systems_a_router_with_a_gcs() -> None:
    book = IdentityBook()
    book.observe(AUTOPILOT, 0.0, [msg(255, "HEARTBEAT"), msg(250)])  # GCS and another tool
    stream(book, AUTOPILOT, 0.0, 1.0)
    assert book.decide(1.0).confirmed


def test_a_stranger_imitating_the_autopilot_with_a_clean_stream_is_not_told_apart() -> None:
    """The documented limit: without signing or pinning a coherent imitation wins."""
    book = IdentityBook()
    stream(book, STRANGER, 0.0, 1.0, sysid=42)
    assert book.decide(1.0).system == 42


def test_heartbeats_alone_never_beat_a_coherent_stream() -> None:
    """A second GCS or a mis-routed ground station claiming to be a plane (heartbeats
    only, from its own address, first) does not keep the autopilot from the lock."""
    book = IdentityBook()
    book.observe(STRANGER, 0.0, [hb(42)])
    t = 0.2
    while t < 2.0:
        book.observe(STRANGER, t, [hb(42)])
        book.observe(AUTOPILOT, t + 0.05, [hb(1)])
        book.observe(AUTOPILOT, t + 0.1, [pos(1)])
        t += 0.2
    ident = book.decide(t)
    assert (ident.system, ident.address, ident.confirmed) == (1, AUTOPILOT, True)


def test_pinned_system_ignores_a_strangers_heartbeat_from_the_first_frame() -> None:
    book = IdentityBook(system_id=1)
    assert book.observe(STRANGER, 0.0, [hb(42), pos(42)]) == "no_autopilot_heartbeat"
    assert book.decide(0.0).system is None
    assert book.candidates[STRANGER].heartbeats_refused["heartbeat_not_pinned_system"] == 1
    # Several system ids do not refuse a peer when the id is pinned (only its frames count).
    book.observe(AUTOPILOT, 0.1, [msg(s) for s in (7, 99, 200, 3)])
    stream(book, AUTOPILOT, 0.1, 1.0)
    assert book.decide(1.0).system == 1 and book.current.confirmed


def test_a_live_lock_is_kept_then_the_next_autopilot_is_learned_from_its_own_stream() -> None:
    book = IdentityBook(rules=Rules(silence_s=3.0))
    t = stream(book, STRANGER, 0.0, 1.0, sysid=42)
    assert book.decide(t).system == 42 and book.locked == STRANGER
    stream(book, AUTOPILOT, t, t + 1.0)  # another autopilot while the lock is live
    assert book.decide(t + 1.0).system == 42
    # The locked peer falls silent: after 3 s the other one is provisional, then locked.
    t2 = t + 3.2
    book.observe(AUTOPILOT, t2, [hb(1)])
    assert book.live_lock(t2) is None
    ident = book.decide(t2)
    assert (ident.system, ident.address) == (1, AUTOPILOT)  # never 42 again
    stream(book, AUTOPILOT, t2 + 0.1, t2 + 1.0)
    assert book.decide(t2 + 1.0).confirmed and book.locked == AUTOPILOT


def test_a_silent_lock_with_nobody_else_is_kept() -> None:
    book = IdentityBook()
    stream(book, AUTOPILOT, 0.0, 1.0)
    assert book.decide(1.0).confirmed
    assert book.decide(30.0).system == 1  # the link-loss rule handles the silence
    assert book.decide(30.0).confirmed


def test_a_locked_peer_that_turns_to_garbage_is_unlocked() -> None:
    book = IdentityBook()
    t = stream(book, AUTOPILOT, 0.0, 1.0)
    assert book.decide(t).confirmed
    for i in range(20):
        book.observe(AUTOPILOT, t + 0.01 * i, [], unparsed=2)
    assert book.decide(t + 0.3).system is None and book.locked is None


def test_a_refused_peer_is_not_refused_forever() -> None:
    book = IdentityBook()
    for i in range(10):
        book.observe(STRANGER, 0.01 * i, [], unparsed=5)
    assert book.observe(STRANGER, 0.2, [hb()]) == "mostly_unparsed"
    t = stream(book, STRANGER, 20.0, 22.0)  # clean for a while: the unparsed count decays
    assert book.decide(t).confirmed


def test_a_second_autopilot_on_the_locked_address_is_a_conflict_until_it_goes() -> None:
    book = IdentityBook()
    t = stream(book, AUTOPILOT, 0.0, 1.0)
    book.observe(AUTOPILOT, t, [hb(7)])  # a heartbeat alone is no autopilot identity
    assert not book.decide(t).conflict
    book.observe(AUTOPILOT, t + 0.1, [pos(7)])
    ident = book.decide(t + 0.1)
    assert ident.conflict == "2 autopilots (1, 7): pin system_id"
    assert ident.system == 1 and ident.why_not() == ident.conflict
    t = stream(book, AUTOPILOT, t + 0.2, t + 9.0)  # 7 falls silent, 1 goes on
    assert book.decide(t).conflict
    t = stream(book, AUTOPILOT, t, t + 2.0)
    assert not book.decide(t).conflict and book.current.system == 1


def test_no_conflict_when_the_system_id_is_pinned() -> None:
    book = IdentityBook(system_id=1)
    t = stream(book, AUTOPILOT, 0.0, 1.0)
    stream(book, AUTOPILOT, t, t + 1.0, sysid=7)
    assert not book.decide(t + 1.0).conflict and book.current.system == 1


# -- a link with one peer (serial, tcp, udpout, a pinned peer) ------------------------------


def test_a_link_with_one_peer_trusts_the_address_not_the_first_frame() -> None:
    book = IdentityBook(open_=False)
    book.observe(LINK, 0.0, [msg(255, "HEARTBEAT")])
    assert book.decide(0.0).system is None
    book.observe(LINK, 0.0, [hb()])
    ident = book.decide(0.0)
    assert ident.system == 1 and ident.trusted and ident.usable and not ident.confirmed
    book.observe(LINK, 0.0, [pos()])  # no minimum age: the address is given
    assert book.decide(0.0).confirmed


def test_a_link_with_one_peer_learns_a_new_system_once_the_old_one_is_silent() -> None:
    book = IdentityBook(open_=False)
    t = stream(book, LINK, 0.0, 1.0)
    book.observe(LINK, t, [hb(2)])  # while 1 is heard: 2 does not take over
    assert book.decide(t).system == 1
    book.observe(LINK, t + 3.5, [hb(2)])
    ident = book.decide(t + 3.5)
    assert ident.system == 2 and not ident.confirmed
    book.observe(LINK, t + 3.6, [pos(2)])
    assert book.decide(t + 3.6).confirmed


def test_the_first_system_heard_keeps_the_address_against_a_rival() -> None:
    """A coherent second system on a link with one peer is a conflict, not a takeover."""
    book = IdentityBook(open_=False)
    book.observe(LINK, 0.0, [hb(1)])
    book.observe(LINK, 0.1, [pos(7), hb(7)])
    ident = book.decide(0.1)
    assert ident.system == 1 and ident.conflict
