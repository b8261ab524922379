"""The toolkit's own error types.

Every problem a user can cause (a malformed file, a bad parameter, an unknown name) raises a
subclass of :class:`TrapbenchError`; the CLI turns it into one line on stderr and exit code 2.
"""
from __future__ import annotations

from os import PathLike


class TrapbenchError(Exception):
    """Base class of every error trapbench raises on bad input."""


class ParameterError(TrapbenchError, ValueError):
    """A parameter value is out of range or of the wrong kind."""


class WorldError(TrapbenchError, ValueError):
    """A world is invalid (empty grid, start or goal out of bounds or in an obstacle)."""


class UnknownNameError(TrapbenchError, KeyError):
    """An unknown world, planner or agent name."""

    def __str__(self) -> str:  # KeyError quotes its argument; we want the plain message
        return str(self.args[0]) if self.args else ""


class FileFormatError(TrapbenchError, ValueError):
    """A file could not be read: names the file, the line (1-based, if known) and the problem."""

    def __init__(self, path: str | PathLike[str] | None, line: int | None, message: str) -> None:
        self.path = None if path is None else str(path)
        self.line = line
        self.message = message
        where = self.path or "<input>"
        if line is not None:
            where += f", line {line}"
        super().__init__(f"{where}: {message}")
