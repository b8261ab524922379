"""The option sets the grid and continuous environments and their trainers share, checked in one place.

A setting such as the crash mode is accepted by the grid env, the value iteration, the random-walk
reach probability, the lockstep trainers, the continuous env and the actor-critic configs; each
calls the check here, so the accepted values and the error a user sees are the same everywhere.
"""
from __future__ import annotations

from typing import Any, Literal, get_args

from worldgen.errors import ParameterError

CrashMode = Literal["end", "refuse"]
StartMode = Literal["fixed", "random"]
MapMode = Literal["known", "observed"]
#: The continuous env's position inputs: ``position``, the paper's x / W and y / H; ``rowcol``, those
#: and a one-hot of the column and of the row the UAV is in (W + H more inputs; the grid agents' ``rowcol``).
InputMode = Literal["position", "rowcol"]

CRASH_MODES: tuple[str, ...] = get_args(CrashMode)
START_MODES: tuple[str, ...] = get_args(StartMode)
MAP_MODES: tuple[str, ...] = get_args(MapMode)
INPUT_MODES: tuple[str, ...] = get_args(InputMode)


def check_choice(what: str, value: Any, options: tuple[str, ...], note: str = "") -> None:
    """Raise ParameterError naming ``what``, the accepted ``options`` and the value given, unless
    ``value`` is one of the options."""
    if not isinstance(value, str) or value not in options:
        accepted = " or ".join(repr(o) for o in options) if len(options) <= 2 else \
            ", ".join(repr(o) for o in options[:-1]) + f" or {options[-1]!r}"
        raise ParameterError(f"{what} must be {accepted}{note}, got {value!r}")


def check_crash(crash: Any) -> None:
    """Raise ParameterError unless ``crash`` is a crash mode (``end``: a crash ends the episode;
    ``refuse``: the move is refused and the agent stays)."""
    check_choice("crash mode", crash, CRASH_MODES)


def check_start(start: Any) -> None:
    """Raise ParameterError unless ``start`` is a start mode (``random``: exploring starts)."""
    check_choice("start mode", start, START_MODES, " (exploring starts)")


def check_uav_modes(crash: Any, map_mode: Any, start: Any, inputs: Any) -> None:
    """The continuous env's four modes (crash, map, start, position inputs)."""
    check_crash(crash)
    check_choice("map mode", map_mode, MAP_MODES)
    check_start(start)
    check_choice("inputs", inputs, INPUT_MODES)
