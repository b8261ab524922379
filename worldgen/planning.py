"""The one interface every planner and trained agent implements, and the result it returns.

It lives in ``worldgen`` (the bottom layer) because both ``baselines`` and ``learned`` implement
it and neither may import the other; ``evaluation`` calls only this interface.

A planner is any object with ``name`` and ``plan(world, budget, seed) -> PlanResult``.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .world import Cell, World


class Outcome(str, enum.Enum):
    """How a planning run ended (DESIGN.md "Evaluation")."""

    REACHED = "reached"   # a valid trajectory from start to goal
    TRAPPED = "trapped"   # no progress: a revisited state, no cost-to-go gain for a window, or the step cap
    CRASHED = "crashed"   # the trajectory hit an obstacle or left the map
    FAILED = "failed"     # no solution within the budget (or the problem has none)


@dataclass(frozen=True)
class Budget:
    """Limits for one planning run: wall time in seconds and/or a step (iteration) cap; None = no limit."""

    time_s: float | None = None
    steps: int | None = None


@dataclass
class PlanResult:
    """What a planner returns.

    ``trajectory`` is an (K, 2) float array of [x, y] points in metres in the continuous frame
    (cell centre = (col + 0.5, row + 0.5) × cell size); ``cells`` is the grid path for planners
    that move cell to cell (else None). ``length_m`` is the trajectory's length in metres;
    ``time_s`` the planning (or inference) time; ``stats`` holds planner-specific figures.
    """

    planner: str
    outcome: Outcome
    trajectory: np.ndarray
    length_m: float
    time_s: float
    cells: list[Cell] | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def reached(self) -> bool:
        return self.outcome is Outcome.REACHED

    def to_json(self, world: World) -> dict[str, Any]:
        """A JSON-able dict (the CLI's ``--json`` object)."""
        return {
            "planner": self.planner,
            "params": self.params,
            "outcome": self.outcome.value,
            "length_m": float(self.length_m) if np.isfinite(self.length_m) else None,
            "time_s": float(self.time_s),
            "stats": _jsonable(self.stats),
            "trajectory": np.asarray(self.trajectory, dtype=float).reshape(-1, 2).tolist(),
            "cells": None if self.cells is None else [list(map(int, c)) for c in self.cells],
            "world": {
                "name": world.name,
                "shape": list(world.shape),
                "cell_size_m": world.cell_size,
                "start": list(world.start),
                "goal": list(world.goal),
            },
        }


def cells_to_trajectory(world: World, cells: list[Cell] | np.ndarray) -> np.ndarray:
    """Cell centres of a grid path as an (K, 2) array of [x, y] metres."""
    p = np.asarray(cells, dtype=float).reshape(-1, 2)
    return np.column_stack([(p[:, 1] + 0.5) * world.cell_size, (p[:, 0] + 0.5) * world.cell_size])


def trajectory_length(traj: np.ndarray) -> float:
    """Polyline length of an (K, 2) trajectory."""
    t = np.asarray(traj, dtype=float).reshape(-1, 2)
    if len(t) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(t, axis=0), axis=1).sum())


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, enum.Enum):
        return obj.value
    return obj


@runtime_checkable
class Planner(Protocol):
    """A planner or trained agent: world in, trajectory and outcome out."""

    name: str

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        ...
