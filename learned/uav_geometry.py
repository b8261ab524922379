"""Exact range sensors for the continuous world: M positions × R rays in one numba call.

Ray ``k`` of ``R`` points at ``ϑ_k = 2π k / R`` in the world frame (10°·k for the paper's 36),
measured from +x (east, increasing column) toward +y (increasing row, *south* on the map). A
reading is the distance from the disc centre to the first obstacle point or map edge along the
ray, capped at the sensor range.

* Cell worlds: an Amanatides–Woo traversal of the occupancy grid (Amanatides & Woo 1987). Every
  cell the ray passes through is visited in order; the first obstacle cell (or the first step off
  the map) ends the ray at the parameter where it entered that cell. Each crossing parameter is
  recomputed from the origin (no accumulated increments), and a ray through a cell corner visits
  both side cells at the same parameter, so a ray that only grazes an obstacle's corner reads the
  corner's distance: nothing is sampled, nothing is missed.
* Polygon worlds (the London block): every polygon edge (exterior and holes) is put into the
  bucket of each cell whose closed square (grown by 1e-9 cell) it meets, so the cell holding any
  point of the edge has it in its bucket. The ray walks
  the cells as above and intersects the edges of each visited cell's bucket; the nearest hit is
  accepted as soon as it lies no further than the point where the ray leaves the current cell,
  since every hit up to there lies in a cell already visited. A position inside a building reads
  the distance to its wall (the env's positions are always free; :meth:`RayCaster.cast` can zero
  such readings with ``inside_check``).

Each reading also names the obstacle *cell* hit (for the observed map of
:mod:`learned.observed_map`): the obstacle cell on cell worlds, on polygon worlds the cell just
beyond the hit point; ``-1`` for the map edge or no hit within range.
"""
from __future__ import annotations

import math

import numpy as np
import shapely
from numba import njit

from worldgen.continuous import ContinuousWorld
from worldgen.errors import ParameterError

__all__ = ["RayCaster", "ray_angles", "segment_clear_edges"]


def ray_angles(rays: int) -> np.ndarray:
    """Ray headings ``2π k / rays`` (radians, world frame: from +x toward +y = south)."""
    return 2.0 * np.pi * np.arange(int(rays)) / int(rays)


OUTSIDE = 2  # value of the one-cell frame of the padded cell codes (0 free, 1 obstacle)


@njit(cache=True, inline="always")
def _crossing(o: float, inv: float, i: int, b: int) -> float:
    """Ray parameter where coordinate ``o + t d`` leaves cell index ``i`` (``inv = 1/d``, ``b`` = 1
    when d > 0: the cell's far side is ``i + 1``; 0 when d < 0: its near side ``i``)."""
    return (i + b - o) * inv


@njit(cache=True, inline="always")
def _inverse(d: float) -> float:
    return 1.0 / d if d != 0.0 else 0.0


@njit(cache=True, inline="always")
def _first_crossing(o: float, inv: float, i: int, b: int) -> float:
    """:func:`_crossing` of the start cell; inf when the ray does not move along this axis."""
    return _crossing(o, inv, i, b) if inv != 0.0 else math.inf


@njit(cache=True, inline="always")
def _cast_cells(code, ox, oy, dx, dy, ix, iy, sx, sy, bx, by, cap):
    """Amanatides–Woo on the padded cell codes (cell units): (distance, hit row, hit col); -1s for
    edge/no hit. ``ix, iy`` inverse direction, ``sx, sy`` cell steps, ``bx, by`` side offsets."""
    j = int(math.floor(ox))
    i = int(math.floor(oy))
    if i < 0 or i >= code.shape[0] - 2 or j < 0 or j >= code.shape[1] - 2:
        return 0.0, -1, -1
    if code[i + 1, j + 1] != 0:
        return 0.0, i, j
    tx = _first_crossing(ox, ix, j, bx)
    ty = _first_crossing(oy, iy, i, by)
    while True:
        if tx <= ty:
            t = tx
            j += sx
            tx = _crossing(ox, ix, j, bx)
        else:
            t = ty
            i += sy
            ty = _crossing(oy, iy, i, by)
        if t >= cap:
            return cap, -1, -1
        c = code[i + 1, j + 1]
        if c != 0:
            if c == OUTSIDE:
                return t, -1, -1
            return t, i, j


