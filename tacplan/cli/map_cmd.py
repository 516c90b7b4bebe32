"""``tacplan map …``: build, inspect, query, draw and convert contact maps."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``map`` subcommands."""
    p = sub.add_parser("map", help="build, inspect, query, draw and convert contact maps")
    p.add_subparsers(dest="map_command", metavar="SUBCOMMAND", required=True)
