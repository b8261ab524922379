"""The continuous world: obstacle geometry, the UAV as a disc, and collision queries three ways.

Geometry. The obstacles are the occupied cells merged into axis-aligned rectangles
(:func:`merge_rectangles`), or, for a world that has them, building footprint polygons (shapely,
metres, continuous frame; passed as ``polygons=`` or stored in ``world.metadata["obstacle_polygons"]``
as a list of rings ``[[x, y], ...]`` or ``{"exterior": ring, "holes": [ring, ...]}``). The map frame
is a wall too: the disc must stay inside ``[0, W] x [0, H]``. The UAV is a disc of radius ``radius``
metres (default a quarter cell). A disc centre ``p`` is *free* when its clearance (Euclidean
distance to the nearest obstacle point or to the frame) is at least the radius: touching is allowed.

Queries, which agree with one another:

- exact (shapely): distance from points or segments to an STRtree of the obstacles. The reference.
- raster (the fast path, used in OMPL's Python callbacks): obstacles rasterised at ``k`` pixels per
  cell, OpenCV's precise L2 distance transform gives, per pixel, certified lower and upper bounds
  of the clearance of every point in the pixel (``L = d*h - h*sqrt(2)``, ``U = d*h - h/2 + h/sqrt(2)``
  for cell worlds, with ``d`` the pixel-centre distance in pixels and ``h`` the pixel size; the
  polygon raster is dilated by one pixel so it covers the footprints, and ``U`` gets a wider
  margin). A point is decided by two array lookups; the thin band where the bounds straddle the
  radius falls back to the exact test, so the raster answer equals the exact answer everywhere.
  Segments are decided by sphere tracing on ``L`` (a disc whose centre has clearance ``c >= r``
  may move ``c - r`` in any direction), compiled with numba; a segment that grazes the band is
  checked exactly. Nothing can step over an obstacle corner: there is no fixed sampling step.
- FCL (python-fcl): a DynamicAABBTree broad-phase manager over box (or convex prism) objects,
  the disc as a sphere for points and as a capsule for segments.

:func:`validate_trajectory` is the shared validator: every planner's output goes through it
(exact segment checks for the disc) before it may be reported ``reached``.

Grid paths and the disc: a legal move between free cell centres (straight, or diagonal with both
orthogonal cells free) keeps clearance >= half a cell along its whole length (the segment stays in
the union of the two cells, or of the 2x2 block for a diagonal, and its distance to that union's
boundary is at least s/2). So every legal A* path is collision free for a disc of radius <= s/2
(:data:`GRID_PATH_MAX_RADIUS_CELLS`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import cv2
import numpy as np
import shapely
from numba import njit
from shapely.geometry import Polygon, box

from .errors import ParameterError, WorldError
from .planning import Outcome, PlanResult, trajectory_length
from .world import World

__all__ = [
    "ContinuousWorld", "FclChecker", "TrajectoryCheck", "merge_rectangles", "validate_trajectory",
    "GRID_PATH_MAX_RADIUS_CELLS", "DEFAULT_RADIUS_CELLS",
]

#: Default disc radius in cells.
DEFAULT_RADIUS_CELLS = 0.25
#: Largest disc radius (in cells) for which every legal grid path between cell centres is free.
GRID_PATH_MAX_RADIUS_CELLS = 0.5
_SAFE, _COLLIDE, _UNSURE = 1, 0, 2
_MAX_PIXELS = 4_000_000


def merge_rectangles(occ: np.ndarray) -> np.ndarray:
    """Cover the obstacle cells with disjoint axis-aligned rectangles ``[r0, c0, r1, c1)`` (N×4 int).

    Horizontal runs of each row are found with one vectorised diff; a run extends the rectangle
    directly above it when that rectangle spans the same columns. Exact cover, no overlaps.
    """
    occ = np.asarray(occ, dtype=bool)
    h, w = occ.shape
    d = np.diff(np.pad(occ, ((0, 0), (1, 1))).astype(np.int8), axis=1)
    sr, sc = np.nonzero(d == 1)
    _, ec = np.nonzero(d == -1)
    rects: list[list[int]] = []
    open_: dict[tuple[int, int], int] = {}
    for r, c0, c1 in zip(sr.tolist(), sc.tolist(), ec.tolist()):
        key = (c0, c1)
        i = open_.get(key)
        if i is not None and rects[i][2] == r:
            rects[i][2] = r + 1
        else:
            open_[key] = len(rects)
            rects.append([r, c0, r + 1, c1])
    return np.asarray(rects, dtype=np.int64).reshape(-1, 4)


def _ring(obj: Any) -> np.ndarray:
    a = np.asarray(obj, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3 or not np.isfinite(a).all():
        raise WorldError(f"obstacle polygon ring must be at least 3 finite [x, y] points, got shape {a.shape}")
    return a


def _polygons_from_metadata(entries: Iterable[Any]) -> list[Polygon]:
    out: list[Polygon] = []
    for e in entries:
        if isinstance(e, dict):
            poly = Polygon(_ring(e["exterior"]), [_ring(hh) for hh in e.get("holes", [])])
        else:
            poly = Polygon(_ring(e))
        out.append(poly)
    return out


def _as_polygons(geoms: Iterable[Any]) -> list[Polygon]:
    out: list[Polygon] = []
    for g in geoms:
        g = shapely.make_valid(g) if not g.is_valid else g
        if g.is_empty:
            continue
        if g.geom_type == "Polygon":
            out.append(g)
        elif g.geom_type in ("MultiPolygon", "GeometryCollection"):
            out.extend(p for p in getattr(g, "geoms", []) if p.geom_type == "Polygon" and not p.is_empty)
        else:
            raise WorldError(f"obstacle geometry must be polygons, got a {g.geom_type}")
    return out


@njit(cache=True)
def _cell_clearance(occ: np.ndarray, s: float, cap: float, x: float, y: float) -> float:
    """Exact distance from (x, y) to the obstacle cells of ``occ`` (cell size ``s``), capped at ``cap``."""
    best = cap
    r0 = max(int(math.floor((y - cap) / s)), 0)
    r1 = min(int(math.floor((y + cap) / s)), occ.shape[0] - 1)
    c0 = max(int(math.floor((x - cap) / s)), 0)
    c1 = min(int(math.floor((x + cap) / s)), occ.shape[1] - 1)
    for i in range(r0, r1 + 1):
        for j in range(c0, c1 + 1):
            if occ[i, j]:
                dx = max(j * s - x, 0.0, x - (j + 1) * s)
                dy = max(i * s - y, 0.0, y - (i + 1) * s)
                d = math.sqrt(dx * dx + dy * dy)
                if d < best:
                    best = d
    return best


@njit(cache=True)
def _lookup(lo: np.ndarray, hi: np.ndarray, occ: np.ndarray, s: float, h: float, wm: float, hm: float,
            r: float, x: float, y: float) -> int:
    """Class of the disc centre (x, y): 1 free, 0 collision, 2 undecided (polygon worlds only)."""
    b = min(x, wm - x, y, hm - y)
    if b < r:
        return 0
    iy = min(int(y / h), lo.shape[0] - 1)
    ix = min(int(x / h), lo.shape[1] - 1)
    if lo[iy, ix] >= r:
        return 1
    if hi[iy, ix] < r:
        return 0
    if occ.shape[0] == 0:
        return 2
    return 1 if _cell_clearance(occ, s, r + s, x, y) >= r else 0


@njit(cache=True)
def _trace(lo: np.ndarray, hi: np.ndarray, occ: np.ndarray, s: float, h: float, wm: float, hm: float,
           r: float, ax: float, ay: float, bx: float, by: float) -> int:
    """Sphere-trace the segment a->b for the disc: 1 free, 0 collision, 2 needs the exact test.

    Each step moves by (clearance lower bound - radius); near contact a cell world uses the exact
    local clearance, a polygon world hands over to the exact (shapely) test.
    """
    dx = bx - ax
    dy = by - ay
    length = math.sqrt(dx * dx + dy * dy)
    if length == 0.0:
        return _lookup(lo, hi, occ, s, h, wm, hm, r, ax, ay)
    ux = dx / length
    uy = dy / length
    min_step = h * 0.05
    cells = occ.shape[0] > 0
    t = 0.0
    for _ in range(200000):
        x = ax + ux * t
        y = ay + uy * t
        b = min(x, wm - x, y, hm - y)
        if b < r:
            return 0
        iy = min(int(y / h), lo.shape[0] - 1)
        ix = min(int(x / h), lo.shape[1] - 1)
        c = min(lo[iy, ix], b)
        if c < r + min_step:
            if hi[iy, ix] < r:
                return 0
            if not cells:
                return 2
            c = min(_cell_clearance(occ, s, r + s, x, y), b)
            if c < r:
                return 0
        if t >= length:
            return 1
        t = min(t + (c - r), length) if c - r > 1e-12 * s else t + 1e-9 * s
    return 2


@dataclass(frozen=True)
class TrajectoryCheck:
    """Result of :func:`validate_trajectory`: ``ok``, and when not ok the first bad segment and why."""

    ok: bool
    first_bad: int | None = None
    reason: str = ""
    min_clearance: float = float("inf")


class ContinuousWorld:
    """Obstacle geometry of a world, the UAV disc, and exact and raster collision queries.

    Build with :meth:`from_world`. Coordinates are metres in the continuous frame
    (``x = (col + 0.5) * cell_size`` at a cell centre, y grows southward with the row).
    """

    def __init__(self, world: World, polygons: Sequence[Polygon], radius: float, *,
                 from_cells: bool, pixels_per_cell: int | None = None) -> None:
        if not (np.isfinite(radius) and radius >= 0):
            raise ParameterError(f"disc radius must be a non-negative number of metres, got {radius!r}")
        self.world = world
        self.radius = float(radius)
        self.cell_size = world.cell_size
        self.width, self.height = world.extent_m
        self.polygons: list[Polygon] = list(polygons)
        self.from_cells = from_cells
        # the grid drives the exact local clearance in the raster's uncertain band (cell worlds)
        self._occ = np.ascontiguousarray(world.occ) if from_cells else np.zeros((0, 0), dtype=bool)
        self.tree = shapely.STRtree(self.polygons)
        h_cells, w_cells = world.shape
        if pixels_per_cell is None:
            pixels_per_cell = int(np.clip(math.isqrt(_MAX_PIXELS // max(1, h_cells * w_cells)), 2, 32))
        if pixels_per_cell < 1:
            raise ParameterError(f"pixels_per_cell must be >= 1, got {pixels_per_cell}")
        self.k = int(pixels_per_cell)
        self.h = self.cell_size / self.k
        self._build_raster()
        self.exact_fallbacks = 0
        # compile / load the numba kernels now, not inside a planner's timed callback
        self.point_free(0.0, 0.0)
        self.segment_free(0.0, 0.0, 0.0, 0.0)
        self.exact_fallbacks = 0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_world(cls, world: World, radius: float | None = None, *, radius_cells: float | None = None,
                   polygons: Sequence[Any] | None = None, pixels_per_cell: int | None = None) -> "ContinuousWorld":
        """Geometry of ``world``: its building polygons if given (argument or metadata), else merged cells.

        ``radius`` is in metres, ``radius_cells`` in cells (give at most one; default a quarter cell).
        """
        if radius is not None and radius_cells is not None:
            raise ParameterError("give the disc radius in metres or in cells, not both")
        if radius is None:
            radius = (DEFAULT_RADIUS_CELLS if radius_cells is None else float(radius_cells)) * world.cell_size
        if polygons is None and world.metadata.get("obstacle_polygons") is not None:
            polygons = _polygons_from_metadata(world.metadata["obstacle_polygons"])
        if polygons is not None:
            return cls(world, _as_polygons(polygons), radius, from_cells=False, pixels_per_cell=pixels_per_cell)
        s = world.cell_size
        rects = merge_rectangles(world.occ)
        polys = [box(c0 * s, r0 * s, c1 * s, r1 * s) for r0, c0, r1, c1 in rects.tolist()]
        cw = cls(world, polys, radius, from_cells=True, pixels_per_cell=pixels_per_cell)
        cw.rects = rects
        return cw

    def _build_raster(self) -> None:
        hc, wc = self.world.shape
        k, h = self.k, self.h
        if self.from_cells:
            obst = np.kron(self.world.occ, np.ones((k, k), dtype=bool))
        else:
            img = np.zeros((hc * k, wc * k), dtype=np.uint8)
            shift = 4
            scale = (1 << shift) / h
            for poly in self.polygons:
                rings = [poly.exterior] + list(poly.interiors)
                pts = [np.round((np.asarray(rg.coords)[:, :2] - h / 2) * scale).astype(np.int32) for rg in rings]
                cv2.fillPoly(img, pts, 1, lineType=cv2.LINE_8, shift=shift)
            img = cv2.dilate(img, np.ones((3, 3), np.uint8))
            obst = img.astype(bool)
        free = np.ascontiguousarray((~obst).astype(np.uint8))
        if obst.any():
            d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64) * h
        else:
            d = np.full(free.shape, np.inf)
        s2 = math.sqrt(2.0)
        self.lower = np.ascontiguousarray(np.where(obst, -np.inf, d - h * s2))
        if self.from_cells:
            self.upper = np.ascontiguousarray(np.where(obst, -np.inf, d - h / 2 + h / s2))
        else:
            self.upper = np.ascontiguousarray(d + h * s2 + 2 * h)
        ys = (np.arange(hc * k) + 0.5) * h
        xs = (np.arange(wc * k) + 0.5) * h
        border = np.minimum(np.minimum(xs[None, :], self.width - xs[None, :]),
                            np.minimum(ys[:, None], self.height - ys[:, None]))
        approx = np.where(obst, 0.0, d - (h / 2 if self.from_cells else 0.0))
        #: approximate clearance (metres) at pixel centres, frame included: for APF's repulsion.
        self.clearance_map = np.minimum(approx, border)
        gy, gx = np.gradient(self.clearance_map, h)
        self.grad_x, self.grad_y = gx, gy

    # ------------------------------------------------------------------ exact queries
    def clearance_exact(self, points: np.ndarray) -> np.ndarray:
        """Exact clearance of disc centres (K,2) metres: distance to obstacles and frame (0 inside)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        border = np.minimum(np.minimum(p[:, 0], self.width - p[:, 0]), np.minimum(p[:, 1], self.height - p[:, 1]))
        if not self.polygons:
            return np.maximum(border, 0.0)
        geoms = shapely.points(p)
        idx, dist = self.tree.query_nearest(geoms, return_distance=True, all_matches=False)
        out = np.full(len(p), np.inf)
        np.minimum.at(out, idx[0], dist)
        return np.maximum(np.minimum(out, border), 0.0)

    def segment_clearance_exact(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Exact clearance of the segments a[i] -> b[i] (minimum over the segment)."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        ends = np.concatenate([a, b])
        bd = np.minimum(np.minimum(ends[:, 0], self.width - ends[:, 0]), np.minimum(ends[:, 1], self.height - ends[:, 1]))
        border = np.minimum(bd[: len(a)], bd[len(a):])  # the frame is convex: the endpoints decide
        if not self.polygons:
            return np.maximum(border, 0.0)
        same = np.all(a == b, axis=1)
        geoms = np.where(same, shapely.points(a), shapely.linestrings(np.stack([a, b], axis=1)))
        idx, dist = self.tree.query_nearest(geoms, return_distance=True, all_matches=False)
        out = np.full(len(a), np.inf)
        np.minimum.at(out, idx[0], dist)
        return np.maximum(np.minimum(out, border), 0.0)

    def points_free_exact(self, points: np.ndarray) -> np.ndarray:
        """Exact test for disc centres: clearance >= radius."""
        return self.clearance_exact(points) >= self.radius

    def segments_free_exact(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Exact test for the disc moving along each segment a[i] -> b[i]."""
        return self.segment_clearance_exact(a, b) >= self.radius

    # ------------------------------------------------------------------ raster queries (fast path)
    def point_free(self, x: float, y: float) -> bool:
        """Disc centre (x, y) free? Raster lookup; the exact test only inside the thin uncertain band."""
        c = _lookup(self.lower, self.upper, self._occ, self.cell_size, self.h, self.width, self.height, self.radius, x, y)
        if c == _UNSURE:
            self.exact_fallbacks += 1
            return bool(self.clearance_exact(np.array([[x, y]]))[0] >= self.radius)
        return c == _SAFE

    def segment_free(self, ax: float, ay: float, bx: float, by: float) -> bool:
        """Disc moving along a->b free? Sphere tracing on the raster bound, exact test near contact."""
        c = _trace(self.lower, self.upper, self._occ, self.cell_size, self.h, self.width, self.height, self.radius, ax, ay, bx, by)
        if c == _UNSURE:
            self.exact_fallbacks += 1
            return bool(self.segment_clearance_exact(np.array([[ax, ay]]), np.array([[bx, by]]))[0] >= self.radius)
        return c == _SAFE

    def points_free(self, points: np.ndarray) -> np.ndarray:
        """Vectorised raster test of many disc centres (exact for the undecided ones)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        r = self.radius
        border = np.minimum(np.minimum(p[:, 0], self.width - p[:, 0]), np.minimum(p[:, 1], self.height - p[:, 1]))
        iy = np.clip((p[:, 1] / self.h).astype(np.int64), 0, self.lower.shape[0] - 1)
        ix = np.clip((p[:, 0] / self.h).astype(np.int64), 0, self.lower.shape[1] - 1)
        inside = border >= r
        safe = inside & (self.lower[iy, ix] >= r)
        unsure = inside & ~safe & (self.upper[iy, ix] >= r)
        out = safe.copy()
        if unsure.any():
            self.exact_fallbacks += int(unsure.sum())
            out[unsure] = self.clearance_exact(p[unsure]) >= r
        return out

    def clearance_approx(self, x: float, y: float) -> tuple[float, float, float]:
        """Approximate clearance and its gradient at (x, y) from the pixel map (for potential fields)."""
        iy = min(max(int(y / self.h), 0), self.clearance_map.shape[0] - 1)
        ix = min(max(int(x / self.h), 0), self.clearance_map.shape[1] - 1)
        return float(self.clearance_map[iy, ix]), float(self.grad_x[iy, ix]), float(self.grad_y[iy, ix])

    def check_start_goal(self) -> None:
        """Raise :class:`WorldError` when the disc at the start or goal collides."""
        for what, cell in (("start", self.world.start), ("goal", self.world.goal)):
            x, y = self.world.cell_to_xy(cell)
            c = float(self.clearance_exact(np.array([[x, y]]))[0])
            if c < self.radius:
                raise WorldError(f"world {self.world.name!r}: the {what} {cell} at ({x:.3g}, {y:.3g}) m is inside an "
                                 f"obstacle for a disc of radius {self.radius:.3g} m (clearance {c:.3g} m)")


class FclChecker:
    """Collision queries with python-fcl: a DynamicAABBTree manager over the obstacles and the frame.

    Obstacles become thin-slab boxes (rectangles) or convex prisms (triangulated polygons); the
    disc is a sphere in the plane z = 0, the swept disc a capsule. Same answers as the exact test
    (up to FCL's contact tolerance on exact touching).
    """

    def __init__(self, cw: ContinuousWorld) -> None:
        import fcl

        self._fcl = fcl
        self.cw = cw
        self.radius = cw.radius
        objs = []
        for poly in cw.polygons:
            x0, y0, x1, y1 = poly.bounds
            if poly.equals(box(x0, y0, x1, y1)):
                objs.append(self._box(x0, y0, x1, y1))
            else:
                for tri in shapely.constrained_delaunay_triangles(poly).geoms:
                    objs.append(self._prism(np.asarray(tri.exterior.coords)[:3]))
        w, hgt = cw.width, cw.height
        pad = max(w, hgt)
        objs += [self._box(-pad, -pad, w + pad, 0.0), self._box(-pad, hgt, w + pad, hgt + pad),
                 self._box(-pad, 0.0, 0.0, hgt), self._box(w, 0.0, w + pad, hgt)]
        self.objects = objs
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        self.manager.registerObjects(objs)
        self.manager.setup()
        self._sphere = fcl.CollisionObject(fcl.Sphere(self.radius), fcl.Transform())

    def _box(self, x0: float, y0: float, x1: float, y1: float) -> Any:
        fcl = self._fcl
        return fcl.CollisionObject(fcl.Box(x1 - x0, y1 - y0, 2.0),
                                   fcl.Transform(np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])))

    def _prism(self, tri: np.ndarray) -> Any:
        fcl = self._fcl
        verts = np.vstack([np.column_stack([tri, np.full(3, -1.0)]), np.column_stack([tri, np.full(3, 1.0)])])
        faces = [[3, 0, 1, 2], [3, 3, 4, 5], [4, 0, 1, 4, 3], [4, 1, 2, 5, 4], [4, 2, 0, 3, 5]]
        flat = np.concatenate([np.asarray(f) for f in faces]).astype(np.int64)
        return fcl.CollisionObject(fcl.Convex(verts, len(faces), flat), fcl.Transform())

    def _collides(self, obj: Any) -> bool:
        fcl = self._fcl
        data = fcl.CollisionData(request=fcl.CollisionRequest())
        self.manager.collide(obj, data, fcl.defaultCollisionCallback)
        return bool(data.result.is_collision)

    def point_free(self, x: float, y: float) -> bool:
        """Disc centre (x, y) free?"""
        self._sphere.setTranslation(np.array([x, y, 0.0]))
        return not self._collides(self._sphere)

    def points_free(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.array([self.point_free(x, y) for x, y in p], dtype=bool)

    def segment_free(self, ax: float, ay: float, bx: float, by: float) -> bool:
        """Disc swept along a->b free? (a capsule of the disc's radius along the segment)."""
        fcl = self._fcl
        dx, dy = bx - ax, by - ay
        length = math.hypot(dx, dy)
        if length == 0.0:
            return self.point_free(ax, ay)
        ux, uy = dx / length, dy / length
        rot = np.array([[0.0, uy, ux], [0.0, -ux, uy], [1.0, 0.0, 0.0]])
        obj = fcl.CollisionObject(fcl.Capsule(self.radius, length),
                                  fcl.Transform(rot, np.array([(ax + bx) / 2, (ay + by) / 2, 0.0])))
        return not self._collides(obj)


def validate_trajectory(cw: ContinuousWorld, trajectory: np.ndarray) -> TrajectoryCheck:
    """The shared validator: every segment of ``trajectory`` (K,2 metres) collision free for the disc.

    Uses the exact (shapely) segment clearance of each segment, so it is independent of any raster
    resolution or sampling step. A single point is checked as a point; an empty trajectory is invalid.
    """
    t = np.asarray(trajectory, dtype=float).reshape(-1, 2)
    if len(t) == 0:
        return TrajectoryCheck(False, None, "empty trajectory")
    if not np.isfinite(t).all():
        return TrajectoryCheck(False, None, "trajectory has non-finite points")
    if len(t) == 1:
        c = cw.clearance_exact(t)
    else:
        c = cw.segment_clearance_exact(t[:-1], t[1:])
    bad = np.flatnonzero(c < cw.radius)
    mc = float(c.min())
    if len(bad):
        i = int(bad[0])
        return TrajectoryCheck(False, i, f"segment {i} ({t[i, 0]:.3f}, {t[i, 1]:.3f}) -> "
                               f"({t[min(i + 1, len(t) - 1), 0]:.3f}, {t[min(i + 1, len(t) - 1), 1]:.3f}) m has clearance "
                               f"{c[i]:.4f} m < disc radius {cw.radius:.4f} m", mc)
    return TrajectoryCheck(True, None, "", mc)


_CACHE: dict[tuple[str, float, int], ContinuousWorld] = {}


def continuous_world(world: World, radius_cells: float = DEFAULT_RADIUS_CELLS) -> ContinuousWorld:
    """A cached :meth:`ContinuousWorld.from_world` (by world content, radius and geometry source)."""
    key = (world.content_hash(), float(radius_cells), id(world.metadata.get("obstacle_polygons")))
    cw = _CACHE.get(key)
    if cw is None or cw.world.metadata.get("obstacle_polygons") is not world.metadata.get("obstacle_polygons"):
        if len(_CACHE) >= 16:
            _CACHE.pop(next(iter(_CACHE)))
        cw = ContinuousWorld.from_world(world, radius_cells=radius_cells)
        _CACHE[key] = cw
    return cw


def start_point(world: World) -> np.ndarray:
    """The one-point trajectory (1,2) at the start cell's centre, for runs that never moved."""
    return np.asarray([world.cell_to_xy(world.start)], dtype=float)


def checked_result(cw: ContinuousWorld, planner: str, trajectory: np.ndarray, time_s: float,
                   stats: dict[str, Any], params: dict[str, Any], *, outcome: Outcome | None = None,
                   cells: list[tuple[int, int]] | None = None) -> PlanResult:
    """Build a :class:`PlanResult`; a claimed ``reached`` must pass :func:`validate_trajectory`.

    A reached trajectory must also start at the start cell's centre and end at the goal cell's
    centre (to 1e-9 cells); otherwise, or when a segment collides, the outcome becomes
    ``crashed`` and ``stats["invalid_reason"]`` says why. Other outcomes are passed through.
    """
    outcome = Outcome.REACHED if outcome is None else outcome
    traj = np.asarray(trajectory, dtype=float).reshape(-1, 2)
    stats = dict(stats)
    if outcome is Outcome.REACHED:
        chk = validate_trajectory(cw, traj)
        tol = 1e-9 * cw.cell_size + 1e-9
        if chk.ok:
            if np.linalg.norm(traj[0] - cw.world.cell_to_xy(cw.world.start)) > tol:
                chk = TrajectoryCheck(False, 0, "trajectory does not begin at the start", chk.min_clearance)
            elif np.linalg.norm(traj[-1] - cw.world.cell_to_xy(cw.world.goal)) > tol:
                chk = TrajectoryCheck(False, len(traj) - 1, "trajectory does not end at the goal", chk.min_clearance)
        stats["min_clearance_m"] = chk.min_clearance
        if not chk.ok:
            outcome = Outcome.CRASHED
            stats["invalid_reason"] = chk.reason
    length = trajectory_length(traj) if len(traj) else float("inf")
    return PlanResult(planner, outcome, traj, length, time_s, cells, stats, params)
