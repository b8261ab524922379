"""Geodesic distance fields on the grid (cost-to-go under the move rule), shared by everyone.

The evaluation harness uses the field to score optimality and to detect stalls; APF uses it for
its trap test. Region segmentation and the reward models must never use it (DESIGN.md).

The search machinery lives here, in the bottom layer, and :mod:`baselines.astar` builds its A* on
it: an indexed 4-ary heap with decrease-key compiled with numba, run on flat indices into a copy
of the grid padded with one ring of obstacle cells, with a precomputed bit mask of each cell's
legal moves (worldgen.grid's rule: straight 1, diagonal sqrt(2), no corner cutting), so the inner
loop needs no bounds or corner checks. :func:`distance_field` is Dijkstra from the goal over every
reachable cell; the moves are symmetric (a diagonal needs the same two orthogonal cells free in
both directions), so the distance from the goal is the cost-to-go to the goal. Lengths are in
cell units. numba caches the compiled code next to this file (``cache=True``).
"""
from __future__ import annotations

import threading
from typing import Any

import numpy as np
from numba import njit

from .errors import WorldError
from .grid import MOVE_COSTS, MOVES
from .world import Cell, as_cell

__all__ = ["distance_field", "prepared_grid", "check_grid", "check_cell", "PreparedGrid"]

# --------------------------------------------------------------------------- heap (indexed, 4-ary)
# The heap holds node ids in ``hn`` and their keys interleaved in ``hk`` (``hk[2i]`` = f,
# ``hk[2i + 1]`` = h, so one comparison touches one cache line); ``pos[node]`` is the node's slot.

@njit(cache=True, inline="always")
def _before(fa: float, ha: float, fb: float, hb: float) -> bool:
    return fa < fb or (fa == fb and ha < hb)


@njit(cache=True)
def _sift_up(i, hn, hk, pos):  # type: ignore[no-untyped-def]
    node = hn[i]
    f = hk[2 * i]
    h = hk[2 * i + 1]
    while i > 0:
        p = (i - 1) >> 2
        if _before(f, h, hk[2 * p], hk[2 * p + 1]):
            pn = hn[p]
            hn[i] = pn
            hk[2 * i] = hk[2 * p]
            hk[2 * i + 1] = hk[2 * p + 1]
            pos[pn] = i
            i = p
        else:
            break
    hn[i] = node
    hk[2 * i] = f
    hk[2 * i + 1] = h
    pos[node] = i


@njit(cache=True)
def _sift_down(i, n, hn, hk, pos):  # type: ignore[no-untyped-def]
    node = hn[i]
    f = hk[2 * i]
    h = hk[2 * i + 1]
    while True:
        c = 4 * i + 1
        if c >= n:
            break
        best = c
        bf = hk[2 * c]
        bh = hk[2 * c + 1]
        for j in range(c + 1, min(c + 4, n)):
            if _before(hk[2 * j], hk[2 * j + 1], bf, bh):
                best = j
                bf = hk[2 * j]
                bh = hk[2 * j + 1]
        if _before(bf, bh, f, h):
            bn = hn[best]
            hn[i] = bn
            hk[2 * i] = bf
            hk[2 * i + 1] = bh
            pos[bn] = i
            i = best
        else:
            break
    hn[i] = node
    hk[2 * i] = f
    hk[2 * i + 1] = h
    pos[node] = i


# --------------------------------------------------------------------------- kernels
# ``moves[p]`` is a bit mask of the legal moves out of padded cell p (bit k = worldgen.grid.MOVES[k]),
# so the inner loop tests one bit instead of loading the target and both corner cells.

_DR = np.array([m[0] for m in MOVES], dtype=np.int64)
_DC = np.array([m[1] for m in MOVES], dtype=np.int64)
_COST = np.array(MOVE_COSTS, dtype=np.float64)


@njit(cache=True)
def _dijkstra_kernel(moves, wp, source, dr, dc, cost, n_free):  # type: ignore[no-untyped-def]
    """Dijkstra from ``source`` over the padded flat grid; inf where unreachable."""
    size = moves.shape[0]
    off = dr * wp + dc
    dist = np.full(size, np.inf)
    closed = np.zeros(size, dtype=np.bool_)
    pos = np.empty(size, dtype=np.int32)
    hn = np.empty(n_free, dtype=np.int32)
    hk = np.zeros(2 * n_free, dtype=np.float64)
    dist[source] = 0.0
    hn[0] = source
    pos[source] = 0
    n = 1
    while n > 0:
        u = hn[0]
        n -= 1
        if n > 0:
            hn[0] = hn[n]
            hk[0] = hk[2 * n]
            hk[1] = hk[2 * n + 1]
            _sift_down(0, n, hn, hk, pos)
        closed[u] = True
        du = dist[u]
        m = moves[u]
        for k in range(8):
            if not (m >> k) & 1:
                continue
            v = u + off[k]
            if closed[v]:
                continue
            nd = du + cost[k]
            if nd < dist[v]:
                if dist[v] == np.inf:
                    i = n
                    hn[i] = v
                    n += 1
                else:
                    i = pos[v]
                dist[v] = nd
                hk[2 * i] = nd
                _sift_up(i, hn, hk, pos)
    return dist


