"""Fuzz soak: random and mutated MAVLink frames through a Codec and a running companion.

Mutates real encoded frames (bit flips, truncation, splices, length-field lies, CRC
fixed up after a payload edit so the frame reaches the decoders, edge values in
every field, foreign and own identities) and floods, and feeds them, interleaved
with a valid vehicle (heartbeat, radar, position once per decision instant), into a
:class:`~companion.service.CompanionService` over an in-process link whose wire side
is the real :class:`~companion.mavlink.codec.Codec`. Every frame the companion sends
is decoded again and judged on the wire, not on the (already clamped) decision record:
the roll of the SET_ATTITUDE_TARGET quaternion and the airspeed of the COMMAND_INT
GUIDED_CHANGE_SPEED against the limits the vehicle reported by PARAM_VALUE
(ROLL_LIMIT_DEG, AIRSPEED_MIN/MAX, and with ``--stall-prevention`` the load-factor bank
cap: companion/testing/wire_limits.py; the vehicle reports tighter limits than the
companion's field config, so a companion ignoring them fails), the ramp within
``accel_max``, commands only while the vehicle's own autopilot says armed + GUIDED.
At the end it prints the counts per reject reason (link and service), the decisions
made and commanded, and the largest |bank| commanded, and exits non-zero on a crash or
on any command outside the limits.

    python benchmarks/fuzz_soak.py --seconds 30 [--seed S] [--signing] [--stall-prevention]

The generators, the harness and the soak are in :mod:`companion.testing`; the bounded
hypothesis tests in ``tests/integration/test_fuzz.py`` use the same ones.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from companion.testing.harness import SoakResult, soak
from companion.testing.wire_limits import SOAK_PARAMS


def report(result: SoakResult, seed: int, params: dict[str, float] | None = None,
           out: Any = sys.stdout) -> None:
    w = out.write
    w(f"fuzz soak: seed {seed}, {result.wall_s:.1f} s, {result.datagrams} datagrams, "
      f"{result.frames} frames accepted by the codec\n")
    if params:
        w("autopilot reports " + ", ".join(f"{k}={v:g}" for k, v in params.items()) + "\n")
    w(f"decisions {result.decisions} ({result.skipped} instants skipped, {result.faults} "
      f"policy faults), commanded {result.commands}; max |bank| commanded "
      f"{result.max_abs_bank_deg:.3f} deg; airspeed commanded "
      f"{result.speed_range[0]:.2f}..{result.speed_range[1]:.2f} m/s\n")
    for title, counts in (("link rejected", result.link_rejected),
                          ("service rejected", result.service_rejected)):
        w(f"{title} ({sum(counts.values())}):\n")
        for reason, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
            w(f"  {reason:40s} {n}\n")
    if result.crashed:
        w(f"CRASH: {result.crashed}\n")
    for v in result.violations[:20]:
        w(f"VIOLATION: {v}\n")
    if result.violations:
        w(f"{len(result.violations)} violations\n")
    w("OK\n" if result.crashed is None and not result.violations else "FAILED\n")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--seed", type=int, default=None, help="default: from the clock")
    p.add_argument("--signing", action="store_true", help="the companion requires signing")
    p.add_argument("--flood-max", type=int, default=2000, help="largest flood, in frames")
    p.add_argument("--stall-prevention", action="store_true",
                   help="the vehicle reports STALL_PREVENTION=1 (bank capped by load factor)")
    args = p.parse_args(argv)
    if not (args.seconds > 0 and math.isfinite(args.seconds)):
        p.error("--seconds must be a positive number")
    seed = args.seed if args.seed is not None else int(time.time()) % 1_000_000
    logging.basicConfig(level=logging.ERROR)
    params = {**SOAK_PARAMS, "STALL_PREVENTION": float(args.stall_prevention)}
    result = asyncio.run(soak(args.seconds, seed, signing=args.signing,
                              flood_max=args.flood_max, params=params))
    report(result, seed, params)
    return 0 if result.crashed is None and not result.violations else 1


if __name__ == "__main__":
    sys.exit(main())
