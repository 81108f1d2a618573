"""The zone book: fresh zones as reported, unseen ones predicted and grown until out of
reach, dropped on the sensor's word, bounded under a flood; fence zones stay."""

from __future__ import annotations

import logging

import pytest

from companion.mavlink.handlers import on_zone
from companion.mavlink.message import Message
from companion.mavlink.messages import no_fly_zone
from companion.stats import ServiceStats
from companion.testing.site import FRAME
from companion.types import Zone
from companion.vehicle.zones import MAX_LIVE_ZONES, ZoneBook, ZoneReach, grown_zone
from companion.zones import danger_shape, polygon_zone

HERE = (0.0, 0.0)
#: r^D 500 m, speed_max 30 m/s, (H+1) T = 6 s.
REACH = ZoneReach(500.0, 30.0, 6.0)


def z(i: int) -> Zone:
    return Zone(i, float(i), 0.0, 10.0, 10.0)


def book(growth: float = 3.0, timeout: float = 5.0) -> ZoneBook:
    return ZoneBook(timeout, growth, REACH)


def test_a_fresh_zone_is_as_reported_and_static_ones_stay() -> None:
    b = book()
    b.set_static([z(100)])
    assert b.put("nfz", 2, z(2), seen=0.0)
    assert b.put("adsb", 1, z(1), seen=1.0)
    assert b.in_view(5.0, HERE) == (z(1), z(2), z(100))  # sorted by (source, id); fence last


def test_an_unseen_zone_is_predicted_from_its_velocity_and_grown_since_seen() -> None:
    b = book(growth=3.0)
    moving = Zone(7, 100.0, 200.0, 30.0, 60.0, vel_north=-4.0, vel_east=2.0, time=1.5)
    b.put("nfz", 7, moving, seen=2.0)
    (fresh,) = b.in_view(7.0, HERE)  # 5 s: still as reported
    assert fresh == moving
    (unseen,) = b.in_view(12.0, HERE)  # 10 s since the report
    assert (unseen.north, unseen.east, unseen.time) == pytest.approx(
        (100.0 - 4.0 * 10.5, 200.0 + 2.0 * 10.5, 12.0))
    assert (unseen.r_nofly, unseen.r_danger) == pytest.approx((30.0 + 30.0, 60.0 + 30.0))
    assert unseen.velocity.tolist() == [-4.0, 2.0]
    b.put("nfz", 7, moving, seen=12.5)  # a report again: as reported
    assert b.in_view(13.0, HERE) == (moving,)


def test_each_shape_grows_as_its_margin_grows_it() -> None:
    circle = Zone(1, 0.0, 0.0, 30.0, 60.0)
    assert grown_zone(circle, 20.0).kind == "circle"
    ellipse = Zone(2, 0.0, 0.0, 40.0, 100.0, minor_ratio=0.5, orientation=0.3)
    g = grown_zone(ellipse, 20.0)
    want = danger_shape(ellipse).grown(20.0)
    have = danger_shape(g)
    assert g.kind == "ellipse" and (have.a, have.b) == pytest.approx((want.a, want.b))  # type: ignore[attr-defined]
    assert g.r_nofly == 60.0 and g.r_nofly * g.minor_ratio >= 40.0 * 0.5 + 0.5 * 20.0
    poly = polygon_zone(3, [(0.0, 0.0), (100.0, 0.0), (0.0, 100.0)], 50.0)
    gp = grown_zone(poly, 20.0)
    assert (gp.vertices, gp.r_nofly, gp.r_danger) == (poly.vertices, poly.r_nofly,
                                                       poly.r_danger + 20.0)


def test_a_zone_beside_the_aircraft_is_kept_through_60_s_of_lost_reports() -> None:
    b = book(growth=3.0)
    b.put("nfz", 1, Zone(1, 0.0, 250.0, 80.0, 150.0), seen=0.0)
    for t in range(61):
        (zone,) = b.in_view(float(t), (0.0, 20.0 * t % 100.0))
        assert zone.r_danger == pytest.approx(150.0 + (3.0 * t if t > 5 else 0.0))


