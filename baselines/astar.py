"""Optimal 8-connected A* and the geodesic distance field, on the grid's move rule.

The move rule is the one in :mod:`worldgen.grid` (the MovingAI convention): straight steps cost 1,
diagonal steps sqrt(2), and a diagonal step is illegal when either orthogonal cell it passes is an
obstacle (no corner cutting). With it, :func:`astar` reproduces MovingAI ``.scen`` optimal lengths.

The search runs on the machinery of :mod:`worldgen.distance` (which also holds the geodesic
distance field, re-exported here): numba-compiled, on flat indices into a copy of the grid padded
with one ring of obstacle cells, with a precomputed bit mask of each cell's legal moves, so the
inner loop needs no bounds or corner checks, and an indexed 4-ary heap with decrease-key (each
cell is in the heap at most once, so memory is bounded by the grid).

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
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from worldgen.distance import (_COST, _DC, _DR, _sift_down, _sift_up, check_cell, check_grid, distance_field,
                               prepared_grid)
from worldgen.errors import ParameterError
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
        # heap pop written out, as in worldgen.distance: a shared numba helper measured 1.27x -> 1.53x pyastar2d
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



# --------------------------------------------------------------------------- public API

def _check_cap(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"the expansion cap must be a positive integer, got {value!r}")
    return int(value)


def astar(occ: np.ndarray, start: Cell, goal: Cell, max_expansions: int | None = None) -> AStarResult:
    """Optimal 8-connected path from ``start`` to ``goal`` on ``occ`` (True = obstacle).

    Start and goal must be free in-bounds cells (else :class:`WorldError`). An unreachable goal
    gives ``cells=None, length=inf``. ``max_expansions`` (None = no cap) stops the search after
    that many expansions; the result is then ``capped`` with no path.
    """
    occ = check_grid(occ)
    s = check_cell(occ, start, "start")
    t = check_cell(occ, goal, "goal")
    cap = 0 if max_expansions is None else _check_cap(max_expansions)
    prep = prepared_grid(occ)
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


