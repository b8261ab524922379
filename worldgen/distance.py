"""Geodesic distance fields on the grid (cost-to-go under the move rule), shared by everyone.

The evaluation harness uses the field to score optimality and to detect stalls; APF uses it for
its trap test. Region segmentation and the reward models must never use it (DESIGN.md).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .grid import MOVES, SQRT2
from .world import Cell


def move_graph(occ: np.ndarray) -> csr_matrix:
    """Sparse adjacency of the free cells under the move rule (flat index = row * W + col)."""
    h, w = occ.shape
    free = ~occ
    rows, cols, wts = [], [], []
    idx = np.arange(h * w).reshape(h, w)
    for dr, dc in MOVES:
        r0, r1 = max(0, -dr), h - max(0, dr)
        c0, c1 = max(0, -dc), w - max(0, dc)
        ok = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        if dr and dc:
            ok &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        src = idx[r0:r1, c0:c1][ok]
        rows.append(src)
        cols.append(src + dr * w + dc)
        wts.append(np.full(src.size, SQRT2 if dr and dc else 1.0))
    return csr_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w))


def distance_field(occ: np.ndarray, goal: Cell) -> np.ndarray:
    """Cost-to-go to ``goal`` of every cell (float64 H×W; inf for obstacles and unreachable cells)."""
    h, w = occ.shape
    out = np.full((h, w), np.inf)
    if occ[goal]:
        return out
    d = dijkstra(move_graph(occ), directed=True, indices=goal[0] * w + goal[1])
    return d.reshape(h, w)
