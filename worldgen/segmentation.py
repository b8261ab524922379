"""Region segmentation (paper §III-B, Algorithm 1): regions, ordered border parts, connectivity.

Geometry (DESIGN.md, binding):

* Regions are squares of side ``N`` laid with stride ``N - 1``, so neighbouring regions share one
  row or column of cells; the last row/column of regions is clipped to the map. Region ``(a, b)``
  covers rows ``[a(N-1), min(a(N-1)+N, H))`` and likewise for columns; its id is ``a * Rc + b``.
  A 20×20 map with ``N = 6`` gives 4×4 = 16 regions.
* A region's perimeter has four sides, walked clockwise from the top-left corner: top (left to
  right), right (top to bottom), bottom (right to left), left (bottom to top). Each side is split
  into ``λ`` parts, giving the ``4λ`` ordered borders ``k = side * λ + part`` (0-based; the paper's
  border ``k + 1``). Corner cells: configuration A gives a corner to the side that *starts* there
  going clockwise, configuration B to the side that *ends* there (paper Fig. 4: A puts the top-right
  corner in border 3, B in border 2). Region ``(a, b)`` uses A when ``a + b`` is even, B otherwise
  (the checkerboard of Fig. 5), so a side shared by two regions is the same cells in both.
* A side's cells are split into ``λ`` parts by absolute position (sorted by row or column, part
  ``p`` holds positions ``[p·n//λ, (p+1)·n//λ)`` of its ``n`` cells), so both regions sharing it
  agree; the parts are then numbered in the region's clockwise order. A clipped side shorter than
  ``λ`` has empty parts (they never connect to anything).
* Every border part has one global node id; a part shared by two regions is one node. Horizontal
  sides come first: the side on horizontal line ``a`` (``0 ≤ a ≤ Rr``) above region column ``b``
  has parts ``(a·Rc + b)·λ + p``; then vertical sides: line ``b`` (``0 ≤ b ≤ Rc``) beside region row
  ``a``: ``Hn + (a·(Rc+1) + b)·λ + p`` with ``Hn = (Rr+1)·Rc·λ``.

Connectivity ``C(i, j, k)`` is 1 when a free cell of border ``k`` is reachable from a free cell of
border ``j`` moving only inside region ``i`` with the grid's move rule (8-connected, no corner
cutting, which for reachability is 4-connected labelling, see :mod:`worldgen.grid`); ``C(i, j, j)``
is 1 when border ``j`` has a free cell. All regions are labelled in one ``scipy.ndimage.label``
pass over the stacked region tiles; border touches are scattered into a (component × border) table.

The border graph joins two nodes when ``C = 1`` between them in some region. It also joins two
nodes that hold the same free cell: the cell where four regions meet lies on two different
horizontal (or vertical) parts, one per pair of regions, and without this edge a path through that
one cell would have no route. With it, the goal reachable from the start implies a route exists
(the converse can fail when a part holds free cells of different components: Algorithm 1's table
does not see which free cells of a part connect, the paper's reason for keeping parts small).

``nodes = "components"`` (the toolkit's correction beside Algorithm 1, ``nodes = "paper"``). Algorithm
1 makes a part one node even when a wall splits its free cells, so the border graph joins the two
sides of the wall through that part. Under ``components`` a node is a *piece*: the free cells of a
part that have the same component label in every region holding the part. A shared part is split
by the intersection of both regions' partitions (its cells may be connected inside region A and
split inside region B, or the reverse), so each piece is connected inside every region it borders
and both regions agree on it. Two pieces are joined when they have the same component label in a
region (connected inside it), or hold the same free cell (region corners). Then a route exists iff
the goal is reachable, and consecutive route nodes are joined by a free path inside a region
holding both (or share a cell). The table ``C`` is unchanged (Algorithm 1's table over parts is
the same whichever nodes are used); ``node_of`` and ``BorderPart.node`` keep giving part ids,
:meth:`Segmentation.part_nodes` / :meth:`Segmentation.node_part` map between parts and pieces.
Empty parts (no free cell) have no piece.

The per-cell multiplier (DESIGN.md's Markov reading): for a free cell ``s`` of region ``i`` whose
region does not hold the goal, ``k`` is the border part where the straight segment from the centre
of ``s`` to the centre of the goal leaves the region (the perimeter cell holding the exit point;
an exit point on a cell edge goes to the cell of larger index), and the multiplier is 1 when the
component of ``s`` in region ``i`` touches ``k``. In the goal's region it is 1 when ``s`` is in the
goal's component there. A cell in several regions takes the largest value; obstacles are 0. Only
the connectivity tables and component labels feed it, never a path or a distance field. Under
``components`` the exit node is a piece: the one holding the exit cell when it is free, else the
piece(s) of the exit part holding its free cell nearest the exit cell along the part (both on a
tie); the multiplier is 1 when the component of ``s`` holds that piece. The ``entry`` reading is
defined on parts only (``nodes = "paper"``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Iterator, Sequence

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from .errors import ParameterError
from .world import Cell

# Labels each tile of a (K, N, N) stack separately: 4-connectivity inside a tile, none across tiles.
_TILE_STRUCTURE = np.zeros((3, 3, 3), dtype=bool)
_TILE_STRUCTURE[1] = ndimage.generate_binary_structure(2, 1)


NODES = ("paper", "components")


@dataclass(frozen=True)
class SegmentationParams:
    """Region side ``region`` (the paper's N, default 6), parts per side ``parts`` (λ, default 2)
    and what a border-graph node is, ``nodes``: ``"paper"`` (Algorithm 1: a part is one node) or
    ``"components"`` (a part's free cells split into the pieces connected inside both regions that
    hold it, each piece one node; see the module docstring).

    A region's side has ``region - 1`` cells of its own (corners go to one side), so ``parts`` may
    be at most ``region - 1``.
    """

    region: int = 6
    parts: int = 2
    nodes: str = "paper"

    def __post_init__(self) -> None:
        if self.nodes not in NODES:
            raise ParameterError(f"segmentation nodes={self.nodes!r}: expected one of {', '.join(NODES)}")
        for name in ("region", "parts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ParameterError(f"segmentation {name} must be an integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.region < 3:
            raise ParameterError(f"segmentation region size N={self.region}: must be at least 3")
        if self.parts < 1:
            raise ParameterError(f"segmentation parts λ={self.parts}: must be at least 1")
        if self.parts > self.region - 1:
            raise ParameterError(f"segmentation parts λ={self.parts} is larger than a region side "
                                 f"({self.region - 1} cells for N={self.region})")

    @classmethod
    def from_metadata(cls, metadata: dict | None, region: int | None = None, parts: int | None = None,
                      nodes: str | None = None) -> "SegmentationParams":
        """Parameters from explicit values, else a world's ``metadata["segmentation"]``, else the defaults."""
        meta = (metadata or {}).get("segmentation") or {}
        if not isinstance(meta, dict):
            meta = {}
        d = cls()
        return cls(region=region if region is not None else meta.get("region", d.region),
                   parts=parts if parts is not None else meta.get("parts", d.parts),
                   nodes=nodes if nodes is not None else meta.get("nodes", d.nodes))


@dataclass(frozen=True)
class BorderPart:
    """One ordered border of a region: its index ``k`` (clockwise, 0-based), global part id (the
    node id under ``nodes="paper"``), cells (K, 2) in clockwise order."""

    index: int
    node: int
    cells: np.ndarray


@dataclass(frozen=True)
class Region:
    """A region: id, half-open ``rows``/``cols`` ranges, corner configuration and its 4λ borders."""

    id: int
    rows: tuple[int, int]
    cols: tuple[int, int]
    config: str
    borders: list[BorderPart] = field(default_factory=list)


@dataclass(frozen=True)
class _Pattern:
    """Border layout of one region shape (h, w, config): index map and clockwise perimeter order."""

    bmap: np.ndarray        # (N, N) int16, border index of each perimeter cell, -1 elsewhere
    order_uv: np.ndarray    # (P, 2) perimeter cells in clockwise walk order
    order_k: np.ndarray     # (P,) border index of each


def _side_part_index(n: int, parts: int) -> np.ndarray:
    """Part (by ascending position) of each of a side's ``n`` cells: positions [p·n//λ, (p+1)·n//λ)."""
    bounds = (np.arange(parts + 1) * n) // parts
    return np.searchsorted(bounds, np.arange(n), side="right") - 1


def _pattern(h: int, w: int, config: str, parts: int, n_side: int) -> _Pattern:
    """Compute the border layout of an ``h``×``w`` region in configuration A or B."""
    # Clockwise walk of each side, corners at both ends: (u, v) tile coordinates.
    walks = [
        [(0, v) for v in range(w)],                   # top, left to right
        [(u, w - 1) for u in range(h)],               # right, top to bottom
        [(h - 1, v) for v in range(w - 1, -1, -1)],   # bottom, right to left
        [(u, 0) for u in range(h - 1, -1, -1)],       # left, bottom to top
    ]
    bmap = np.full((n_side, n_side), -1, dtype=np.int16)
    order_uv: list[tuple[int, int]] = []
    order_k: list[int] = []
    for side, walk in enumerate(walks):
        own = walk[:-1] if config == "A" else walk[1:]   # A: keep the start corner; B: the end corner
        n = len(own)
        part_asc = _side_part_index(n, parts)
        # Walk order is ascending position for top/right and descending for bottom/left.
        ascending = side in (0, 1)
        for q, (u, v) in enumerate(own):
            pos = q if ascending else n - 1 - q
            p = int(part_asc[pos])
            k = side * parts + (p if ascending else parts - 1 - p)
            bmap[u, v] = k
            order_uv.append((u, v))
            order_k.append(k)
    return _Pattern(bmap, np.array(order_uv, dtype=np.int64).reshape(-1, 2), np.array(order_k, dtype=np.int64))


class _RegionList(Sequence[Region]):
    """The regions, built on access (a 1024² map has 40 000 of them; most callers need few)."""

    def __init__(self, seg: "Segmentation") -> None:
        self._seg = seg

    def __len__(self) -> int:
        return self._seg.num_regions

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self._seg._region(j) for j in range(*i.indices(len(self)))]
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"region {i} out of range")
        return self._seg._region(i)

    def __iter__(self) -> Iterator[Region]:
        return (self._seg._region(j) for j in range(len(self)))


