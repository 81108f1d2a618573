"""The zone book: reported zones expire and are bounded, fence zones stay."""

from __future__ import annotations

from companion.types import Zone
from companion.vehicle.zones import MAX_LIVE_ZONES, ZoneBook


def z(i: int) -> Zone:
    return Zone(i, float(i), 0.0, 10.0, 10.0)


def test_live_zones_expire_static_ones_stay() -> None:
    book = ZoneBook(timeout_s=5.0)
    book.set_static([z(100)])
    assert book.put("nfz", 2, z(2), seen=0.0)
    assert book.put("adsb", 1, z(1), seen=1.0)
    assert book.in_view(5.0) == (z(1), z(2), z(100))  # sorted by (source, id); fence last
    assert book.in_view(5.5) == (z(1), z(100))  # 5.5 s after it was seen: expired
    assert book.in_view(6.0) == (z(1), z(100))
    assert book.in_view(6.1) == (z(100),)


def test_a_refresh_keeps_a_zone_and_drop_forgets_it() -> None:
    book = ZoneBook(timeout_s=5.0)
    book.put("nfz", 1, z(1), seen=0.0)
    book.put("nfz", 1, z(3), seen=4.0)
    assert book.in_view(8.0) == (z(3),)
    book.drop("nfz", 1)
    book.drop("nfz", 9)  # unknown: nothing
    assert book.in_view(8.0) == ()
    book.put("nfz", 1, z(1), seen=8.0)
    book.clear_live()
    assert book.in_view(8.0) == ()


def test_a_full_book_makes_room_by_dropping_the_stalest() -> None:
    book = ZoneBook(timeout_s=1e9)
    for i in range(MAX_LIVE_ZONES):
        assert book.put("nfz", i, z(i), seen=float(i))
    assert book.put("nfz", 0, z(0), seen=1000.0)  # a refresh, room: now newest
    assert not book.put("nfz", MAX_LIVE_ZONES, z(MAX_LIVE_ZONES), seen=1001.0)
    ids = {zone.zone_id for zone in book.in_view(1002.0)}
    assert len(ids) == MAX_LIVE_ZONES and 1 not in ids and 0 in ids and MAX_LIVE_ZONES in ids
