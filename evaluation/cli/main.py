"""Entry point of the ``trapbench`` console script.

Each command group lives in its own module under ``evaluation.cli`` and exposes
``register(subparsers)``; every handler returns an exit code. A :class:`TrapbenchError` (bad input)
becomes one line on stderr and exit code 2, never a traceback. Ctrl-C (and SIGTERM, for every
command but ``run``, whose runner handles its own workers) prints ``interrupted`` and exits 130.
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys
from types import FrameType
from typing import Sequence

from worldgen.errors import TrapbenchError

from .console import err_console, message

#: Command modules, in the order their commands appear in ``--help``.
COMMAND_MODULES = ("worlds", "plan", "scen", "train", "run", "report")


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with one line (its default already uses 2; keep the message short)."""

    def error(self, message_: str) -> None:  # type: ignore[override]
        message("error", f"{self.prog}: {message_}")
        raise SystemExit(2)


def version() -> str:
    """The installed distribution's version (the source tree's when it is not installed)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("trapbench")
    except PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="trapbench", description="Classical planners versus deep-RL agents for UAV path planning.")
    parser.add_argument("--version", action="version", version=f"trapbench {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(f"evaluation.cli.{name}").register(sub)
    return parser


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def _interrupted(exc: BaseException) -> bool:
    """True for Ctrl-C, also when compiled code (a numba kernel) wrapped it in a ``SystemError``."""
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
    return False


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command != "run" and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        try:
            signal.signal(signal.SIGTERM, _terminate)
        except ValueError:  # not the main thread: leave SIGTERM alone
            pass
    try:
        code = args.handler(args)
    except TrapbenchError as exc:
        message("error", str(exc))
        return 2
    except (KeyboardInterrupt, SystemError) as exc:
        if not _interrupted(exc):
            raise
        err_console.print("[bold red]interrupted[/]")
        return 130
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
