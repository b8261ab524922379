"""The grid's move rule and connectivity, shared by every planner, environment and analysis.

Moves are 8-connected (the paper's 8 actions), straight cost 1, diagonal cost sqrt(2), and a
diagonal move is illegal when either orthogonal cell it passes is an obstacle (no corner cutting,
the MovingAI convention). Under that rule two free cells are mutually reachable exactly when they
are 4-connected: a legal diagonal step always has both orthogonal detours free. So reachability
is 4-connected component labelling.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .world import Cell, World

SQRT2 = math.sqrt(2.0)

#: The 8 moves as (d_row, d_col), in the paper's order: forward (north), backward (south), left
#: (west), right (east), left-front, right-front, left-back, right-back.
MOVES: tuple[tuple[int, int], ...] = (
    (-1, 0), (1, 0), (0, -1), (0, 1),
    (-1, -1), (-1, 1), (1, -1), (1, 1),
)
MOVE_COSTS: tuple[float, ...] = tuple(SQRT2 if dr and dc else 1.0 for dr, dc in MOVES)

_FOUR = ndimage.generate_binary_structure(2, 1)


def move_allowed(occ: np.ndarray, cell: Cell, move: tuple[int, int]) -> bool:
    """True when ``move`` from the free ``cell`` lands on a free in-bounds cell without cutting a corner."""
    r, c = cell
    dr, dc = move
    nr, nc = r + dr, c + dc
    h, w = occ.shape
    if not (0 <= nr < h and 0 <= nc < w) or occ[nr, nc]:
        return False
    if dr and dc and (occ[r + dr, c] or occ[r, c + dc]):
        return False
    return True


def components(occ: np.ndarray) -> tuple[np.ndarray, int]:
    """Label the free cells by mutual reachability under the move rule (0 = obstacle)."""
    labels, n = ndimage.label(~occ, structure=_FOUR)
    return labels, int(n)


def reachable_mask(occ: np.ndarray, cell: Cell) -> np.ndarray:
    """Boolean grid of the free cells reachable from ``cell`` (empty if ``cell`` is an obstacle)."""
    labels, _ = components(occ)
    lab = labels[cell]
    if lab == 0:
        return np.zeros_like(occ, dtype=bool)
    return labels == lab


def is_reachable(world: World) -> bool:
    """True when the goal can be reached from the start."""
    labels, _ = components(world.occ)
    return bool(labels[world.start] != 0 and labels[world.start] == labels[world.goal])


def path_length(path: list[Cell] | np.ndarray) -> float:
    """Length of a cell path in cell units (1 per straight step, sqrt(2) per diagonal)."""
    p = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    if len(p) < 2:
        return 0.0
    d = np.abs(np.diff(p, axis=0))
    diag = (d[:, 0] == 1) & (d[:, 1] == 1)
    return float(np.count_nonzero(~diag) + SQRT2 * np.count_nonzero(diag))


def is_valid_path(occ: np.ndarray, path: list[Cell] | np.ndarray) -> bool:
    """True when every step of ``path`` is a legal single move on ``occ`` (and every cell is free)."""
    p = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    if len(p) == 0:
        return False
    h, w = occ.shape
    if (p[:, 0] < 0).any() or (p[:, 0] >= h).any() or (p[:, 1] < 0).any() or (p[:, 1] >= w).any():
        return False
    if occ[p[:, 0], p[:, 1]].any():
        return False
    d = np.diff(p, axis=0)
    if (np.abs(d) > 1).any() or (np.abs(d).sum(axis=1) == 0).any():
        return False
    diag = (d[:, 0] != 0) & (d[:, 1] != 0)
    src = p[:-1][diag]
    dd = d[diag]
    return not (occ[src[:, 0] + dd[:, 0], src[:, 1]].any() or occ[src[:, 0], src[:, 1] + dd[:, 1]].any())
