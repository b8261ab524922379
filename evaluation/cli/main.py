"""Entry point of the ``trapbench`` console script.

Each command group lives in its own module under ``evaluation.cli`` and exposes
``register(subparsers)``; every handler returns an exit code. A :class:`TrapbenchError` (bad input)
becomes one line on stderr and exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from worldgen.errors import TrapbenchError

from .console import err_console

#: Command modules, in the order their commands appear in ``--help``.
COMMAND_MODULES = ("worlds", "plan", "scen", "train", "run", "report", "store")


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with one line (its default already uses 2; keep the message short)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        err_console.print(f"[bold red]error:[/] {self.prog}: {message}", highlight=False)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="trapbench", description="Classical planners versus deep-RL agents for UAV path planning.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(f"evaluation.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.handler(args)
    except TrapbenchError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        err_console.print("[bold red]interrupted[/]")
        return 130
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
