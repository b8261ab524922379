"""Optimal 8-connected A* and the geodesic distance field, on the grid's move rule.

The move rule is the one in :mod:`worldgen.grid` (the MovingAI convention): straight steps cost 1,
diagonal steps sqrt(2), and a diagonal step is illegal when either orthogonal cell it passes is an
obstacle (no corner cutting). With it, :func:`astar` reproduces MovingAI ``.scen`` optimal lengths.

Both searches are compiled with numba and run on flat indices into a copy of the grid padded with
one ring of obstacle cells, with a precomputed bit mask of each cell's legal moves, so the inner
loop needs no bounds or corner checks. They use an indexed 4-ary heap with decrease-key (each cell
is in the heap at most once, so memory is bounded by the grid).

- :func:`astar` uses the octile heuristic (consistent for this move rule) and breaks ties on
  ``f = g + h`` in favour of the smaller ``h`` (the deeper node), which keeps expansions low on
  open ground; equal ``(f, h)`` keys pop in a fixed order, so results are deterministic. The
  per-grid buffers (move masks, g, parent, visited stamps, heap) are kept between calls on the same grid
  (one cache per thread), and "visited" is a per-query stamp, so a query costs time in
  proportion to the cells it touches, not to the grid size.
- :func:`distance_field` is Dijkstra from the goal over every reachable cell. The moves are
  symmetric (a diagonal needs the same two orthogonal cells free in both directions), so the
  distance from the goal is the cost-to-go to the goal.

Lengths are in cell units. The path length A* reports is recounted from the path as
``straight + sqrt(2) * diagonal`` steps, exactly as :func:`worldgen.grid.path_length` computes it.
The octile heuristic is written the same way, ``|dr - dc| + sqrt(2) * min(dr, dc)``.

The first call in a fresh environment compiles the kernels (a few seconds); numba caches the
machine code next to this file (``cache=True``), so later processes only load it.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from worldgen.errors import ParameterError, WorldError
from worldgen.grid import MOVE_COSTS, MOVES
from worldgen.planning import Budget, Outcome, PlanResult, cells_to_trajectory
from worldgen.world import Cell, World

__all__ = ["AStarPlanner", "AStarResult", "astar", "distance_field", "warmup"]

_SQRT2 = math.sqrt(2.0)
_STATUS_FOUND = 0
_STATUS_UNREACHABLE = 1
_STATUS_CAPPED = 2


@dataclass(frozen=True)
class AStarResult:
    """The result of one A* query.

    ``cells`` is the optimal path from start to goal inclusive as ``(row, col)`` tuples (None when
    the goal is unreachable or the expansion cap was hit), ``length`` its length in cell units
    (inf when there is no path), ``expanded`` the number of nodes taken off the open list.
    ``capped`` is True when the search stopped at ``max_expansions`` before deciding.
    """

    cells: list[Cell] | None
    length: float
    expanded: int
    capped: bool = False

    @property
    def found(self) -> bool:
        return self.cells is not None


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
def _astar_kernel(moves, wp, start, goal, dr, dc, cost, g, parent, state, pos, hn, hk,
                  stamp, max_expand):  # type: ignore[no-untyped-def]
    """A* on the padded flat grid; returns (path as flat indices, expanded, status, straight, diagonal)."""
    off = dr * wp + dc
    sqrt2 = np.sqrt(2.0)
    open_v = 2 * stamp
    closed_v = 2 * stamp + 1
    gr = goal // wp
    gc = goal - gr * wp
    sr = start // wp
    a = abs(sr - gr)
    b = abs(start - sr * wp - gc)
    h0 = abs(a - b) + sqrt2 * min(a, b)
    state[start] = open_v
    g[start] = 0.0
    parent[start] = -1
    hn[0] = start
    hk[0] = h0
    hk[1] = h0
    pos[start] = 0
    n = 1
    expanded = 0
    status = _STATUS_UNREACHABLE
    while n > 0:
        u = hn[0]
        n -= 1
        if n > 0:
            hn[0] = hn[n]
            hk[0] = hk[2 * n]
            hk[1] = hk[2 * n + 1]
            _sift_down(0, n, hn, hk, pos)
        state[u] = closed_v
        expanded += 1
        if u == goal:
            status = _STATUS_FOUND
            break
        if max_expand > 0 and expanded >= max_expand:
            status = _STATUS_CAPPED
            break
        gu = g[u]
        m = moves[u]
        ur = u // wp
        uc = u - ur * wp
        for k in range(8):
            if not (m >> k) & 1:
                continue
            v = u + off[k]
            st = state[v]
            if st == closed_v:
                continue
            ng = gu + cost[k]
            if st != open_v:
                state[v] = open_v
                g[v] = ng
                parent[v] = u
                a = abs(ur + dr[k] - gr)
                b = abs(uc + dc[k] - gc)
                hv = abs(a - b) + sqrt2 * min(a, b)
                hn[n] = v
                hk[2 * n] = ng + hv
                hk[2 * n + 1] = hv
                n += 1
                _sift_up(n - 1, hn, hk, pos)
            elif ng < g[v]:
                g[v] = ng
                parent[v] = u
                i = pos[v]
                hk[2 * i] = ng + hk[2 * i + 1]
                _sift_up(i, hn, hk, pos)
    if status != _STATUS_FOUND:
        return np.empty(0, dtype=np.int64), expanded, status, 0, 0
    count = 1
    v = goal
    while v != start:
        v = parent[v]
        count += 1
    path = np.empty(count, dtype=np.int64)
    v = goal
    straight = 0
    diagonal = 0
    for i in range(count - 1, -1, -1):
        path[i] = v
        if i > 0:
            p = parent[v]
            d = v - p
            if d == 1 or d == -1 or d == wp or d == -wp:
                straight += 1
            else:
                diagonal += 1
            v = p
    return path, expanded, status, straight, diagonal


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


class _Prepared:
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


def _check_grid(occ: Any) -> np.ndarray:
    if not isinstance(occ, np.ndarray) or occ.dtype != np.bool_:
        raise WorldError(f"occupancy grid must be a boolean numpy array, got {type(occ).__name__}"
                         + (f" of dtype {occ.dtype}" if isinstance(occ, np.ndarray) else ""))
    if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
        raise WorldError(f"occupancy grid must be a non-empty 2-D array, got shape {occ.shape}")
    return occ


def _check_cell(occ: np.ndarray, cell: Any, what: str) -> Cell:
    try:
        r, c = cell
        ri, ci = int(r), int(c)
    except (TypeError, ValueError) as exc:
        raise WorldError(f"{what} must be a (row, col) pair of integers, got {cell!r}") from exc
    if ri != r or ci != c:
        raise WorldError(f"{what} must be a (row, col) pair of integers, got {cell!r}")
    h, w = occ.shape
    if not (0 <= ri < h and 0 <= ci < w):
        raise WorldError(f"{what} {(ri, ci)} is outside the {h}x{w} grid")
    if occ[ri, ci]:
        raise WorldError(f"{what} {(ri, ci)} is inside an obstacle")
    return ri, ci


def _check_cap(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"the expansion cap must be a positive integer, got {value!r}")
    return int(value)


def _prepared(occ: np.ndarray) -> _Prepared:
    """The cached buffers for ``occ`` (rebuilt when the grid's shape or content changed)."""
    prep: _Prepared | None = getattr(_local, "prep", None)
    if prep is None or prep.occ.shape != occ.shape or not np.array_equal(prep.occ, occ):
        prep = _Prepared(occ)
        _local.prep = prep
    return prep


# --------------------------------------------------------------------------- public API

def astar(occ: np.ndarray, start: Cell, goal: Cell, max_expansions: int | None = None) -> AStarResult:
    """Optimal 8-connected path from ``start`` to ``goal`` on ``occ`` (True = obstacle).

    Start and goal must be free in-bounds cells (else :class:`WorldError`). An unreachable goal
    gives ``cells=None, length=inf``. ``max_expansions`` (None = no cap) stops the search after
    that many expansions; the result is then ``capped`` with no path.
    """
    occ = _check_grid(occ)
    s = _check_cell(occ, start, "start")
    t = _check_cell(occ, goal, "goal")
    cap = 0 if max_expansions is None else _check_cap(max_expansions)
    prep = _prepared(occ)
    prep.alloc()
    stamp = prep.next_stamp()
    path, expanded, status, straight, diagonal = _astar_kernel(
        prep.moves, prep.wp, prep.flat(s), prep.flat(t), _DR, _DC, _COST, prep.g, prep.parent, prep.state,
        prep.pos, prep.hn, prep.hk, stamp, cap)
    if status != _STATUS_FOUND:
        return AStarResult(None, math.inf, int(expanded), capped=status == _STATUS_CAPPED)
    rows, cols = np.divmod(path, prep.wp)
    cells = list(zip((rows - 1).tolist(), (cols - 1).tolist()))
    return AStarResult(cells, straight + _SQRT2 * diagonal, int(expanded))


def distance_field(occ: np.ndarray, goal: Cell) -> np.ndarray:
    """Cost-to-go to ``goal`` of every cell (float64, H×W, cell units; inf at obstacles and unreachable cells)."""
    occ = _check_grid(occ)
    t = _check_cell(occ, goal, "goal")
    prep = _prepared(occ)
    dist = _dijkstra_kernel(prep.moves, prep.wp, prep.flat(t), _DR, _DC, _COST, prep.n_free)
    return dist.reshape(prep.h + 2, prep.wp)[1:-1, 1:-1].copy()


def warmup() -> float:
    """Compile (or load from numba's cache) both kernels on a tiny grid; returns the seconds it took."""
    t0 = time.perf_counter()
    occ = np.zeros((3, 3), dtype=bool)
    occ[1, 1] = True
    astar(occ, (0, 0), (2, 2))
    distance_field(occ, (0, 0))
    return time.perf_counter() - t0


class AStarPlanner:
    """A* as a :class:`worldgen.planning.Planner`: the optimal grid path through the cell centres.

    ``budget.steps`` caps the number of expansions (outcome ``failed`` when hit before a
    decision). ``budget.time_s`` cannot interrupt the compiled search; a run that took longer is
    still returned, with ``stats["over_time_budget"] = True``. The seed is unused (A* is
    deterministic). An unreachable goal gives outcome ``failed`` with an empty trajectory.
    """

    name = "astar"

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        t0 = time.perf_counter()
        res = astar(world.occ, world.start, world.goal, max_expansions=budget.steps)
        elapsed = time.perf_counter() - t0
        stats: dict[str, Any] = {"expanded": res.expanded, "length_cells": res.length}
        if budget.time_s is not None:
            stats["over_time_budget"] = elapsed > budget.time_s
        if res.cells is None:
            stats["reason"] = "expansion cap reached" if res.capped else "goal unreachable from start"
            return PlanResult(self.name, Outcome.FAILED, np.empty((0, 2)), math.inf, elapsed, None, stats)
        traj = cells_to_trajectory(world, res.cells)
        return PlanResult(self.name, Outcome.REACHED, traj, res.length * world.cell_size, elapsed,
                          res.cells, stats)


