"""``trapbench worlds ...``: the world command group.

The subcommands live in separate modules (each exposing ``register(subparsers)``) so that world
display/export and world analysis (segmentation, reward maps) evolve independently.
"""
from __future__ import annotations

import argparse
import importlib

WORLD_SUBCOMMAND_MODULES = ("worlds_core", "worlds_analysis", "worlds_optimum", "worlds_sense")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("worlds", help="list, show, export and analyse worlds")
    wsub = p.add_subparsers(dest="worlds_command", metavar="SUBCOMMAND", parser_class=type(p))
    wsub.required = True
    for name in WORLD_SUBCOMMAND_MODULES:
        importlib.import_module(f"evaluation.cli.{name}").register(wsub)
