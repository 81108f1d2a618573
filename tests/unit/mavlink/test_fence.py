"""The fence download: the mission protocol's requests, retries and abandonment."""

from __future__ import annotations

from typing import Any

from companion.mavlink import constants as mc
from companion.mavlink.fence import FenceDownloader

FENCE = mc.MAV_MISSION_TYPE_FENCE


class Sent:
    def __init__(self) -> None:
        self.msgs: list[tuple[str, dict[str, Any]]] = []

    def __call__(self, name: str, **fields: Any) -> None:
        self.msgs.append((name, fields))

    def names(self) -> list[str]:
        return [m[0] for m in self.msgs]


def downloader(retry_s: float = 1.0, retries: int = 3) -> tuple[FenceDownloader, Sent]:
    sent = Sent()
    return FenceDownloader(sent, retry_s=retry_s, retries=retries), sent


def item(seq: int) -> dict[str, Any]:
    return {"seq": seq, "mission_type": FENCE, "x": seq}


def test_a_download_asks_for_each_item_and_acknowledges() -> None:
    fd, sent = downloader()
    fd.start(0.0)
    assert fd.active and sent.msgs == [("MISSION_REQUEST_LIST", {"mission_type": FENCE})]
    assert not fd.on_count({"count": 2, "mission_type": FENCE}, 0.1)
    assert sent.msgs[-1] == ("MISSION_REQUEST_INT", {"seq": 0, "mission_type": FENCE})
    assert not fd.on_item(item(0), 0.2)
    assert sent.msgs[-1] == ("MISSION_REQUEST_INT", {"seq": 1, "mission_type": FENCE})
    assert fd.on_item(item(1), 0.3)
    assert sent.msgs[-1] == ("MISSION_ACK", {"type": mc.MAV_MISSION_ACCEPTED,
                                             "mission_type": FENCE})
    assert not fd.active and fd.items == [item(0), item(1)]


def test_an_empty_fence_completes_on_the_count() -> None:
    fd, sent = downloader()
    fd.start(0.0)
    assert fd.on_count({"count": 0, "mission_type": FENCE}, 0.1)
    assert sent.names()[-1] == "MISSION_ACK" and fd.items == [] and not fd.active


def test_answers_of_another_mission_type_or_when_idle_are_ignored() -> None:
    fd, sent = downloader()
    assert not fd.on_count({"count": 1, "mission_type": FENCE}, 0.0)  # not downloading
    fd.start(0.0)
    assert not fd.on_count({"count": 0, "mission_type": 0}, 0.1)  # a mission count
    assert not fd.on_count({"count": 0}, 0.1)
    assert not fd.on_item(item(0), 0.1)  # no count yet
    assert fd.active and sent.names() == ["MISSION_REQUEST_LIST"]
    fd.on_count({"count": 1, "mission_type": FENCE}, 0.2)
    assert not fd.on_item({"seq": 0, "mission_type": 0}, 0.3)
    assert not fd.on_item(item(1), 0.3)  # out of order: the retry asks again
    assert fd.on_item(item(0), 0.4)


def test_an_unanswered_request_is_repeated_then_the_download_abandoned() -> None:
    fd, sent = downloader(retry_s=1.0, retries=3)
    fd.start(0.0)
    fd.tick(0.5)  # not yet
    assert sent.names() == ["MISSION_REQUEST_LIST"]
    now = 0.0
    for _ in range(3):
        now += 1.0
        fd.tick(now)
    assert sent.names() == ["MISSION_REQUEST_LIST"] * 4 and fd.active
    fd.tick(now + 1.0)  # the 3 retries unanswered: given up
    assert not fd.active and fd.items is None
    fd.tick(now + 5.0)
    assert len(sent.msgs) == 4  # nothing more is sent


def test_the_retry_interval_is_measured_from_the_last_request() -> None:
    fd, sent = downloader(retry_s=1.0)
    fd.start(0.0)
    fd.on_count({"count": 3, "mission_type": FENCE}, 0.6)
    fd.tick(1.2)  # 0.6 s after the item request: wait
    assert sent.names() == ["MISSION_REQUEST_LIST", "MISSION_REQUEST_INT"]
    fd.tick(1.6)
    assert sent.msgs[-1] == ("MISSION_REQUEST_INT", {"seq": 0, "mission_type": FENCE})


def test_an_answer_restores_the_retries() -> None:
    fd, sent = downloader(retry_s=1.0, retries=1)
    fd.start(0.0)
    fd.tick(1.0)  # the one retry
    fd.on_count({"count": 2, "mission_type": FENCE}, 1.5)
    fd.tick(2.5)  # a new request's own retry
    assert fd.active and sent.names()[-1] == "MISSION_REQUEST_INT"
    fd.on_item(item(0), 3.0)
    fd.tick(4.0)
    assert fd.active
    fd.tick(5.0)
    assert not fd.active


def test_a_restart_starts_over() -> None:
    fd, sent = downloader()
    fd.start(0.0)
    fd.on_count({"count": 2, "mission_type": FENCE}, 0.1)
    fd.on_item(item(0), 0.2)
    fd.start(1.0)
    assert sent.names()[-1] == "MISSION_REQUEST_LIST"
    fd.on_count({"count": 1, "mission_type": FENCE}, 1.1)
    assert sent.msgs[-1][1]["seq"] == 0
    assert fd.on_item(item(0), 1.2) and fd.items == [item(0)]
