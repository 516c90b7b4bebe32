"""The ``tacplan`` command line: one subcommand module per area, registered here.

Each module in :data:`COMMAND_MODULES` exposes ``register(subparsers)``, adding its
subcommands with ``set_defaults(func=handler)``; a handler returns the exit code. User
errors (:class:`tacplan.errors.TacplanError`) print one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys

from tacplan import __version__
from tacplan.errors import TacplanError

COMMAND_MODULES = [
    "tacplan.cli.config_cmd",
    "tacplan.cli.map_cmd",
    "tacplan.cli.plan_cmd",
    "tacplan.cli.logs_cmd",
    "tacplan.cli.run_cmd",
    "tacplan.cli.replan_cmd",
    "tacplan.cli.compare_cmd",
    "tacplan.cli.eleven_cmd",
    "tacplan.cli.campaign_cmd",
    "tacplan.cli.describe_cmd",
    "tacplan.cli.report_cmd",
]


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that reads ``-1,2`` and ``-0.5`` as values, not as options.

    Coordinates (``--start -1,2``, ``--bounds -1,-1,2,1``) start with a minus sign.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d)[\d.,eE+-]*$")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered subcommand."""
    parser = Parser(
        prog="tacplan", description="Planning for robots that find their way by touch.")
    parser.add_argument("--version", action="version", version=f"tacplan {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``tacplan`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except TacplanError as exc:
        print(f"tacplan: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - swallow the final flush
        return 0
    except KeyboardInterrupt:
        print("tacplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
