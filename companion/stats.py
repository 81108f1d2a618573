"""Counters of a companion run: decisions, commands, and rejected input by reason."""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field

log = logging.getLogger(__name__)

__all__ = ["MAX_REJECT_REASONS", "ServiceStats"]

#: Distinct reject reasons kept by name; further novel ones are counted as "other".
MAX_REJECT_REASONS = 256


@dataclass(slots=True)
class ServiceStats:
    """Counters shared by the vehicle port and the decision loop of one run."""

    decisions: int = 0
    decisions_skipped: int = 0  # decision instants passed while a decision was still running
    commands: int = 0  # decisions whose setpoints went to the autopilot
    resends: int = 0
    radar_fused: int = 0
    link_losses: int = 0
    clock_resets: int = 0  # autopilot clock restarts (reboots) handled
    radar_waits_expired: int = 0  # decisions that waited for a due measurement in vain
    speed_retries: int = 0  # speed commands sent again for want of a COMMAND_ACK
    stream_requests_repeated: int = 0  # streams asked for again, short of their rate
    faults: int = 0
    rejected: Counter[str] = field(default_factory=Counter)

    def reject(self, reason: str) -> None:
        """Count one rejected input (a flood of novel reasons cannot grow this forever)."""
        if reason not in self.rejected and len(self.rejected) >= MAX_REJECT_REASONS:
            reason = "other"
        self.rejected[reason] += 1
        log.debug("rejected input: %s", reason)
