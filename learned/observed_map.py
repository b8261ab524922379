"""Each agent's map as seen (``map = observed``) and its region segmentation, updated incrementally.

The paper recomputes the connectivity table "if the environment information has been updated"
(Algorithm 3). Here every agent's map starts unknown, read as free; a cell hit by one of its rays
becomes an obstacle when it is an obstacle of the world's binary map (so the observed map is
always a sub-map of the true one, and on polygon worlds the cell just beyond a wall hit counts only
when the raster marks it). After each observation only the regions holding a newly marked cell
are recomputed: the region's tile is labelled (4-connected flood fill, the grid's move rule for
reachability), its border touches and its connectivity table ``C(i, ·, ·)`` rebuilt, its cells'
Markov multipliers re-derived, and the multiplier of each of its cells refolded as the maximum over
the (one, two or four) regions holding it. The result equals :func:`worldgen.segmentation.segment`
of the observed map (table and multiplier; tested). All agents are updated in one numba call.

A reset puts an agent's map back to the initial one by copying back only what its episode changed:
every region an update recomputed is recorded once per agent (``_touched`` / ``_list`` /
``_count``), and the region's table row, tile multipliers and the occupancy and multiplier of its
cells are copied from the initial map. That is exact: a cell is marked only together with every
region holding it, and the multiplier of a cell is written only when a region holding it is
recomputed. It costs a few regions per episode instead of the whole map (104 kB per agent on the
London block). The maps must therefore be changed only through :meth:`ObservedMaps.observe` and
:meth:`ObservedMaps.reset` (reading them is free).

The geometry that does not depend on obstacles (region origins and shapes, border layouts, the
border part toward the goal of each tile cell) is taken once from the segmentation of the empty
map (``Segmentation`` internals ``_r0, _c0, _h, _w, _class, _bmaps, _exit_parts``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from worldgen.errors import ParameterError
from worldgen.segmentation import SegmentationParams, segment
from worldgen.world import Cell


@njit(cache=True)
def _update_region(occ, i, r0, c0, h, w, bmap, exit_k, goal_u, goal_v, nb, table, tile_m, lab, stack, touch):
    """Recompute region ``i`` of one agent: labels, touches, ``table[i]`` and ``tile_m[i]``."""
    N = lab.shape[0]
    lab[:, :] = 0
    n = 0
    for u0 in range(h):
        for v0 in range(w):
            if lab[u0, v0] != 0 or occ[r0 + u0, c0 + v0]:
                continue
            n += 1
            lab[u0, v0] = n
            top = 0
            stack[0] = u0 * N + v0
            top = 1
            while top > 0:
                top -= 1
                u, v = divmod(stack[top], N)
                for du, dv in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    a, b = u + du, v + dv
                    if 0 <= a < h and 0 <= b < w and lab[a, b] == 0 and not occ[r0 + a, c0 + b]:
                        lab[a, b] = n
                        stack[top] = a * N + b
                        top += 1
    touch[: n + 1, :] = False
    for u in range(h):
        for v in range(w):
            k = bmap[u, v]
            if k >= 0 and lab[u, v] > 0:
                touch[lab[u, v], k] = True
    table[i, :, :] = 0
    for c in range(1, n + 1):
        for j in range(nb):
            if touch[c, j]:
                for k in range(nb):
                    if touch[c, k]:
                        table[i, j, k] = 1
    gl = lab[goal_u, goal_v] if goal_u >= 0 else 0
    tile_m[i, :, :] = 0
    for u in range(h):
        for v in range(w):
            c = lab[u, v]
            if c == 0:
                continue
            if goal_u >= 0:
                tile_m[i, u, v] = 1 if c == gl else 0
            else:
                k = exit_k[i, u, v]
                tile_m[i, u, v] = 1 if (k >= 0 and touch[c, k]) else 0


@njit(cache=True)
def _holders(x, s, R):
    """First and last region index (along one axis) holding cell coordinate ``x``."""
    a = min(x // s, R - 1)
    lo = a - 1 if (x % s == 0 and x > 0 and a * s == x) else a
    return lo, a


@njit(cache=True)
def _refresh(occ, mult, table, tile_m, todo, nt, r0s, c0s, hs, ws, cls, bmaps, exit_k, goal_u, goal_v,
             s, Rr, Rc, nb, lab, stack, touch):
    """One agent: recompute regions ``todo[:nt]`` and refold the multiplier of their cells."""
    for t in range(nt):
        i = todo[t]
        _update_region(occ, i, r0s[i], c0s[i], hs[i], ws[i], bmaps[cls[i]], exit_k, goal_u[i], goal_v[i],
                       nb, table, tile_m, lab, stack, touch)
    for t in range(nt):
        i = todo[t]
        for u in range(hs[i]):
            r = r0s[i] + u
            alo, ahi = _holders(r, s, Rr)
            for v in range(ws[i]):
                c = c0s[i] + v
                blo, bhi = _holders(c, s, Rc)
                best = 0
                for a in range(alo, ahi + 1):
                    for b in range(blo, bhi + 1):
                        j = a * Rc + b
                        val = tile_m[j, r - r0s[j], c - c0s[j]]
                        if val > best:
                            best = val
                mult[r, c] = best


@njit(cache=True)
def _observe(occ, mult, table, tile_m, truth, hits, active, r0s, c0s, hs, ws, cls, bmaps, exit_k, goal_u, goal_v,
             s, Rr, Rc, nb, dirty, lab, stack, touch, todo, touched, lst, count):
    """Mark the hit cells of every agent and update the regions they changed; returns #regions redone.

    Only agents with ``active[m]`` are looked at. Every recomputed region not yet recorded for the
    agent since its reset is appended to ``lst[m]``.
    """
    M = occ.shape[0]
    redone = 0
    for m in range(M):
        if not active[m]:
            continue
        nt = 0
        for q in range(hits.shape[1]):
            r, c = hits[m, q, 0], hits[m, q, 1]
            if r < 0 or not truth[r, c] or occ[m, r, c]:
                continue
            occ[m, r, c] = True
            alo, ahi = _holders(r, s, Rr)
            blo, bhi = _holders(c, s, Rc)
            for a in range(alo, ahi + 1):
                for b in range(blo, bhi + 1):
                    i = a * Rc + b
                    if not dirty[i]:
                        dirty[i] = True
                        todo[nt] = i
                        nt += 1
        if nt == 0:
            continue  # most agents see nothing new; a call with its array views costs ~0.5 µs
        _refresh(occ[m], mult[m], table[m], tile_m[m], todo, nt, r0s, c0s, hs, ws, cls, bmaps, exit_k,
                 goal_u, goal_v, s, Rr, Rc, nb, lab, stack, touch)
        for t in range(nt):
            i = todo[t]
            dirty[i] = False
            if not touched[m, i]:
                touched[m, i] = True
                lst[m, count[m]] = i
                count[m] += 1
        redone += nt
    return redone


@njit(cache=True)
def _restore(which, occ, mult, table, tile_m, occ0, mult0, table0, tile_m0, r0s, c0s, hs, ws, touched, lst, count):
    """Copy the initial map back into the regions each agent in ``which`` changed since its reset."""
    for m in which:
        for t in range(count[m]):
            i = lst[m, t]
            touched[m, i] = False
            table[m, i] = table0[i]
            tile_m[m, i] = tile_m0[i]
            for r in range(r0s[i], r0s[i] + hs[i]):
                for c in range(c0s[i], c0s[i] + ws[i]):
                    occ[m, r, c] = occ0[r, c]
                    mult[m, r, c] = mult0[r, c]
        count[m] = 0


class ObservedMaps:
    """The observed maps of ``agents`` agents on one world (occupancy, tables, multipliers)."""

    def __init__(self, truth: np.ndarray, params: SegmentationParams, goal: Cell, agents: int) -> None:
        self.truth = np.ascontiguousarray(truth, dtype=bool)
        H, W = self.truth.shape
        self.params = params
        self.goal = (int(goal[0]), int(goal[1]))
        seg0 = segment(np.zeros((H, W), dtype=bool), params, goal=self.goal)
        N, lam = params.region, params.parts
        self._s = N - 1
        self._Rr, self._Rc = seg0.grid_shape
        self._nb = 4 * lam
        self._r0 = seg0._r0.astype(np.int64)
        self._c0 = seg0._c0.astype(np.int64)
        self._h = seg0._h.astype(np.int64)
        self._w = seg0._w.astype(np.int64)
        self._cls = np.asarray(seg0._class, dtype=np.int64)
        self._bmaps = np.ascontiguousarray(seg0._bmaps.astype(np.int64))
        exit_k, goal_tiles, _ = seg0._exit_parts(self.goal)
        self._exit_k = np.ascontiguousarray(exit_k.astype(np.int64))
        K = seg0.num_regions
        self._goal_u = np.full(K, -1, dtype=np.int64)
        self._goal_v = np.full(K, -1, dtype=np.int64)
        self._goal_u[goal_tiles] = self.goal[0] - self._r0[goal_tiles]
        self._goal_v[goal_tiles] = self.goal[1] - self._c0[goal_tiles]
        self._dirty = np.zeros(K, dtype=np.bool_)
        self._todo = np.empty(K, dtype=np.int64)
        self._lab = np.zeros((N, N), dtype=np.int64)
        self._stack = np.zeros(N * N, dtype=np.int64)
        self._touch = np.zeros((N * N + 1, self._nb), dtype=np.bool_)
        self._occ0 = np.zeros((H, W), dtype=np.bool_)
        self._mult0 = np.zeros((H, W), dtype=np.uint8)
        self._table0 = np.zeros((K, self._nb, self._nb), dtype=np.uint8)
        self._tile_m0 = np.zeros((K, N, N), dtype=np.uint8)
        _refresh(self._occ0, self._mult0, self._table0, self._tile_m0, np.arange(K, dtype=np.int64), K, *self._geometry(),
                 self._lab, self._stack, self._touch)
        self.agents = 0
        self.resize(agents)

    def resize(self, agents: int) -> None:
        """Allocate ``agents`` maps in the initial state."""
        self.agents = int(agents)
        self.occ = np.repeat(self._occ0[None], self.agents, axis=0)
        self.multiplier = np.repeat(self._mult0[None], self.agents, axis=0)
        self.table = np.repeat(self._table0[None], self.agents, axis=0)
        self.tile_m = np.repeat(self._tile_m0[None], self.agents, axis=0)
        K = len(self._r0)
        self._touched = np.zeros((self.agents, K), dtype=np.bool_)
        self._list = np.zeros((self.agents, K), dtype=np.int64)
        self._count = np.zeros(self.agents, dtype=np.int64)
        self._all = np.ones(self.agents, dtype=np.bool_)

    def set_initial(self, hits: np.ndarray) -> None:
        """Make every episode start from the unknown map plus the ray hits ``(R, 2)`` seen at the start
        (every agent's map is set to it)."""
        occ = self._occ0.copy()[None]
        mult, table, tile_m = self._mult0.copy()[None], self._table0.copy()[None], self._tile_m0.copy()[None]
        h = np.ascontiguousarray(np.asarray(hits, dtype=np.int64).reshape(1, -1, 2))
        K = len(self._r0)
        _observe(occ, mult, table, tile_m, self.truth, h, np.ones(1, dtype=np.bool_), *self._geometry(), *self._scratch(),
                 np.zeros((1, K), dtype=np.bool_), np.zeros((1, K), dtype=np.int64), np.zeros(1, dtype=np.int64))
        self._occ0, self._mult0, self._table0, self._tile_m0 = occ[0], mult[0], table[0], tile_m[0]
        self.resize(self.agents)

    @property
    def initial_multiplier(self) -> np.ndarray:
        """The multiplier every episode starts with."""
        return self._mult0

    def reset(self, which: np.ndarray) -> None:
        """Put the maps of the agents where ``which`` is True back to the initial map (unknown =
        free, plus what :meth:`set_initial` gave), copying back only the regions they changed."""
        idx = np.flatnonzero(np.asarray(which, dtype=bool))
        if len(idx):
            _restore(idx, self.occ, self.multiplier, self.table, self.tile_m, self._occ0, self._mult0, self._table0,
                     self._tile_m0, self._r0, self._c0, self._h, self._w, self._touched, self._list, self._count)

    def observe(self, hits: np.ndarray, which: np.ndarray | None = None) -> int:
        """Mark the ray hits ``(M, R, 2)`` (row, col; -1 = none) of the agents in ``which`` (default
        all; the rows of the others are not read) and update; returns #regions recomputed."""
        h = hits
        if not (isinstance(h, np.ndarray) and h.dtype == np.int64 and h.ndim == 3 and h.flags.c_contiguous):
            h = np.ascontiguousarray(np.asarray(hits, dtype=np.int64).reshape(self.agents, -1, 2))
        active = self._all if which is None else np.asarray(which, dtype=np.bool_)
        if active.shape != (self.agents,):
            raise ParameterError(f"which must be a ({self.agents},) mask, got shape {active.shape}")
        return int(_observe(self.occ, self.multiplier, self.table, self.tile_m, self.truth, h, active,
                            *self._geometry(), *self._scratch(), self._touched, self._list, self._count))

    def _geometry(self) -> tuple:
        return (self._r0, self._c0, self._h, self._w, self._cls, self._bmaps, self._exit_k, self._goal_u,
                self._goal_v, self._s, self._Rr, self._Rc, self._nb)

    def _scratch(self) -> tuple:
        return self._dirty, self._lab, self._stack, self._touch, self._todo
