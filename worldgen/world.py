"""The World type: an occupancy grid with a start, a goal and the metadata every planner needs.

Conventions (DESIGN.md, binding): ``occ[row, col]`` is True for an obstacle, row 0 is the top
(north) edge; cells are ``(row, col)`` tuples of ints. The continuous frame puts a cell's centre at
``x = col + 0.5, y = row + 0.5`` in cell units; metres are cell units times ``cell_size``.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .errors import WorldError

Cell = tuple[int, int]


def as_cell(value: Any, what: str) -> Cell:
    """Parse a (row, col) pair of integers (numpy ints and integral floats accepted)."""
    try:
        r, c = value
        r_i, c_i = int(r), int(c)
    except (TypeError, ValueError) as exc:
        raise WorldError(f"{what} must be a (row, col) pair of integers, got {value!r}") from exc
    if r_i != r or c_i != c:
        raise WorldError(f"{what} must be a (row, col) pair of integers, got {value!r}")
    return (r_i, c_i)


@dataclass(frozen=True, eq=False)
class World:
    """A planning problem on an occupancy grid.

    ``occ`` is stored as a read-only C-contiguous bool array. ``metadata`` is free-form JSON-able
    data (how the world was built, its source, attribution) that round-trips through the world file.
    """

    occ: np.ndarray
    start: Cell
    goal: Cell
    cell_size: float = 1.0
    altitude: float = 20.0
    name: str = "world"
    seed: int | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        occ = self.occ
        if not isinstance(occ, np.ndarray):
            raise WorldError(f"world {self.name!r}: occupancy grid must be a numpy array, got {type(occ).__name__}")
        if occ.dtype != np.bool_:
            raise WorldError(f"world {self.name!r}: occupancy grid must be boolean, got dtype {occ.dtype}")
        if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
            raise WorldError(f"world {self.name!r}: occupancy grid must be a non-empty 2-D array, got shape {occ.shape}")
        occ = np.ascontiguousarray(occ).copy()
        occ.flags.writeable = False
        object.__setattr__(self, "occ", occ)
        for what in ("start", "goal"):
            cell = as_cell(getattr(self, what), what)
            r, c = cell
            if not (0 <= r < occ.shape[0] and 0 <= c < occ.shape[1]):
                raise WorldError(f"world {self.name!r}: {what} {cell} is outside the {occ.shape[0]}x{occ.shape[1]} grid")
            if occ[r, c]:
                raise WorldError(f"world {self.name!r}: {what} {cell} is inside an obstacle")
            object.__setattr__(self, what, cell)
        if not (np.isfinite(self.cell_size) and self.cell_size > 0):
            raise WorldError(f"world {self.name!r}: cell size must be a positive number of metres, got {self.cell_size!r}")
        if not np.isfinite(self.altitude):
            raise WorldError(f"world {self.name!r}: altitude must be finite, got {self.altitude!r}")
        object.__setattr__(self, "cell_size", float(self.cell_size))
        object.__setattr__(self, "altitude", float(self.altitude))
        if self.seed is not None:
            object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return (int(self.occ.shape[0]), int(self.occ.shape[1]))

    @property
    def free(self) -> np.ndarray:
        """Boolean grid, True where a cell is free."""
        return ~self.occ

    def is_free(self, cell: Cell) -> bool:
        """True when ``cell`` is inside the grid and not an obstacle."""
        r, c = cell
        return 0 <= r < self.occ.shape[0] and 0 <= c < self.occ.shape[1] and not self.occ[r, c]

    def cell_to_xy(self, cell: Cell) -> tuple[float, float]:
        """Centre of ``cell`` in the continuous frame, in metres."""
        r, c = cell
        return ((c + 0.5) * self.cell_size, (r + 0.5) * self.cell_size)

    def xy_to_cell(self, x: float, y: float) -> Cell:
        """The cell holding the continuous point (x, y) in metres (may be outside the grid)."""
        return (int(np.floor(y / self.cell_size)), int(np.floor(x / self.cell_size)))

    @property
    def extent_m(self) -> tuple[float, float]:
        """(width, height) of the world in metres: x spans [0, width], y spans [0, height]."""
        return (self.occ.shape[1] * self.cell_size, self.occ.shape[0] * self.cell_size)

    def with_endpoints(self, start: Cell, goal: Cell) -> "World":
        """A copy with another start and goal (validated)."""
        return replace(self, start=start, goal=goal)

    def content_hash(self) -> str:
        """Stable hash of everything that defines the planning problem (grid, endpoints, scale)."""
        h = hashlib.sha256()
        h.update(np.packbits(self.occ, axis=None).tobytes())
        h.update(json.dumps([self.shape, self.start, self.goal, self.cell_size, self.altitude]).encode())
        return h.hexdigest()[:16]

    def __repr__(self) -> str:
        return (f"World(name={self.name!r}, shape={self.shape}, start={self.start}, goal={self.goal}, "
                f"cell_size={self.cell_size}, altitude={self.altitude}, seed={self.seed})")