@njit(cache=True, inline="always")
def _ray_segment(ox, oy, dx, dy, ax, ay, bx, by) -> float:
    """Parameter t >= 0 where the ray o + t d meets segment a-b (inf when it does not)."""
    ex = bx - ax
    ey = by - ay
    den = dx * ey - dy * ex
    wx = ax - ox
    wy = ay - oy
    if den == 0.0:
        # parallel: a hit only when collinear; the nearer endpoint ahead of the origin
        if wx * dy - wy * dx != 0.0:
            return math.inf
        ta = wx * dx + wy * dy
        tb = (bx - ox) * dx + (by - oy) * dy
        if ta < 0.0 and tb < 0.0:
            return math.inf
        if ta < 0.0 or tb < 0.0:
            return 0.0
        return min(ta, tb)
    tn = wx * ey - wy * ex
    un = wx * dy - wy * dx
    if den < 0.0:
        den, tn, un = -den, -tn, -un
    if tn < 0.0 or un < 0.0 or un > den:
        return math.inf
    return tn / den


@njit(cache=True, inline="always")
def _cast_edges(code, start, bedges, ox, oy, dx, dy, ix, iy, sx, sy, bx, by, cap):
    """Bucketed polygon-edge ray cast (cell units): (distance, hit row, hit col); ``code`` the
    padded cell codes (0: empty bucket, 1: edges in the bucket, :data:`OUTSIDE`; the one look-up per
    step skips the bucket bounds of the empty cells), other arguments as :func:`_cast_cells`."""
    H = code.shape[0] - 2
    W = code.shape[1] - 2
    j = int(math.floor(ox))
    i = int(math.floor(oy))
    if i < 0 or i >= H or j < 0 or j >= W:
        return 0.0, -1, -1
    tx = _first_crossing(ox, ix, j, bx)
    ty = _first_crossing(oy, iy, i, by)
    best = math.inf
    cd = code[i + 1, j + 1]
    while True:
        if cd != 0:
            c = i * W + j
            for q in range(start[c], start[c + 1]):
                t = _ray_segment(ox, oy, dx, dy, bedges[q, 0], bedges[q, 1], bedges[q, 2], bedges[q, 3])
                if t < best:
                    best = t
        t_exit = min(tx, ty)
        if best <= t_exit:
            if best >= cap:
                return cap, -1, -1
            hx = ox + (best + 1e-9) * dx
            hy = oy + (best + 1e-9) * dy
            return best, min(max(int(math.floor(hy)), 0), H - 1), min(max(int(math.floor(hx)), 0), W - 1)
        if t_exit >= cap:
            return cap, -1, -1
        if tx <= ty:
            j += sx
            tx = _crossing(ox, ix, j, bx)
        else:
            i += sy
            ty = _crossing(oy, iy, i, by)
        cd = code[i + 1, j + 1]
        if cd == OUTSIDE:
            return t_exit, -1, -1


@njit(cache=True)
def _cast_batch(mode, code, start, bedges, pos, which, s, cos_, sin_, cap, dist, hits):
    """All rays of the positions ``pos`` (M, 2) metres where ``which``; fills ``dist`` (M, R) metres
    and ``hits`` (M, R, 2) (row, col), leaving the rows of the other positions untouched.

    Ray-outer: each ray's direction constants are derived once per call, not once per position.
    """
    M = pos.shape[0]
    xs = np.empty(M)
    ys = np.empty(M)
    for m in range(M):
        xs[m] = pos[m, 0] / s
        ys[m] = pos[m, 1] / s
    for k in range(cos_.shape[0]):
        dx = cos_[k]
        dy = sin_[k]
        ix = _inverse(dx)
        iy = _inverse(dy)
        sx = 1 if dx > 0 else -1
        sy = 1 if dy > 0 else -1
        bx = 1 if ix > 0.0 else 0
        by = 1 if iy > 0.0 else 0
        for m in range(M):
            if not which[m]:
                continue
            if mode == 0:
                d, r, c = _cast_cells(code, xs[m], ys[m], dx, dy, ix, iy, sx, sy, bx, by, cap)
            else:
                d, r, c = _cast_edges(code, start, bedges, xs[m], ys[m], dx, dy, ix, iy, sx, sy, bx, by, cap)
            dist[m, k] = d * s
            hits[m, k, 0] = r
            hits[m, k, 1] = c