def test_an_unseen_zone_is_dropped_once_out_of_reach_counting_its_own_speed() -> None:
    b = book(growth=3.0)  # reach: 500 + (30 + speed + 3) * 6
    b.put("nfz", 1, Zone(1, 690.0, 0.0, 50.0, 90.0), seen=0.0)  # static: 698 m
    b.put("nfz", 2, Zone(2, 720.0, 0.0, 50.0, 90.0), seen=0.0)  # static: out of reach
    b.put("nfz", 3, Zone(3, 0.0, 750.0, 50.0, 90.0, vel_north=10.0), seen=0.0)  # 758 m
    b.put("nfz", 4, Zone(4, 900.0, 0.0, 50.0, 90.0), seen=5.5)  # far but fresh
    assert [zone.zone_id for zone in b.in_view(6.0, HERE)] == [1, 3, 4]
    # Flying away, the aircraft leaves zone 1 out of reach: dropped, for good.
    assert [zone.zone_id for zone in b.in_view(6.0, (-50.0, 0.0))] == [4]
    assert [zone.zone_id for zone in b.in_view(6.0, HERE)] == [4]


def test_unseen_and_dropped_are_logged_once_each_with_why(
        caplog: pytest.LogCaptureFixture) -> None:
    b = book(growth=3.0)
    b.put("sensor", 7, Zone(7, 0.0, 300.0, 30.0, 60.0), seen=0.0)
    caplog.set_level(logging.INFO, "companion.vehicle.zones")
    assert b.in_view(5.0, HERE) != ()  # exactly the timeout: still fresh
    assert caplog.records == []
    for t in (5.1, 6.0, 9.0):
        assert b.in_view(t, HERE) != ()
    assert b.in_view(9.0, (0.0, -500.0)) == ()
    assert [r.getMessage() for r in caplog.records] == [
        "zone sensor 7 unseen (predicted): no report for 5.1 s, growing 3.00 m/s",
        "zone sensor 7 dropped: out of reach (800 m > 698 m, unseen 9.0 s)"]


def test_an_inactive_report_drops_the_zone_at_once(caplog: pytest.LogCaptureFixture) -> None:
    b, stats = book(), ServiceStats()
    zone = Zone(5, 100.0, 0.0, 30.0, 60.0)

    def report(active: bool) -> None:
        fields = {**no_fly_zone(zone, FRAME, 1.0), "flags": int(active)}
        on_zone(Message("NO_FLY_ZONE", fields), b, FRAME, 1.0, stats)

    report(True)
    assert [zone.zone_id for zone in b.in_view(1.0, HERE)] == [5]
    caplog.set_level(logging.INFO, "companion.vehicle.zones")
    report(False)
    assert b.in_view(1.0, HERE) == ()
    assert [r.getMessage() for r in caplog.records] == ["zone nfz 5 dropped: reported inactive"]


def test_a_full_book_makes_room_by_dropping_the_stalest() -> None:
    b = book()
    for i in range(MAX_LIVE_ZONES):
        assert b.put("nfz", i, z(i), seen=1000.0 + i * 1e-3)
    assert b.put("nfz", 0, z(0), seen=1001.0)  # a refresh, room: now newest
    assert not b.put("nfz", MAX_LIVE_ZONES, z(MAX_LIVE_ZONES), seen=1001.0)
    ids = {zone.zone_id for zone in b.in_view(1002.0, HERE)}
    assert len(ids) == MAX_LIVE_ZONES and 1 not in ids and 0 in ids and MAX_LIVE_ZONES in ids


def test_drop_and_clear_forget_live_zones_only() -> None:
    b = book()
    b.set_static([z(100)])
    b.put("nfz", 1, z(1), seen=0.0)
    b.drop("nfz", 9)  # unknown: nothing
    b.drop("nfz", 1)
    assert b.in_view(1.0, HERE) == (z(100),)
    b.put("nfz", 1, z(1), seen=1.0)
    b.clear_live()
    assert b.in_view(1.0, HERE) == (z(100),)