class EntryMultiplier:
    """The ``entry`` reading: the RS multiplier as a function of cell and entry border part.

    ``table[i, u, v, j]`` is ``C(i, j, k)`` for the free cell at tile position ``(u, v)`` of region
    ``i`` entered through its border ``j``, ``k`` being the exit part toward the goal (in the goal's
    region: whether border ``j`` reaches the goal's component). :meth:`lookup` takes flat cell
    indices and global entry node ids: the value is the largest over the (at most two) regions that
    have the entry node as a border and hold the cell; an entry id < 0 (not entered any region yet)
    or an entry node not bordering the cell's region falls back to the Markov multiplier.
    """

    def __init__(self, seg: "Segmentation", goal: Cell) -> None:
        self.seg = seg
        self.goal = goal
        self.markov = seg.multiplier(goal)
        lab = seg._labels
        exit_k, goal_tile, goal_lab = seg._exit_parts(goal)
        K, N, _ = lab.shape
        nb = 4 * seg.params.parts
        tab = seg.table.astype(bool)
        # tab[i, j, k]: result[i, cell, j] = tab[i, j, exit_k[i, cell]]
        ek = np.maximum(exit_k.reshape(K, N * N), 0)
        res = tab[np.arange(K)[:, None], :, ek]                 # (K, N*N, nb): tab[i, :, ek] -> j axis last
        if goal_tile.size:
            touch = seg._touch
            for i, gl in zip(goal_tile.tolist(), goal_lab.tolist()):
                res[i] = touch[gl][None, :]
        res &= (lab.reshape(K, N * N) > 0)[:, :, None]
        self.table = res.reshape(K, N, N, nb).astype(np.uint8)

    def lookup(self, flat: np.ndarray, entry: np.ndarray) -> np.ndarray:
        """Multiplier (uint8) of landing on cells ``flat`` (row·W + col) having entered via node ``entry``."""
        seg = self.seg
        flat = np.asarray(flat, dtype=np.int64)
        entry = np.asarray(entry, dtype=np.int64)
        flat, entry = np.broadcast_arrays(flat, entry)
        H, W = seg.shape
        r, c = np.divmod(flat, W)
        out = np.zeros(flat.shape, dtype=np.uint8)
        found = np.zeros(flat.shape, dtype=bool)
        valid_entry = (entry >= 0) & (entry < seg.num_nodes)
        e = np.where(valid_entry, entry, 0)
        for slot in range(2):
            i = seg._part_regions[e, slot]
            j = seg._part_index[e, slot]
            ok = valid_entry & (i >= 0)
            ii = np.where(ok, i, 0)
            u = r - seg._r0[ii]
            v = c - seg._c0[ii]
            ok &= (u >= 0) & (u < seg._h[ii]) & (v >= 0) & (v < seg._w[ii])
            val = self.table[ii, np.where(ok, u, 0), np.where(ok, v, 0), np.where(ok, j, 0)]
            out = np.where(ok, np.maximum(out, val), out)
            found |= ok
        return np.where(found, out, self.markov.reshape(-1)[flat]).astype(np.uint8)