# --------------------------------------------------------------------------- per-grid buffers

def _move_masks(occ: np.ndarray) -> np.ndarray:
    """Flat uint8 bit masks of the legal moves of every cell of the padded grid (0 on the ring and obstacles)."""
    h, w = occ.shape
    free = np.zeros((h + 2, w + 2), dtype=bool)
    free[1:-1, 1:-1] = ~occ
    centre = free[1:-1, 1:-1]
    acc = np.zeros((h, w), dtype=np.uint8)
    for k, (dr, dc) in enumerate(MOVES):
        ok = centre & free[1 + dr:h + 1 + dr, 1 + dc:w + 1 + dc]
        if dr and dc:
            ok &= free[1 + dr:h + 1 + dr, 1:w + 1] & free[1:h + 1, 1 + dc:w + 1 + dc]
        acc |= ok.astype(np.uint8) << k
    masks = np.zeros((h + 2, w + 2), dtype=np.uint8)
    masks[1:-1, 1:-1] = acc
    return masks.ravel()


class PreparedGrid:
    """One grid's move masks (padded, flat) and the A* buffers sized for it."""

    _STAMP_LIMIT = 2**30 - 2  # state values 2*stamp and 2*stamp+1 must fit in int32

    def __init__(self, occ: np.ndarray) -> None:
        h, w = occ.shape
        if (h + 2) * (w + 2) >= 2**31:
            raise WorldError(f"grid {h}x{w} is too large for A* (at most 2^31 cells)")
        self.occ = occ.copy()
        self.h, self.w, self.wp = h, w, w + 2
        self.moves = _move_masks(occ)
        self.n_free = int(np.count_nonzero(~occ))
        self.g: np.ndarray | None = None  # the A* buffers, allocated on the first query (a field needs none)
        self.stamp = 0

    def alloc(self) -> None:
        """Allocate the A* buffers (g, parent, per-query state stamps, heap) once for this grid."""
        if self.g is not None:
            return
        size = self.moves.size
        self.g = np.empty(size, dtype=np.float64)
        self.parent = np.empty(size, dtype=np.int32)
        self.state = np.zeros(size, dtype=np.int32)
        self.pos = np.empty(size, dtype=np.int32)
        self.hn = np.empty(self.n_free, dtype=np.int32)
        self.hk = np.empty(2 * self.n_free, dtype=np.float64)

    def next_stamp(self) -> int:
        if self.stamp >= self._STAMP_LIMIT:
            self.state.fill(0)
            self.stamp = 0
        self.stamp += 1
        return self.stamp

    def flat(self, cell: Cell) -> int:
        return (cell[0] + 1) * self.wp + cell[1] + 1


_local = threading.local()


def check_grid(occ: Any) -> np.ndarray:
    if not isinstance(occ, np.ndarray) or occ.dtype != np.bool_:
        raise WorldError(f"occupancy grid must be a boolean numpy array, got {type(occ).__name__}"
                         + (f" of dtype {occ.dtype}" if isinstance(occ, np.ndarray) else ""))
    if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
        raise WorldError(f"occupancy grid must be a non-empty 2-D array, got shape {occ.shape}")
    return occ


def check_cell(occ: np.ndarray, cell: Any, what: str) -> Cell:
    """``cell`` as a (row, col) pair, checked to be a free in-bounds cell of ``occ``."""
    ri, ci = as_cell(cell, what)
    h, w = occ.shape
    if not (0 <= ri < h and 0 <= ci < w):
        raise WorldError(f"{what} {(ri, ci)} is outside the {h}x{w} grid")
    if occ[ri, ci]:
        raise WorldError(f"{what} {(ri, ci)} is inside an obstacle")
    return ri, ci


def prepared_grid(occ: np.ndarray) -> PreparedGrid:
    """The cached buffers for ``occ`` (rebuilt when the grid's shape or content changed)."""
    prep: PreparedGrid | None = getattr(_local, "prep", None)
    if prep is None or prep.occ.shape != occ.shape or not np.array_equal(prep.occ, occ):
        prep = PreparedGrid(occ)
        _local.prep = prep
    return prep



def distance_field(occ: np.ndarray, goal: Cell) -> np.ndarray:
    """Cost-to-go to ``goal`` of every cell (float64, H×W, cell units; inf at obstacles and unreachable cells)."""
    occ = check_grid(occ)
    t = check_cell(occ, goal, "goal")
    prep = prepared_grid(occ)
    dist = _dijkstra_kernel(prep.moves, prep.wp, prep.flat(t), _DR, _DC, _COST, prep.n_free)
    return dist.reshape(prep.h + 2, prep.wp)[1:-1, 1:-1].copy()