@njit(cache=True, inline="always")
def _point_segment_d2(px, py, ax, ay, bx, by) -> float:
    ex = bx - ax
    ey = by - ay
    L = ex * ex + ey * ey
    t = 0.0 if L == 0.0 else min(max(((px - ax) * ex + (py - ay) * ey) / L, 0.0), 1.0)
    dx = ax + t * ex - px
    dy = ay + t * ey - py
    return dx * dx + dy * dy


@njit(cache=True, inline="always")
def _orient(ax, ay, bx, by, cx, cy) -> float:
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True, inline="always")
def _segment_segment_d2(ax, ay, bx, by, cx, cy, dx, dy) -> float:
    """Squared distance between segments a-b and c-d (0 when they cross or touch)."""
    o1 = _orient(ax, ay, bx, by, cx, cy)
    o2 = _orient(ax, ay, bx, by, dx, dy)
    o3 = _orient(cx, cy, dx, dy, ax, ay)
    o4 = _orient(cx, cy, dx, dy, bx, by)
    if ((o1 > 0 and o2 < 0) or (o1 < 0 and o2 > 0)) and ((o3 > 0 and o4 < 0) or (o3 < 0 and o4 > 0)):
        return 0.0
    return min(min(_point_segment_d2(ax, ay, cx, cy, dx, dy), _point_segment_d2(bx, by, cx, cy, dx, dy)),
               min(_point_segment_d2(cx, cy, ax, ay, bx, by), _point_segment_d2(dx, dy, ax, ay, bx, by)))


@njit(cache=True, inline="always")
def segment_clear_edges(start, bedges, H, W, ax, ay, bx, by, r) -> bool:
    """Exact test (cell units) that the disc of radius ``r > 0`` moving along a-b stays at least
    ``r`` from every bucketed polygon edge and inside the map frame.

    A free start point (outside every polygon) whose segment never comes within ``r`` of an edge
    cannot enter a polygon, so the edges decide. Every edge point within ``r`` of the segment lies
    in a cell of the segment's bounding box grown by ``r``, whose buckets are scanned.
    """
    if min(ax, bx) < r or min(ay, by) < r or max(ax, bx) > W - r or max(ay, by) > H - r:
        return False
    r2 = r * r
    c0 = max(int(math.floor(min(ax, bx) - r)), 0)
    c1 = min(int(math.floor(max(ax, bx) + r)), W - 1)
    r0 = max(int(math.floor(min(ay, by) - r)), 0)
    r1 = min(int(math.floor(max(ay, by) + r)), H - 1)
    for i in range(r0, r1 + 1):
        for j in range(c0, c1 + 1):
            c = i * W + j
            for q in range(start[c], start[c + 1]):
                if _segment_segment_d2(ax, ay, bx, by, bedges[q, 0], bedges[q, 1], bedges[q, 2], bedges[q, 3]) < r2:
                    return False
    return True


def _edge_buckets(cw: ContinuousWorld) -> tuple[np.ndarray, np.ndarray]:
    """Polygon edges in cell units bucketed by cell as CSR: ``start`` (H·W+1,) and ``bedges``
    (nnz, 4), the edges of cell ``c`` being ``bedges[start[c]:start[c + 1]]`` (an edge is copied
    into every bucket it meets, so a ray reads its buckets' edges contiguously).

    Candidates are the cells of each edge's bounding box; shapely keeps those the edge meets
    (about half of them on the London block, whose edges run at every angle).
    """
    s = cw.cell_size
    H, W = cw.world.shape
    segs = []
    for poly in cw.polygons:
        for ring in [poly.exterior, *poly.interiors]:
            p = np.asarray(ring.coords)[:, :2] / s
            segs.append(np.column_stack([p[:-1], p[1:]]))
    edges = np.ascontiguousarray(np.concatenate(segs) if segs else np.zeros((0, 4)))
    eps = 1e-9
    c0 = np.clip(np.floor(np.minimum(edges[:, 0], edges[:, 2]) - eps), 0, W - 1).astype(np.int64)
    c1 = np.clip(np.floor(np.maximum(edges[:, 0], edges[:, 2]) + eps), 0, W - 1).astype(np.int64)
    r0 = np.clip(np.floor(np.minimum(edges[:, 1], edges[:, 3]) - eps), 0, H - 1).astype(np.int64)
    r1 = np.clip(np.floor(np.maximum(edges[:, 1], edges[:, 3]) + eps), 0, H - 1).astype(np.int64)
    cells, owner = [], []
    for e, (a, b, c, d) in enumerate(zip(r0.tolist(), r1.tolist(), c0.tolist(), c1.tolist())):
        rr, cc = np.mgrid[a:b + 1, c:d + 1]
        cells.append((rr * W + cc).ravel())
        owner.append(np.full(rr.size, e, dtype=np.int64))
    flat = np.concatenate(cells) if cells else np.zeros(0, np.int64)
    own = np.concatenate(owner) if owner else np.zeros(0, np.int64)
    # keep the bounding-box cells whose closed square (grown by eps) the edge really meets
    rr, cc = np.divmod(flat, W)
    squares = shapely.box(cc - eps, rr - eps, cc + 1 + eps, rr + 1 + eps)
    lines = shapely.linestrings(edges[own].reshape(-1, 2, 2))
    keep = shapely.intersects(squares, lines)
    flat, own = flat[keep], own[keep]
    order = np.argsort(flat, kind="stable")
    start = np.zeros(H * W + 1, dtype=np.int64)
    np.add.at(start, flat + 1, 1)
    return np.cumsum(start).astype(np.int32), np.ascontiguousarray(edges[own[order]])  # int32: half the cache


