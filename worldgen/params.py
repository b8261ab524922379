"""Parsing of ``key=value`` parameters from the command line into typed values, with clear errors."""
from __future__ import annotations

from typing import Any

from .errors import ParameterError
from .world import Cell


def parse_int(key: str, value: str, *, min_value: int | None = None, max_value: int | None = None) -> int:
    """Parse an integer parameter, checking its range."""
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {key}={value!r}: expected an integer") from None
    if min_value is not None and v < min_value:
        raise ParameterError(f"parameter {key}={v}: must be at least {min_value}")
    if max_value is not None and v > max_value:
        raise ParameterError(f"parameter {key}={v}: must be at most {max_value}")
    return v


def parse_float(key: str, value: str, *, min_value: float | None = None, max_value: float | None = None,
                open_min: bool = False, open_max: bool = False) -> float:
    """Parse a finite float parameter, checking its range (closed unless ``open_*``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {key}={value!r}: expected a number") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise ParameterError(f"parameter {key}={value!r}: must be finite")
    if min_value is not None and (v < min_value or (open_min and v == min_value)):
        raise ParameterError(f"parameter {key}={v}: must be {'>' if open_min else '>='} {min_value}")
    if max_value is not None and (v > max_value or (open_max and v == max_value)):
        raise ParameterError(f"parameter {key}={v}: must be {'<' if open_max else '<='} {max_value}")
    return v


def parse_cell(key: str, value: str) -> Cell:
    """Parse ``R:C`` into a (row, col) cell."""
    parts = value.split(":")
    if len(parts) != 2:
        raise ParameterError(f"parameter {key}={value!r}: expected ROW:COL")
    return (parse_int(key, parts[0]), parse_int(key, parts[1]))


def reject_unknown(kind: str, kw: dict[str, Any], known: set[str]) -> None:
    """Raise a clear error naming any parameter not in ``known``."""
    bad = sorted(set(kw) - known)
    if bad:
        raise ParameterError(f"{kind}: unknown parameter(s) {', '.join(bad)}; known: {', '.join(sorted(known)) or 'none'}")
