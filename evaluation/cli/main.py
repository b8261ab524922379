"""Entry point of the ``trapbench`` console script.

Each command group lives in its own module under ``evaluation.cli`` and exposes
``register(subparsers)``; every handler returns an exit code. A :class:`TrapbenchError` (bad input)
becomes one line on stderr and exit code 2, never a traceback. Ctrl-C (and SIGTERM, for every
command but ``run``, whose runner handles its own workers) prints ``interrupted`` and exits 130.
"""
from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys
import textwrap
from types import FrameType
from typing import Sequence


#: Command modules, in the order their commands appear in ``--help``.
COMMAND_MODULES = ("worlds", "plan", "scen", "train", "run", "report", "store")


#: reST roles and literals of the command modules' docstrings, which serve as their --help text.
_REST_ROLE = re.compile(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`")
_REST_LITERAL = re.compile(r"``([^`]*)``")


def plain_text(doc: str) -> str:
    """A docstring without its reST markup (``x`` and :mod:`a.b` become x and a.b; ~a.b becomes b)."""
    def role(m: re.Match[str]) -> str:
        text = m.group(1)
        return text.rsplit(".", 1)[-1] if m.group(0).split("`")[1].startswith("~") else text

    return _REST_LITERAL.sub(r"\1", _REST_ROLE.sub(role, doc))


class _Formatter(argparse.HelpFormatter):
    """Keeps the description's paragraphs (re-filling each) and shows every default the help omits."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        return "\n\n".join(super(_Formatter, self)._fill_text(p, width, indent) for p in text.split("\n\n"))

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if ("default" in text or default is None or default is False or default == argparse.SUPPRESS
                or action.required or isinstance(action, argparse._HelpAction)):
            return text
        return f"{text} (default {str(default).replace('%', '%%')})".strip()


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with one line (its default already uses 2; keep the message short), and
    shows plain help text (no reST markup, paragraphs kept, defaults shown)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        if isinstance(kwargs.get("description"), str):
            kwargs["description"] = plain_text(kwargs["description"])  # type: ignore[arg-type]
        kwargs["formatter_class"] = _Formatter
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def error(self, message_: str) -> None:  # type: ignore[override]
        from .console import message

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


def _set_sigterm(handler: object) -> object:
    """Install a SIGTERM handler; the previous one (None off the main thread, where it cannot be set)."""
    try:
        return signal.signal(signal.SIGTERM, handler)  # type: ignore[arg-type]
    except ValueError:
        return None


def _run(argv: Sequence[str] | None) -> int:
    previous = _set_sigterm(_terminate) if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL else None
    try:
        args = build_parser().parse_args(argv)
        if args.command == "run" and previous is not None:
            _set_sigterm(previous)  # the runner handles SIGTERM itself (it owns worker processes)
            previous = None
        return int(args.handler(args) or 0)
    finally:
        if previous is not None:
            _set_sigterm(previous)


def _forget_unhandled_interrupt() -> None:
    """Clear CPython's "unhandled Ctrl-C" flag after the interrupt was handled here.

    An interrupt landing inside code an extension module runs through ``PyRun_String`` while it is
    imported sets that flag even when the ``KeyboardInterrupt`` is caught, and the interpreter then
    kills itself with SIGINT at exit instead of returning our 130.
    """
    import ctypes

    try:
        ctypes.c_int.in_dll(ctypes.pythonapi, "_Py_UnhandledKeyboardInterrupt").value = 0
    except (AttributeError, ValueError):  # another interpreter build: nothing to clear
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; every import beyond the standard library happens inside, so Ctrl-C while
    loading is handled like Ctrl-C while working."""
    try:
        return _run(argv)
    except (KeyboardInterrupt, SystemError) as exc:
        if not _interrupted(exc):
            raise
        sys.stdout.flush()
        sys.stderr.write("interrupted\n")
        sys.stderr.flush()
        _forget_unhandled_interrupt()
        return 130
    except Exception as exc:
        from worldgen.errors import TrapbenchError

        if not isinstance(exc, TrapbenchError):
            raise
        from .console import message

        message("error", str(exc))
        return 2


if __name__ == "__main__":
    sys.exit(main())
