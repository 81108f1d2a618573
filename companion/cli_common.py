"""What every ``companion`` subcommand shares: exit codes, the one-line failure, logging
set-up and the argument builders.

A leaf below :mod:`companion.cli`, :mod:`companion.demo` and
:mod:`companion.report.command`, so the subcommands need not import one another.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import NoReturn

from companion.guidance import POLICIES

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILURE",
    "EXIT_OK",
    "add_config_arguments",
    "add_verbosity_argument",
    "configure_logging",
    "fail",
]

#: 0 success, 1 a runtime failure (the link could not be opened, the run failed), 2 bad
#: input (config, scenario or arguments).
EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """--config and --policy (every subcommand that runs the guidance takes them)."""
    parser.add_argument("--config", metavar="FIELD.yaml",
                        help="field config (docs/field-config.md); flags override it")
    parser.add_argument("--policy", choices=list(POLICIES),
                        help="avoidance policy (overrides guidance.policy)")


def add_verbosity_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def configure_logging(level: str | int, verbose: bool) -> None:
    """Log lines to stderr (stdout carries the live status line)."""
    logging.basicConfig(
        level=logging.DEBUG if verbose else level, stream=sys.stderr,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s", force=True)


def fail(prog: str, exc: BaseException, code: int) -> NoReturn:
    """Exit with ``code`` after one line ``prog: error: ...`` on stderr."""
    text = " ".join(str(exc).split())  # guaranteed one line
    sys.stderr.write(f"{prog}: error: {text}\n")
    raise SystemExit(code)