class Segmentation:
    """Region segmentation of one occupancy grid: regions, connectivity tables, border graph.

    Attributes: ``params``, ``shape`` (H, W), ``grid_shape`` (Rr, Rc), ``num_regions``,
    ``num_parts``, ``num_nodes`` (= ``num_parts`` under ``paper``, the number of pieces under
    ``components``), ``table`` ((num_regions, 4λ, 4λ) uint8, the whole C(i, j, k) of Algorithm 1,
    the same in both modes), ``connectivity`` (the same as a list of per-region matrices),
    ``node_of`` ((num_regions, 4λ) global part id of each border: its node under ``paper``; under
    ``components`` :meth:`part_nodes` gives its pieces), ``regions`` (lazy list of :class:`Region`,
    whose ``BorderPart.node`` is the part id), ``border_graph`` (symmetric scipy CSR adjacency over
    nodes) and ``goal`` (the goal given to :func:`segment`, if any).
    """

    def __init__(self, occ: np.ndarray, params: SegmentationParams, goal: Cell | None = None) -> None:
        occ = np.asarray(occ, dtype=bool)
        if occ.ndim != 2:
            raise ParameterError(f"segmentation needs a 2-D occupancy grid, got shape {occ.shape}")
        H, W = occ.shape
        if H < 2 or W < 2:
            raise ParameterError(f"segmentation needs a map of at least 2x2 cells, got {H}x{W}")
        self.occ = occ
        self.params = params
        self.shape = (H, W)
        N, lam = params.region, params.parts
        s = N - 1
        Rr, Rc = math.ceil((H - 1) / s), math.ceil((W - 1) / s)
        self.grid_shape = (Rr, Rc)
        K = Rr * Rc
        self.num_regions = K
        self.num_parts = (Rr + 1) * Rc * lam + Rr * (Rc + 1) * lam
        self._hn = (Rr + 1) * Rc * lam
        a, b = np.divmod(np.arange(K), Rc)
        self._a, self._b = a, b
        self._r0, self._c0 = a * s, b * s
        self._h = np.minimum(self._r0 + N, H) - self._r0
        self._w = np.minimum(self._c0 + N, W) - self._c0
        self._cfg_b = ((a + b) % 2).astype(bool)            # True: configuration B

        # Border layouts, one per distinct region shape.
        keys = (self._h * (N + 1) + self._w) * 2 + self._cfg_b
        present = np.zeros(2 * (N + 1) * (N + 1), dtype=bool)
        present[keys] = True
        uniq = np.flatnonzero(present)
        self._class = (np.cumsum(present) - 1)[keys]
        self._patterns = [_pattern(int(k // 2 // (N + 1)), int(k // 2 % (N + 1)), "B" if k % 2 else "A", lam, N)
                          for k in uniq.tolist()]
        self._bmaps = np.stack([p.bmap for p in self._patterns])   # (classes, N, N)

        # Stacked tiles (cells beyond the map are obstacles), labelled in one pass.
        pad = np.zeros((Rr * s + 1, Rc * s + 1), dtype=bool)
        pad[:H, :W] = ~occ
        tiles = np.lib.stride_tricks.sliding_window_view(pad, (N, N))[::s, ::s]
        tiles = np.ascontiguousarray(tiles.reshape(K, N, N))
        labels, nlab = ndimage.label(tiles, structure=_TILE_STRUCTURE)
        self._labels = labels
        self.num_components = int(nlab)

        # Component x border touch table, then C per region = OR over its components of outer products.
        nb = 4 * lam
        touch = np.zeros((nlab + 1, nb), dtype=bool)
        for ci, pat in enumerate(self._patterns):
            regs = np.flatnonzero(self._class == ci)
            lv = labels[regs[:, None], pat.order_uv[:, 0], pat.order_uv[:, 1]]   # (n_regs, P)
            touch[lv.ravel(), np.tile(pat.order_k, len(regs))] = True
        touch[0] = False
        self._touch = touch
        tile_max = labels.reshape(K, -1).max(axis=1)
        ends = np.maximum.accumulate(tile_max)                      # last label of tiles 0..i
        starts = np.concatenate([[1], ends[:-1] + 1])               # first label of tile i
        nonempty = ends >= starts
        table = np.zeros((K, nb, nb), dtype=np.uint8)
        if nlab:
            t = touch[1:].astype(np.uint8)
            outer = t[:, :, None] & t[:, None, :]
            table[nonempty] = np.bitwise_or.reduceat(outer, starts[nonempty] - 1, axis=0)
        self.table = table
        self._lab_start = starts

        # Global node of every border of every region.
        kk = np.arange(nb)
        side, part = np.divmod(kk, lam)
        asc = np.where(side < 2, part, lam - 1 - part)              # part index by ascending position
        A, B = a[:, None], b[:, None]
        hnode = lambda line, blk: (line * Rc + blk) * lam + asc     # noqa: E731
        vnode = lambda blk, line: self._hn + (blk * (Rc + 1) + line) * lam + asc  # noqa: E731
        self.node_of = np.where(side == 0, hnode(A, B),
                       np.where(side == 1, vnode(A, B + 1),
                       np.where(side == 2, hnode(A + 1, B), vnode(A, B)))).astype(np.int64)
        # Reverse map: each part is a border of at most two regions.
        flat_parts = self.node_of.ravel()
        order = np.argsort(flat_parts, kind="stable")
        sn = flat_parts[order]
        first = np.ones(len(sn), dtype=bool)
        first[1:] = sn[1:] != sn[:-1]
        slot = np.where(first, 0, 1)
        self._part_regions = np.full((self.num_parts, 2), -1, dtype=np.int64)
        self._part_index = np.zeros((self.num_parts, 2), dtype=np.int64)
        self._part_regions[sn, slot] = order // nb
        self._part_index[sn, slot] = order % nb

        if params.nodes == "paper":
            # Border graph: C = 1 pairs inside regions, plus nodes sharing a free cell.
            self.num_nodes = self.num_parts
            ri, j, k = np.nonzero(np.triu(table, 1))
            cu, cv = self._shared_cell_edges()
            u = np.concatenate([self.node_of[ri, j], cu])
            v = np.concatenate([self.node_of[ri, k], cv])
        else:
            u, v = self._build_pieces()
        self._edges = (u, v)
        ones = np.ones(2 * len(u), dtype=np.int8)
        g = sparse.coo_matrix((ones, (np.concatenate([u, v]), np.concatenate([v, u]))),
                              shape=(self.num_nodes, self.num_nodes)).tocsr()
        g.data[:] = 1
        self.border_graph = g
        self.goal = goal
        self._mult_cache: dict[Cell, np.ndarray] = {}
        if goal is not None:
            self.multiplier(goal)

    # ------------------------------------------------------------------------------ pieces (components)
    def _build_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """Split every part's free cells into pieces; return the border graph's edges over pieces.

        A piece is the set of a part's free cells that share their component label in each region
        holding the part (the intersection of the two regions' partitions for a shared part), so
        every piece is connected inside every region it borders. Two pieces are joined when they
        share a component label in a region (connected inside it), or hold the same free cell.
        """
        H, W = self.shape
        N = self.params.region
        lab = self._labels
        part_l, cell_l, l0_l = [], [], []
        for ci, pat in enumerate(self._patterns):
            regs = np.flatnonzero(self._class == ci)
            u, v = pat.order_uv[:, 0], pat.order_uv[:, 1]
            part = self.node_of[regs][:, pat.order_k]                          # (n_regs, P)
            lv = lab[regs[:, None], u, v]
            keep = (self._part_regions[part, 0] == regs[:, None]) & (lv > 0)  # each cell once: slot 0
            flat = (self._r0[regs][:, None] + u) * W + self._c0[regs][:, None] + v
            part_l.append(part[keep])
            cell_l.append(flat[keep])
            l0_l.append(lv[keep])
        part, cell, l0 = (np.concatenate(x).astype(np.int64) for x in (part_l, cell_l, l0_l))
        i1 = self._part_regions[part, 1]
        ii = np.maximum(i1, 0)
        r, c = np.divmod(cell, W)
        l1 = np.where(i1 >= 0, lab[ii, np.clip(r - self._r0[ii], 0, N - 1), np.clip(c - self._c0[ii], 0, N - 1)], 0)
        l1 = l1.astype(np.int64)
        nl = np.int64(self.num_components + 1)
        key = (part * nl + l0) * nl + l1                       # < 2^63 for any map that fits in memory
        o = np.lexsort((cell, key))                            # pieces by (part, labels), cells row-major
        cell, key = cell[o], key[o]
        new = np.ones(len(key), dtype=bool)
        new[1:] = key[1:] != key[:-1]
        starts = np.flatnonzero(new)
        G = len(starts)
        self.num_nodes = G
        self._piece_part = part[o][starts]
        self._piece_lab = np.stack([l0[o][starts], l1[o][starts]], axis=1)   # (G, 2), 0: no 2nd region
        self._piece_cells = cell
        self._piece_ptr = np.append(starts, len(cell))
        self._part_ptr = np.searchsorted(self._piece_part, np.arange(self.num_parts + 1))
        # Label -> pieces holding it (labels are global, so one label is one region's component).
        pl = self._piece_lab.ravel()
        pn = np.repeat(np.arange(G), 2)
        keep = pl > 0
        pl, pn = pl[keep], pn[keep]
        o = np.argsort(pl, kind="stable")
        self._lp_lab, self._lp_piece = pl[o], pn[o]
        eu, ev = [], []
        d = 1
        while d < len(self._lp_lab):
            same = self._lp_lab[d:] == self._lp_lab[:-d]
            if not same.any():
                break
            eu.append(self._lp_piece[:-d][same])
            ev.append(self._lp_piece[d:][same])
            d += 1
        # Only region corner cells lie on two parts.
        r, c = np.divmod(cell, W)
        s = N - 1
        corner = ((r % s == 0) | (r == H - 1)) & ((c % s == 0) | (c == W - 1))
        pc = np.repeat(np.arange(G), np.diff(self._piece_ptr))[corner]
        oc = np.argsort(cell[corner], kind="stable")
        sc, pc = cell[corner][oc], pc[oc]
        dup = sc[1:] == sc[:-1]
        eu.append(pc[:-1][dup])
        ev.append(pc[1:][dup])
        return np.concatenate(eu), np.concatenate(ev)

    def _label_nodes(self, labels: np.ndarray) -> np.ndarray:
        """Pieces (components mode) holding any of the component ``labels``."""
        lo = np.searchsorted(self._lp_lab, labels, side="left")
        hi = np.searchsorted(self._lp_lab, labels, side="right")
        if not len(lo):
            return np.zeros(0, dtype=np.int64)
        return np.unique(np.concatenate([self._lp_piece[a:b] for a, b in zip(lo.tolist(), hi.tolist())]))

    def node_part(self, node: int) -> int:
        """The border part (id as in :attr:`node_of`) a node belongs to (itself under ``paper``)."""
        self._check_node(node)
        return node if self.params.nodes == "paper" else int(self._piece_part[node])

    def part_nodes(self, part: int) -> list[int]:
        """The nodes of border part ``part``: ``[part]`` under ``paper``, its pieces under
        ``components`` (none for a part without free cells)."""
        if not 0 <= part < self.num_parts:
            raise ParameterError(f"border part {part} out of range 0..{self.num_parts - 1}")
        if self.params.nodes == "paper":
            return [part]
        return list(range(int(self._part_ptr[part]), int(self._part_ptr[part + 1])))

    def _check_node(self, node: int) -> None:
        if not 0 <= node < self.num_nodes:
            raise ParameterError(f"border-graph node {node} out of range 0..{self.num_nodes - 1}")

    # ----------------------------------------------------------------------------------- geometry
    def _shared_cell_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Edges between distinct nodes that hold the same free cell (only region corner cells can)."""
        corners = []
        for ci, pat in enumerate(self._patterns):
            regs = np.flatnonzero(self._class == ci)
            h, w = int(self._h[regs[0]]), int(self._w[regs[0]])
            for (u, v) in ((0, 0), (0, w - 1), (h - 1, w - 1), (h - 1, 0)):
                k = int(pat.bmap[u, v])
                rr = self._r0[regs] + u
                cc = self._c0[regs] + v
                corners.append((rr * self.shape[1] + cc) * self.num_nodes + self.node_of[regs, k])
        key = np.sort(np.concatenate(corners))                # by cell, then node
        key = key[np.concatenate([[True], key[1:] != key[:-1]])]
        cell, node = np.divmod(key, self.num_nodes)
        keep = ~self.occ.reshape(-1)[cell]
        cell, node = cell[keep], node[keep]
        same = cell[1:] == cell[:-1]
        return node[:-1][same], node[1:][same]

    def regions_of(self, cell: Cell) -> list[int]:
        """Ids of every region holding ``cell`` (1, 2 or 4 of them)."""
        r, c = int(cell[0]), int(cell[1])
        H, W = self.shape
        if not (0 <= r < H and 0 <= c < W):
            raise ParameterError(f"cell {(r, c)} is outside the {H}x{W} map")
        s = self.params.region - 1
        Rr, Rc = self.grid_shape
        rows = sorted({a for a in (r // s - 1, r // s) if 0 <= a < Rr and a * s <= r < a * s + self.params.region})
        cols = sorted({b for b in (c // s - 1, c // s) if 0 <= b < Rc and b * s <= c < b * s + self.params.region})
        return [a * Rc + b for a in rows for b in cols]

    def region_of(self, cell: Cell) -> int:
        """The region whose own block ``[a(N-1), (a+1)(N-1))`` × ``[b(N-1), (b+1)(N-1))`` holds ``cell``
        (unique; the last region also owns the map's last row/column). See :meth:`regions_of` for all."""
        r, c = int(cell[0]), int(cell[1])
        H, W = self.shape
        if not (0 <= r < H and 0 <= c < W):
            raise ParameterError(f"cell {(r, c)} is outside the {H}x{W} map")
        s = self.params.region - 1
        Rr, Rc = self.grid_shape
        return min(r // s, Rr - 1) * Rc + min(c // s, Rc - 1)

    def owner_map(self) -> np.ndarray:
        """(H, W) int64 map of :meth:`region_of` for every cell (computed at once)."""
        H, W = self.shape
        s = self.params.region - 1
        Rr, Rc = self.grid_shape
        a = np.minimum(np.arange(H) // s, Rr - 1)
        b = np.minimum(np.arange(W) // s, Rc - 1)
        return (a[:, None] * Rc + b[None, :]).astype(np.int64)

    def border_index(self, region: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Border index ``k`` (0..4λ-1) of cell ``(rows, cols)`` on the perimeter of ``region``;
        -1 where the cell is not on that region's perimeter (inside it or outside it). Vectorised,
        arguments broadcast together; ``region`` must hold valid region ids."""
        region, rows, cols = np.broadcast_arrays(np.asarray(region, dtype=np.int64),
                                                 np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64))
        u = rows - self._r0[region]
        v = cols - self._c0[region]
        inside = (u >= 0) & (u < self._h[region]) & (v >= 0) & (v < self._w[region])
        k = self._bmaps[self._class[region], np.where(inside, u, 0), np.where(inside, v, 0)]
        return np.where(inside, k, -1).astype(np.int64)

    def _region(self, i: int) -> Region:
        pat = self._patterns[self._class[i]]
        r0, c0 = int(self._r0[i]), int(self._c0[i])
        nb = 4 * self.params.parts
        borders = []
        for k in range(nb):
            uv = pat.order_uv[pat.order_k == k]
            borders.append(BorderPart(k, int(self.node_of[i, k]), uv + np.array([r0, c0])))
        return Region(i, (r0, r0 + int(self._h[i])), (c0, c0 + int(self._w[i])),
                      "B" if self._cfg_b[i] else "A", borders)

    @cached_property
    def regions(self) -> _RegionList:
        """All regions (built lazily on access)."""
        return _RegionList(self)

    @cached_property
    def connectivity(self) -> list[np.ndarray]:
        """C(i, ·, ·) for every region i, as (4λ, 4λ) uint8 views of :attr:`table`."""
        return list(self.table)

    def node_cells(self, node: int) -> np.ndarray:
        """Cells (K, 2) of border-graph node ``node``, sorted by (row, col): the whole part under
        ``paper`` (empty for an empty part), the piece's free cells under ``components``."""
        self._check_node(node)
        if self.params.nodes == "components":
            flat = self._piece_cells[self._piece_ptr[node]:self._piece_ptr[node + 1]]
            return np.stack(np.divmod(flat, self.shape[1]), axis=1)
        return self.part_cells(node)

    def part_cells(self, part: int) -> np.ndarray:
        """Cells (K, 2) of border part ``part`` (free or not), sorted by (row, col)."""
        if not 0 <= part < self.num_parts:
            raise ParameterError(f"border part {part} out of range 0..{self.num_parts - 1}")
        i, k = int(self._part_regions[part, 0]), int(self._part_index[part, 0])
        if i < 0:
            return np.zeros((0, 2), dtype=np.int64)
        bmap = self._bmaps[self._class[i]]
        uv = np.argwhere(bmap == k)
        return uv + np.array([self._r0[i], self._c0[i]])

    def node_regions(self, node: int) -> list[tuple[int, int]]:
        """(region id, border index) pairs of ``node``'s part (one or two)."""
        p = self.node_part(node)
        return [(int(self._part_regions[p, s]), int(self._part_index[p, s]))
                for s in range(2) if self._part_regions[p, s] >= 0]

    # ------------------------------------------------------------------------- cell-level queries
    def _cell_entries(self, cell: Cell) -> list[tuple[int, int]]:
        """(region, component label) of a free cell in every region holding it."""
        out = []
        for i in self.regions_of(cell):
            lab = int(self._labels[i, cell[0] - self._r0[i], cell[1] - self._c0[i]])
            if lab:
                out.append((i, lab))
        return out

    def _touching(self, entries: list[tuple[int, int]]) -> np.ndarray:
        """Nodes a cell's components (``(region, label)`` pairs) touch: parts under ``paper``,
        pieces under ``components``."""
        if self.params.nodes == "components":
            return self._label_nodes(np.array([lab for _, lab in entries], dtype=np.int64))
        nb_idx = np.arange(4 * self.params.parts)
        return np.unique(np.concatenate([self.node_of[i, nb_idx[self._touch[lab]]] for i, lab in entries]))

    def route(self, start: Cell, goal: Cell) -> list[int] | None:
        """Border-graph node ids from ``start`` to ``goal`` through C = 1 edges (fewest nodes), or None.

        The endpoints are the start's and the goal's components inside their regions: the route
        begins at a node the start's component touches and ends at one the goal's touches (under
        ``components`` a node is a piece: touched when it lies in the component). An empty
        list means start and goal share a component inside one region. None when either cell is an
        obstacle or no route exists.
        """
        se, ge = self._cell_entries(start), self._cell_entries(goal)
        if not se or not ge:
            return None
        if set(se) & set(ge):
            return []
        src, dst = self._touching(se), self._touching(ge)
        if not len(src) or not len(dst):
            return None
        n = self.num_nodes
        S, T = n, n + 1
        u, v = self._edges
        uu = np.concatenate([u, np.full(len(src), S), dst])
        vv = np.concatenate([v, src, np.full(len(dst), T)])
        g = sparse.coo_matrix((np.ones(len(uu), dtype=np.int8), (uu, vv)), shape=(n + 2, n + 2)).tocsr()
        _, pred = csgraph.breadth_first_order(g, S, directed=False, return_predecessors=True)
        if pred[T] < 0:
            return None
        path = []
        x = int(pred[T])
        while x != S:
            path.append(x)
            x = int(pred[x])
        return path[::-1]

    def _exit_cells(self, goal: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per tile cell, the tile position (row, col arrays) of the perimeter cell where the segment
        toward ``goal`` leaves the region, plus the goal's regions and its component labels there."""
        gr, gc = int(goal[0]), int(goal[1])
        H, W = self.shape
        if not (0 <= gr < H and 0 <= gc < W):
            raise ParameterError(f"goal {(gr, gc)} is outside the {H}x{W} map")
        K, N, _ = self._labels.shape
        # Exact integer geometry in doubled tile-local coordinates: the cell centre is P = 2u + 1,
        # the goal's centre G, the region edges 0 and 2h. The segment P + t(G - P) leaves through
        # the row edge when that edge's t is the smaller (ties: the row edge; the exit is then the
        # corner cell either way), and the other coordinate of the exit point is a rational whose
        # floor is taken with integer floor division, so no rounding can move the exit cell.
        it = np.int32 if max(H, W) < (1 << 13) else np.int64
        h = self._h.astype(it)[:, None, None]
        w = self._w.astype(it)[:, None, None]
        pu = (2 * np.arange(N, dtype=it) + 1)[None, :, None]
        pv = (2 * np.arange(N, dtype=it) + 1)[None, None, :]
        du = (2 * (gr - self._r0.astype(it)) + 1)[:, None, None] - pu          # (K, N, 1)
        dv = (2 * (gc - self._c0.astype(it)) + 1)[:, None, None] - pv          # (K, 1, N)
        nu = np.where(du > 0, 2 * h, 0) - pu                                    # to the row edge
        nv = np.where(dv > 0, 2 * w, 0) - pv
        via_row = (du != 0) & ((dv == 0) | (np.abs(nu) * np.abs(dv) <= np.abs(nv) * np.abs(du)))
        du_s = np.where(du == 0, 1, du)
        dv_s = np.where(dv == 0, 1, dv)
        # Row edge: row = h-1 or 0, col = floor((pv·du + nu·dv) / (2·du)); column edge likewise.
        row_exit_col = np.minimum(np.maximum((pv * du_s + nu * dv) // (2 * du_s), 0), w - 1)
        col_exit_row = np.minimum(np.maximum((pu * dv_s + nv * du) // (2 * dv_s), 0), h - 1)
        er = np.where(via_row, np.where(du > 0, h - 1, 0), col_exit_row)
        ec = np.where(via_row, row_exit_col, np.where(dv > 0, w - 1, 0))
        er = np.minimum(np.maximum(er, 0), N - 1)
        ec = np.minimum(np.maximum(ec, 0), N - 1)
        goal_tiles = np.array([i for i in self.regions_of((gr, gc))], dtype=np.int64)
        goal_lab = np.array([int(self._labels[i, gr - self._r0[i], gc - self._c0[i]]) for i in goal_tiles], dtype=np.int64)
        return er, ec, goal_tiles, goal_lab

    def _exit_parts(self, goal: Cell) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per tile cell, the border index where the segment toward ``goal`` leaves the region (-1 in
        the goal's regions), plus the goal's regions and its component labels there."""
        er, ec, goal_tiles, goal_lab = self._exit_cells(goal)
        exit_k = self._bmaps[self._class[:, None, None], er, ec].astype(np.int64)
        exit_k[goal_tiles] = -1
        return exit_k, goal_tiles, goal_lab

    @cached_property
    def _nearest_free(self) -> np.ndarray:
        """(2, K, N, N) labels of the free cell(s) of a perimeter cell's part nearest to it along the
        part (the cell itself when free; both neighbours on a tie, else the same one twice; 0 when
        the part has no free cell). The ``components`` multiplier's exit piece."""
        lab = self._labels
        out = np.zeros((2,) + lab.shape, dtype=lab.dtype)
        for ci, pat in enumerate(self._patterns):
            regs = np.flatnonzero(self._class == ci)
            u, v = pat.order_uv[:, 0], pat.order_uv[:, 1]
            P = len(u)
            if not P:
                continue
            q = np.arange(P)
            begin = np.ones(P, dtype=bool)
            begin[1:] = pat.order_k[1:] != pat.order_k[:-1]
            finish = np.ones(P, dtype=bool)
            finish[:-1] = begin[1:]
            first = np.maximum.accumulate(np.where(begin, q, 0))
            last = np.minimum.accumulate(np.where(finish, q, P)[::-1])[::-1]
            lv = lab[regs[:, None], u, v]
            free = lv > 0
            li = np.maximum.accumulate(np.where(free, q, -1), axis=1)
            ri = np.minimum.accumulate(np.where(free, q, P)[:, ::-1], axis=1)[:, ::-1]
            okl, okr = li >= first, ri <= last
            dl, dr = q - li, ri - q
            lval = np.take_along_axis(lv, np.maximum(li, 0), axis=1)
            rval = np.take_along_axis(lv, np.minimum(ri, P - 1), axis=1)
            zero = np.zeros_like(lv)
            n1 = np.where(okl & (~okr | (dl <= dr)), lval, np.where(okr, rval, zero))
            n2 = np.where(okr & (~okl | (dr <= dl)), rval, np.where(okl, lval, zero))
            out[0, regs[:, None], u, v] = n1
            out[1, regs[:, None], u, v] = n2
        return out

    def multiplier(self, goal: Cell | None = None) -> np.ndarray:
        """The H×W uint8 region-segmentation multiplier toward ``goal`` (Markov reading, module doc)."""
        if goal is None:
            goal = self.goal
        if goal is None:
            raise ParameterError("multiplier needs a goal cell")
        goal = (int(goal[0]), int(goal[1]))
        if goal in self._mult_cache:
            return self._mult_cache[goal]
        lab = self._labels
        K, N, _ = lab.shape
        if self.params.nodes == "components":
            er, ec, goal_tiles, goal_lab = self._exit_cells(goal)
            idx = (np.arange(K, dtype=er.dtype)[:, None, None] * N + er) * N + ec
            near = self._nearest_free.reshape(2, -1)
            m = lab == np.take(near[0], idx)
            m |= lab == np.take(near[1], idx)
        else:
            exit_k, goal_tiles, goal_lab = self._exit_parts(goal)
            m = self._touch[lab, np.maximum(exit_k, 0)]
        for i, gl in zip(goal_tiles.tolist(), goal_lab.tolist()):
            m[i] = (lab[i] == gl) & (gl > 0)
        m &= lab > 0
        out = self._scatter_max(m.astype(np.uint8))
        out.flags.writeable = False
        self._mult_cache[goal] = out
        return out

    def entry_multiplier(self, goal: Cell | None = None) -> EntryMultiplier:
        """The ``entry`` reading's lookup toward ``goal`` (see :class:`EntryMultiplier`)."""
        if goal is None:
            goal = self.goal
        if goal is None:
            raise ParameterError("entry_multiplier needs a goal cell")
        if self.params.nodes != "paper":
            raise ParameterError("the entry reading is defined on Algorithm 1's parts: it needs nodes='paper'")
        return EntryMultiplier(self, (int(goal[0]), int(goal[1])))

    def _scatter_max(self, m: np.ndarray) -> np.ndarray:
        """Fold per-tile values (K, N, N) into the H×W map, taking the max where regions overlap."""
        Rr, Rc = self.grid_shape
        K, N, _ = m.shape
        s = N - 1
        t = m.reshape(Rr, Rc, N, N)
        P = np.zeros((Rr * s + 1, Rc * s + 1), dtype=m.dtype)
        P[:Rr * s, :Rc * s] = t[:, :, :s, :s].transpose(0, 2, 1, 3).reshape(Rr * s, Rc * s)
        col = P[:Rr * s, s::s].reshape(Rr, s, Rc)
        np.maximum(col, t[:, :, :s, s].transpose(0, 2, 1), out=col)
        row = P[s::s, :Rc * s].reshape(Rr, Rc, s)
        np.maximum(row, t[:, :, s, :s], out=row)
        cor = P[s::s, s::s]
        np.maximum(cor, t[:, :, s, s], out=cor)
        H, W = self.shape
        return np.ascontiguousarray(P[:H, :W])

    def to_json(self, start: Cell | None = None, goal: Cell | None = None) -> dict:
        """The ``worlds segment --json`` object (regions, connectivity, multiplier, route)."""
        goal = goal if goal is not None else self.goal
        pieces = self.params.nodes == "components"
        regions = []
        for reg in self.regions:
            borders = []
            for bp in reg.borders:
                if pieces:
                    borders.append({"index": bp.index, "part": bp.node, "cells": bp.cells.tolist(),
                                    "pieces": [{"node": n, "cells": self.node_cells(n).tolist()}
                                               for n in self.part_nodes(bp.node)]})
                else:
                    borders.append({"index": bp.index, "node": bp.node, "cells": bp.cells.tolist()})
            regions.append({"id": reg.id, "rows": list(reg.rows), "cols": list(reg.cols), "config": reg.config,
                            "borders": borders})
        return {
            "region": self.params.region,
            "parts": self.params.parts,
            "nodes": self.params.nodes,
            "num_nodes": self.num_nodes,
            "regions": regions,
            "connectivity": self.table.tolist(),
            "multiplier": self.multiplier(goal).tolist() if goal is not None else None,
            "route": self.route(start, goal) if (start is not None and goal is not None) else None,
        }


def segment(occ: np.ndarray, params: SegmentationParams = SegmentationParams(), goal: Cell | None = None) -> Segmentation:
    """Segment ``occ`` (True = obstacle) into regions and compute every connectivity table.

    With ``goal`` the Markov multiplier toward it is computed (and cached) too.
    """
    return Segmentation(occ, params, goal)
