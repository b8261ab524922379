"""Shared rich consoles and output helpers for the CLI.

Output that does not go to a terminal (a pipe, a file, a test's capture) is never wrapped: rich's
default would break every line at 80 columns, cutting fields a script reads. User text (names,
paths, messages holding TOML table names such as ``[[planner]]``) is printed literally through
:func:`message`, never parsed as rich markup.
"""
from __future__ import annotations

import json
import sys
from typing import Any

from rich.console import Console
from rich.text import Text

#: Width used when the output is not a terminal: wide enough that nothing is ever wrapped.
UNWRAPPED_WIDTH = 100_000


def make_console(stderr: bool = False) -> Console:
    """A console that wraps only on a terminal (on a pipe it soft-wraps at an unbounded width)."""
    probe = Console(stderr=stderr)
    if probe.is_terminal:
        return probe
    return Console(stderr=stderr, soft_wrap=True, width=UNWRAPPED_WIDTH)


console = make_console()
err_console = make_console(stderr=True)


def message(label: str, text: str, style: str = "bold red", *, to: Console | None = None) -> None:
    """Print ``label: text`` with the label styled and ``text`` verbatim (no markup, no highlighting)."""
    (to or err_console).print(Text.assemble((f"{label}:", style), " ", text), highlight=False, soft_wrap=True)


def say(text: str, *, to: Console | None = None) -> None:
    """Print ``text`` verbatim on stdout (or ``to``): no markup, no highlighting."""
    (to or console).print(Text(text), highlight=False, soft_wrap=True)


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout (plain, machine-readable; no rich markup)."""
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")
    sys.stdout.flush()
