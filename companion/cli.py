"""``companion``: the MAVLink companion service, ``companion demo`` and ``companion report``.

    companion --mavlink URL [--config FIELD.yaml] [--log-dir DIR] [--policy P] [-v]
    companion demo [--scenario FILE_OR_NAME] [--policy P] [--seed N] [--out DIR]
                   [--speedup X | --lockstep] [--config FIELD.yaml] [-v]
    companion report LOGDIR [--out DIR]

Command-line flags override the field config; GUID_* parameters set from a ground
station persist in ``<config stem>.params.yaml`` beside the config file (without one,
``params.yaml`` in the log directory) and override both. Exit codes: 0 success, 2 bad input
(config, scenario or arguments: one line on stderr naming the file and key), 1 a
runtime failure (the link could not be opened, the run failed).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from collections.abc import Sequence
from typing import Any

from companion.cli_common import (
    EXIT_BAD_INPUT,
    EXIT_FAILURE,
    EXIT_OK,
    add_config_arguments,
    add_verbosity_argument,
    configure_logging,
    fail,
)
from companion.errors import ConfigError, GuidanceError

log = logging.getLogger("companion")

__all__ = ["main", "run_parser"]


def run_parser() -> argparse.ArgumentParser:
    """The parser of ``companion`` (the service itself)."""
    p = argparse.ArgumentParser(
        prog="companion",
        description="MAVLink companion: radar target tracking by Fisher-information "
                    "guidance with no-fly-zone avoidance, for ArduPlane in GUIDED mode.",
        epilog="`companion demo --help`: run the bundled sim autopilot and the companion "
               "over loopback UDP. `companion report --help`: a run's logs as one HTML page.")
    p.add_argument("--mavlink", metavar="URL",
                   help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial "
                        "device[,baud] (overrides mavlink.url)")
    add_config_arguments(p)
    p.add_argument("--log-dir", metavar="DIR", help="where run logs go (overrides logging.dir)")
    add_verbosity_argument(p)
    return p


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "mavlink.url": getattr(args, "mavlink", None),
        "guidance.policy": getattr(args, "policy", None),
        "logging.dir": getattr(args, "log_dir", None),
    }


def run_service(argv: Sequence[str]) -> int:
    """``companion --mavlink URL ...``."""
    from companion.config import load_config
    from companion.params import params_path
    from companion.service import run_companion
    from companion.status import StatusLine

    args = run_parser().parse_args(argv)
    try:
        config = load_config(args.config, _overrides(args))
        if config.mavlink.url is None:
            raise ConfigError("required (give --mavlink URL or set it in the config)",
                              source="--mavlink", key="mavlink.url")
    except ConfigError as exc:
        fail("companion", exc, EXIT_BAD_INPUT)
    configure_logging(config.logging.level, args.verbose)
    status = StatusLine(interval_s=config.logging.status_interval_s)
    status.attach_to_logging()
    params_file = params_path(args.config, config.logging.dir) if args.config else None
    try:
        run = asyncio.run(run_companion(config, sinks=(status,), params_file=params_file))
    except ConfigError as exc:  # e.g. a malformed URL or signing key, found on opening
        fail("companion", exc, EXIT_BAD_INPUT)
    except (GuidanceError, OSError) as exc:
        status.close()
        fail("companion", exc, EXIT_FAILURE)
    except KeyboardInterrupt:
        status.close()
        return EXIT_FAILURE
    status.close()
    log.info("%d decisions, %d commanded; logs in %s", run.stats.decisions,
             run.stats.commands, run.log_dir or "(none)")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``companion`` console script and ``python -m companion``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == "demo":
        from companion.demo import demo_main

        return demo_main(args[1:])
    if args and args[0] == "report":
        from companion.report.command import report_main

        return report_main(args[1:])
    return run_service(args)
