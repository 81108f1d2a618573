"""``companion report LOGDIR [--out DIR]``: exit 0 written, 2 bad input, 1 cannot write."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["report_main", "report_parser"]

log = logging.getLogger(__name__)


def report_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="companion report",
        description="Write one self-contained HTML page (plots embedded, no network) of a "
                    "run's decisions.jsonl and mavlink.tlog: trajectory and zones, modes "
                    "and their reasons, the estimate, decision times, commanded against "
                    "achieved bank and airspeed, link health.")
    p.add_argument("logdir", metavar="LOGDIR",
                   help="a run directory (<log-dir>/<UTC time>/), or a directory above "
                        "one (the newest run in it is shown)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="where report.html goes (default: the run directory)")
    return p


def report_main(argv: Sequence[str]) -> int:
    """Print the report's path on stdout; a bad input is one line on stderr and exit 2,
    after writing whatever the log can show."""
    from companion.cli_common import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, fail
    from companion.report import write_report
    from companion.report.load import load_flight

    args = report_parser().parse_args(argv)
    try:
        flight = load_flight(args.logdir)
    except FileNotFoundError as exc:
        fail("companion report", exc, EXIT_BAD_INPUT)
    try:
        report = write_report(flight, args.out)
    except OSError as exc:
        where = os.fspath(args.out or flight.run_dir)
        fail("companion report",
              OSError(f"{where}: cannot write the report: {exc.strerror or exc}"), EXIT_FAILURE)
    sys.stdout.write(f"{report.path}\n")
    bad = flight.bad_input
    if bad:
        more = f" (and {len(bad) - 1} more; see the report)" if len(bad) > 1 else ""
        sys.stderr.write(f"companion report: error: {' '.join(bad[0].line().split())}{more}\n")
        return EXIT_BAD_INPUT
    return EXIT_OK
