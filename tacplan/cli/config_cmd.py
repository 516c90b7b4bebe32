"""``tacplan config show``: print the resolved configuration."""

from __future__ import annotations

import argparse
import sys

from tacplan.config import load_config


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``config`` subcommands."""
    p = sub.add_parser("config", help="inspect the configuration")
    csub = p.add_subparsers(dest="config_command", metavar="SUBCOMMAND", required=True)
    show = csub.add_parser("show", help="print the resolved config as TOML")
    show.add_argument("--config", metavar="FILE", help="a TOML file overriding the defaults")
    show.set_defaults(func=_show)


def _show(args: argparse.Namespace) -> int:
    sys.stdout.write(load_config(args.config).to_toml())
    return 0