class RayCaster:
    """Range sensors of one continuous world: ``rays`` rays capped at ``sensor_range`` metres."""

    def __init__(self, cw: ContinuousWorld, rays: int = 36, sensor_range: float = 6.0) -> None:
        if int(rays) < 1:
            raise ParameterError(f"number of rays must be at least 1, got {rays!r}")
        if not (np.isfinite(sensor_range) and sensor_range > 0):
            raise ParameterError(f"sensor range must be a positive number of metres, got {sensor_range!r}")
        self.cw = cw
        self.rays = int(rays)
        self.sensor_range = float(sensor_range)
        self.angles = ray_angles(self.rays)
        self._cos = np.ascontiguousarray(np.cos(self.angles))
        self._sin = np.ascontiguousarray(np.sin(self.angles))
        H, W = cw.world.shape
        self.shape = (H, W)
        # cell codes with a one-cell frame, so a step is one look-up: OUTSIDE, and inside 1 for an
        # obstacle cell (cell worlds) or a cell whose edge bucket is not empty (polygon worlds), else 0
        self._code = np.full((H + 2, W + 2), OUTSIDE, dtype=np.int8)
        if cw.from_cells:
            self._mode = 0
            self._code[1:-1, 1:-1] = cw.world.occ
            self._start = np.zeros(H * W + 1, dtype=np.int32)
            self._bedges = np.zeros((0, 4))
        else:
            self._mode = 1
            self._start, self._bedges = _edge_buckets(cw)
            self._code[1:-1, 1:-1] = (np.diff(self._start) > 0).reshape(H, W)
        self.cast(np.array([[cw.width / 2, cw.height / 2]]))  # compile / load the kernel now

    def cast(self, xy: np.ndarray, inside_check: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Readings (M, R) in metres and the hit cells (M, R, 2) ``(row, col)``, -1 for none.

        ``xy`` (M, 2) metres. ``inside_check`` zeroes the readings of positions inside an obstacle
        (exact test; only polygon worlds need it, cell worlds read 0 there anyway).
        """
        p = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        M = len(p)
        dist = np.empty((M, self.rays))
        hits = np.empty((M, self.rays, 2), dtype=np.int64)
        self.cast_into(p, np.ones(M, dtype=np.bool_), dist, hits)
        if inside_check and self._mode == 1 and self.cw.polygons:
            inside = self.cw.clearance_exact(p) <= 0.0
            dist[inside] = 0.0
        return dist, hits

    def cast_into(self, xy: np.ndarray, which: np.ndarray, dist: np.ndarray, hits: np.ndarray) -> None:
        """:meth:`cast` in place for the positions where ``which`` (M,) is True: their rows of
        ``dist`` (M, R) float64 and ``hits`` (M, R, 2) int64 are overwritten, the others kept
        (the batched step's buffers: no allocation per step). ``xy`` (M, 2) float64 metres."""
        _cast_batch(self._mode, self._code, self._start, self._bedges, xy, which, self.cw.cell_size,
                    self._cos, self._sin, self.sensor_range / self.cw.cell_size, dist, hits)
