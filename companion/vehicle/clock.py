"""Is a UAV state the next on the autopilot clock, a late packet, or a rebooted clock?"""

from __future__ import annotations

from dataclasses import dataclass

from companion.vehicle.history import StateSample

__all__ = ["CLOCK_RESET_CONFIRM", "CLOCK_RESET_MS", "ClockOrder", "Restart"]

#: Autopilot time going back by more than this is a reboot, not a reordered packet.
CLOCK_RESET_MS = 2000
#: Positions in a row, each > CLOCK_RESET_MS behind the newest and rising, that
#: confirm a restarted autopilot clock; fewer are late packets, dropped.
CLOCK_RESET_CONFIRM = 3


@dataclass(frozen=True, slots=True)
class Restart:
    """A confirmed clock restart: the positions that confirmed it, oldest first."""

    samples: tuple[StateSample, ...]


class ClockOrder:
    """Sorts incoming states against the newest one taken (see :meth:`judge`)."""

    def __init__(self) -> None:
        self._restart: list[StateSample] = []

    def judge(self, sample: StateSample, last: StateSample | None) -> str | Restart | None:
        """None: ``sample`` is the next state. A reason string: drop it (a repeat,
        reordered, or late). A :class:`Restart`: the clock restarted (a reboot), confirmed
        by CLOCK_RESET_CONFIRM positions rising in a row; one late or duplicated packet
        never resets the track."""
        if last is None or sample.t_ms > last.t_ms:
            self._restart.clear()  # the clock goes on: what went back were late packets
            return None
        if sample.t_ms >= last.t_ms - CLOCK_RESET_MS:
            return "position_out_of_order"
        seq = self._restart
        if seq and sample.t_ms == seq[-1].t_ms:
            return "position_clock_back"
        if seq and not 0 < sample.t_ms - seq[-1].t_ms <= CLOCK_RESET_MS:
            seq.clear()
        seq.append(sample)
        if len(seq) < CLOCK_RESET_CONFIRM:
            return "position_clock_back"
        self._restart = []
        return Restart(tuple(seq))
