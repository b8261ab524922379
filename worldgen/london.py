"""The London block: real OSM building footprints → 3D scene → cut at the flight altitude → world.

Pipeline (paper §IV-A, Figs. 6–8): load footprints and OSM heights from GeoJSON
(:mod:`worldgen.footprints`), project them to local metres about the block's centre, crop them to
the block, extrude each building into a prism (trimesh), section the scene at the flight altitude,
rasterise the cross-section to the occupancy grid (:mod:`worldgen.scene3d`). The section polygons
are also the continuous world's obstacles (``metadata["obstacle_polygons"]``, read by
:mod:`worldgen.continuous`; :func:`london_obstacle_polygons`, :func:`london_fcl_objects`).

World names (registered with :mod:`worldgen.registry`):

- ``london``: the dense City of London core around Bank junction
  (:data:`DEFAULT_BBOX`, lon −0.0905…−0.0835, lat 51.5115…51.5165), the nearest real stand-in in
  the data for the paper's block by the Museum of London, at 20 m. Start: the free cell nearest the
  top-left corner, goal: the free cell nearest the bottom-right corner, both in the largest
  connected free region (so the goal is reachable) and at least half a cell clear of buildings.
- ``london:KEY=VALUE,...``: any block of the shared OSM file;
  ``geojson:PATH,KEY=VALUE,...``: any GeoJSON file of footprints (default bbox: the whole file).

Keys: ``bbox=LON0:LAT0:LON1:LAT1`` (degrees, west:south:east:north, colons because commas
separate parameters), ``alt`` (flight altitude, m, default 20), ``cell`` (m; default: the
smallest of 2, 2.5, 3, 4, 5 m that keeps the longer side at most 160 cells, else 5 m… coarser
only if asked), ``storey`` (m per level, default 3.5), ``fill=fixed|sample`` (height of
buildings with neither ``height`` nor levels: ``fixed`` = ``height`` metres, default 25 m, a
typical 7-storey City office block; ``sample`` = seeded draws from the known heights of the
file), ``height`` (the fixed fill, m), ``seed`` (for ``fill=sample``, default 0),
``conservative=0|1`` (raster rule, see :mod:`worldgen.scene3d`), ``start=R:C``, ``goal=R:C``.

Grid and frames: the grid's top-left corner is the bbox's north-west corner; it has
``ceil(width / cell)`` columns and ``ceil(height / cell)`` rows, so it may reach up to one cell past
the bbox's east and south edges (buildings there are included: the data goes on). Width and height
are the bbox's east-west extent along its middle latitude and its north-south extent along its
middle meridian. The 3D scene is in east/north/up metres about the bbox centre; the grid and the
obstacle polygons are in the toolkit's continuous frame (x east from the west edge, y south from
the north edge). A building is cut when its height is strictly above the altitude.

Caching: a built block is stored under ``$TRAPBENCH_CACHE`` (default ``~/.cache/trapbench``)
in ``london/<key>.npz``, the key hashing the parameters, the data file's SHA-256 and
:data:`CACHE_VERSION`. Writes are atomic; an entry that fails to load or whose stored key or
checksum does not match is rebuilt and overwritten.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from . import scene3d
from .errors import ParameterError, TrapbenchError, WorldError
from .footprints import (FILL_POLICIES, Footprint, LocalProjection, bbox_of, check_bbox, load_geojson,
                         resolve_heights)
from .grid import components
from .params import parse_cell, parse_float, parse_int, reject_unknown
from .registry import Resolved, register_family, register_world
from .world import Cell, World

ATTRIBUTION = "© OpenStreetMap contributors (ODbL)"
DEFAULT_BBOX = (-0.0905, 51.5115, -0.0835, 51.5165)
DEFAULT_ALTITUDE = 20.0
DEFAULT_STOREY = 3.5
DEFAULT_FILL_HEIGHT = 25.0
CELL_CHOICES = (2.0, 2.5, 3.0, 4.0, 5.0)
MAX_CELLS_LONG_SIDE = 160
MAX_GRID_CELLS = 4000 * 4000
CACHE_VERSION = 1
_KEYS = {"bbox", "alt", "cell", "storey", "fill", "height", "seed", "conservative", "start", "goal"}
_PRECISION = 1e-3  # obstacle polygons are snapped to a millimetre grid (compact, exact in metadata)


@dataclass(frozen=True)
class BlockParams:
    """Everything that defines a block world (the cache key is built from these and the file hash)."""

    source: str = ""                     #: GeoJSON path; "" = the shared OSM file
    bbox: tuple[float, float, float, float] | None = DEFAULT_BBOX  #: None = the file's extent
    altitude: float = DEFAULT_ALTITUDE
    cell: float | None = None            #: None = default from the extent
    storey: float = DEFAULT_STOREY
    fill: str = "fixed"
    fill_height: float = DEFAULT_FILL_HEIGHT
    seed: int = 0
    conservative: bool = True
    start: Cell | None = None
    goal: Cell | None = None
    name: str = "london"

    def source_path(self) -> Path:
        if self.source:
            return Path(self.source).expanduser().resolve()
        from .data import london_geojson
        return london_geojson()

    def validated(self) -> "BlockParams":
        """Checked copy (bbox ordered and in range, positive sizes, known fill policy)."""
        if self.fill not in FILL_POLICIES:
            raise ParameterError(f"fill={self.fill!r}: expected one of {', '.join(FILL_POLICIES)}")
        for key, v in (("alt", self.altitude), ("storey", self.storey), ("height", self.fill_height)):
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"parameter {key}={v}: must be a positive number of metres")
        if self.cell is not None and not (math.isfinite(self.cell) and self.cell > 0):
            raise ParameterError(f"parameter cell={self.cell}: must be a positive number of metres")
        if (self.start is None) != (self.goal is None):
            raise ParameterError(f"{self.name}: give both start=R:C and goal=R:C, or neither")
        bbox = None if self.bbox is None else check_bbox(self.bbox)
        return replace(self, bbox=bbox, altitude=float(self.altitude), storey=float(self.storey),
                       fill_height=float(self.fill_height), seed=int(self.seed),
                       cell=None if self.cell is None else float(self.cell))

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["bbox"] = None if self.bbox is None else list(self.bbox)
        d["start"] = None if self.start is None else list(self.start)
        d["goal"] = None if self.goal is None else list(self.goal)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "BlockParams":
        d = dict(d)
        d["bbox"] = None if d.get("bbox") is None else tuple(float(v) for v in d["bbox"])
        for k in ("start", "goal"):
            d[k] = None if d.get(k) is None else (int(d[k][0]), int(d[k][1]))
        return cls(**d).validated()


@dataclass
class Block:
    """A built block: the world plus the geometry behind it.

    ``footprints`` (east/north metres about the bbox centre, cropped to the grid rectangle),
    ``heights`` and ``sources`` are per building in the block; ``cut`` is the list of obstacle
    polygons at the altitude in the continuous frame (metres), snapped to a millimetre grid.
    """

    world: World
    params: BlockParams
    footprints: list[Polygon | MultiPolygon]
    heights: np.ndarray
    sources: list[str]
    ids: list[str]
    cut: list[Polygon]
    origin: tuple[float, float]  #: (east, north) of the continuous frame's origin (grid's NW corner)
    _meshes: list | None = field(default=None, repr=False)

    def meshes(self) -> list:
        """The buildings' prisms (trimesh), east/north/up metres about the bbox centre."""
        if self._meshes is None:
            self._meshes = scene3d.build_meshes(self.footprints, self.heights)
        return self._meshes

    def scene(self):
        """The 3D scene (trimesh.Scene), one named node per building, attribution in its metadata."""
        names = [f"building_{i}_{bid}" for i, bid in enumerate(self.ids)]
        return scene3d.build_scene(self.meshes(), names, {"attribution": ATTRIBUTION, "name": self.world.name})

    def enu_to_frame(self, geom: Any) -> Any:
        """A geometry in east/north metres → the continuous frame (x east of the west edge, y south)."""
        e0, n0 = self.origin
        return shapely.transform(geom, lambda c: np.column_stack([c[:, 0] - e0, n0 - c[:, 1]]))

    def frame_to_enu(self, xy: np.ndarray) -> np.ndarray:
        """Continuous-frame points (K, 2) → east/north metres."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        e0, n0 = self.origin
        return np.column_stack([xy[:, 0] + e0, n0 - xy[:, 1]])


# ------------------------------------------------------------------------------------------ build

_FILE_MEMO: dict[tuple[str, int, int], list[Footprint]] = {}
_SHA_MEMO: dict[tuple[str, int, int], str] = {}
_BLOCK_MEMO: dict[str, Block] = {}


def _file_sha(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except FileNotFoundError:
        from .errors import FileFormatError
        raise FileFormatError(path, None, "file not found") from None
    except OSError as exc:
        from .errors import FileFormatError
        raise FileFormatError(path, None, f"cannot read: {exc.strerror or exc}") from None


def _file_key(path: Path) -> tuple[str, int, int]:
    try:
        st = path.stat()
    except FileNotFoundError:
        from .errors import FileFormatError
        raise FileFormatError(path, None, "file not found") from None
    return (str(path), st.st_size, st.st_mtime_ns)


def _sha(path: Path) -> str:
    """SHA-256 of a data file, memoised in-process by path, size and mtime."""
    key = _file_key(path)
    if key not in _SHA_MEMO:
        _SHA_MEMO[key] = _file_sha(path)
    return _SHA_MEMO[key]


def _footprints(path: Path) -> list[Footprint]:
    """The footprints of a GeoJSON file, memoised in-process by path, size and mtime."""
    key = _file_key(path)
    if key not in _FILE_MEMO:
        _FILE_MEMO[key] = load_geojson(path)
    return _FILE_MEMO[key]


def default_cell(width_m: float, height_m: float) -> float:
    """The default cell size: the smallest of :data:`CELL_CHOICES` keeping the longer side ≤ 160 cells."""
    longest = max(width_m, height_m)
    for c in CELL_CHOICES:
        if longest / c <= MAX_CELLS_LONG_SIDE:
            return c
    return CELL_CHOICES[-1]


def _pick_endpoints(occ: np.ndarray, cut_union: Any, cell: float) -> tuple[Cell, Cell]:
    """Free cells nearest the top-left / bottom-right corners in the largest free region,
    preferring cells whose centre is at least half a cell from every building."""
    labels, n = components(occ)
    if n == 0:
        raise WorldError("the block has no free cell at this altitude: nowhere to put a start or goal")
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    rows, cols = np.nonzero(labels == int(np.argmax(sizes)))
    if cut_union is not None and not cut_union.is_empty:
        d = shapely.distance(cut_union, shapely.points((cols + 0.5) * cell, (rows + 0.5) * cell))
        clear = d >= 0.5 * cell
        if clear.any():
            rows, cols = rows[clear], cols[clear]
    h, w = occ.shape
    i_s = int(np.argmin(rows.astype(float) ** 2 + cols.astype(float) ** 2))
    i_g = int(np.argmin((h - 1 - rows).astype(float) ** 2 + (w - 1 - cols).astype(float) ** 2))
    return (int(rows[i_s]), int(cols[i_s])), (int(rows[i_g]), int(cols[i_g]))


def _polygon_json(p: Polygon) -> dict[str, Any]:
    return {"exterior": np.round(np.asarray(p.exterior.coords)[:-1], 3).tolist(),
            "holes": [np.round(np.asarray(r.coords)[:-1], 3).tolist() for r in p.interiors]}


def _split_polygons(geoms: Sequence[Any]) -> list[Polygon]:
    out: list[Polygon] = []
    for g in geoms:
        if g is None or g.is_empty:
            continue
        out.extend(p for p in shapely.get_parts(g) if isinstance(p, Polygon) and not p.is_empty and p.area > 0)
    return out


def _build(p: BlockParams, sha: str, fps: list[Footprint]) -> Block:
    """Build a block from loaded footprints (no caching here)."""
    path = p.source_path()
    heights_all, sources_all = resolve_heights(fps, storey_m=p.storey, fill=p.fill,
                                               default_height=p.fill_height, seed=p.seed)
    bbox = p.bbox if p.bbox is not None else bbox_of(fps)
    lon0, lat0, lon1, lat1 = bbox
    lonc, latc = 0.5 * (lon0 + lon1), 0.5 * (lat0 + lat1)
    proj = LocalProjection(lonc, latc)
    ew, _ = proj.forward(np.array([lon0, lon1]), np.array([latc, latc]))
    _, ns = proj.forward(np.array([lonc, lonc]), np.array([lat0, lat1]))
    width, height = float(ew[1] - ew[0]), float(ns[1] - ns[0])
    cell = p.cell if p.cell is not None else default_cell(width, height)
    ncols, nrows = max(1, math.ceil(width / cell - 1e-9)), max(1, math.ceil(height / cell - 1e-9))
    if ncols * nrows > MAX_GRID_CELLS:
        raise ParameterError(f"{p.name}: a {nrows}x{ncols} grid is too large (cell={cell} m over "
                             f"{width:.0f} m x {height:.0f} m); pass a larger cell= or a smaller bbox=")
    e0, n0 = float(ew[0]), float(ns[1])  # grid's NW corner in east/north metres
    rect = shapely.box(e0, n0 - nrows * cell, e0 + ncols * cell, n0)
    # Pre-select in lon/lat with a generous margin (the projection is smooth), then clip exactly.
    rlon, rlat = proj.inverse(np.array([e0, e0 + ncols * cell]), np.array([n0 - nrows * cell, n0]))
    margin = 1e-4
    sel_box = shapely.box(rlon[0] - margin, rlat[0] - margin, rlon[1] + margin, rlat[1] + margin)
    geoms_ll = np.array([f.geometry for f in fps], dtype=object)
    cand = np.nonzero(shapely.intersects(geoms_ll, sel_box))[0]
    footprints: list[Any] = []
    heights: list[float] = []
    sources: list[str] = []
    ids: list[str] = []
    counts = {"height": 0, "levels": 0, "fill": 0}
    invalid = {"height": 0, "levels": 0}
    for i in cand:
        g = shapely.intersection(proj.geometry(fps[i].geometry), rect)
        parts = [q for q in shapely.get_parts(g) if isinstance(q, Polygon) and q.area > 1e-6]
        if not parts:
            continue
        g = parts[0] if len(parts) == 1 else MultiPolygon(parts)
        footprints.append(g)
        heights.append(float(heights_all[i]))
        sources.append(sources_all[i])
        ids.append(str(fps[i].osm_id if fps[i].osm_id is not None else fps[i].index))
        counts[sources_all[i]] += 1
        invalid["height"] += fps[i].height_invalid
        invalid["levels"] += fps[i].levels_invalid
    heights_arr = np.asarray(heights, dtype=float)
    block = Block(world=None, params=p, footprints=footprints, heights=heights_arr,  # type: ignore[arg-type]
                  sources=sources, ids=ids, cut=[], origin=(e0, n0))
    sections = scene3d.section_meshes(block.meshes(), p.altitude)
    cut = [shapely.set_precision(block.enu_to_frame(s), _PRECISION) for s in sections if s is not None]
    block.cut = _split_polygons(cut)
    occ = scene3d.rasterise(block.cut, (nrows, ncols), cell, conservative=p.conservative)
    union = shapely.union_all(block.cut) if block.cut else None
    if p.start is not None and p.goal is not None:
        start, goal = p.start, p.goal
        endpoints = {"method": "options"}
    else:
        start, goal = _pick_endpoints(occ, union, cell)
        endpoints = {"method": "corners", "rule": "free cells nearest the top-left / bottom-right corners in "
                     "the largest connected free region, at least half a cell clear of buildings"}
    labels, ncomp = components(occ)
    main = np.bincount(labels.ravel())[1:].max() if ncomp else 0
    tall = heights_arr > p.altitude
    metadata = {
        "source": {"kind": "geojson", "path": str(path), "file": path.name, "sha256": sha},
        "attribution": ATTRIBUTION,
        "bbox": list(bbox),
        "bbox_syntax": "LON0:LAT0:LON1:LAT1 (west:south:east:north, degrees WGS84)",
        "altitude_m": p.altitude,
        "cell_size_m": cell,
        "extent_m": [ncols * cell, nrows * cell],
        "bbox_extent_m": [round(width, 3), round(height, 3)],
        "projection": {"kind": "local tangent plane (WGS84 ENU)", "lon0": lonc, "lat0": latc,
                       "frame_origin_east_north_m": [e0, n0]},
        "raster": "conservative (any overlap)" if p.conservative else "cell centre inside a building",
        "buildings": len(footprints),
        "buildings_cut": int(tall.sum()),
        "height_sources": counts,
        "invalid_height_values": invalid,
        "height_policy": {"storey_m": p.storey, "fill": p.fill,
                          **({"fill_height_m": p.fill_height} if p.fill == "fixed" else {"seed": p.seed})},
        "height_range_m": [float(heights_arr.min()), float(heights_arr.max())] if len(heights_arr) else None,
        "obstacle_fraction": float(occ.mean()),
        "free_cells_outside_main_region": int((~occ).sum() - main),
        "endpoints": {**endpoints, "start": list(start), "goal": list(goal)},
        "spec": p.to_json(),
        "obstacle_polygons": [_polygon_json(q) for q in block.cut],
    }
    block.world = World(occ, start, goal, cell_size=cell, altitude=p.altitude, name=p.name,
                        seed=p.seed if p.fill == "sample" else None, metadata=metadata)
    return block


# ------------------------------------------------------------------------------------------ cache

def cache_dir() -> Path:
    """``$TRAPBENCH_CACHE`` or ``~/.cache/trapbench``, subfolder ``london``."""
    root = os.environ.get("TRAPBENCH_CACHE")
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "trapbench"
    return base / "london"


def cache_key(p: BlockParams, sha: str) -> str:
    d = p.to_json()
    d["source"] = ""  # the file's content hash identifies the data, not its path
    blob = json.dumps({"v": CACHE_VERSION, "params": d, "sha": sha}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _wkb_pack(geoms: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    blobs = [shapely.to_wkb(g) for g in geoms]
    offsets = np.cumsum([0] + [len(b) for b in blobs]).astype(np.int64)
    return np.frombuffer(b"".join(blobs), dtype=np.uint8), offsets


def _wkb_unpack(data: np.ndarray, offsets: np.ndarray) -> list[Any]:
    raw = data.tobytes()
    return [shapely.from_wkb(raw[offsets[i]:offsets[i + 1]]) for i in range(len(offsets) - 1)]


def _payload_digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()


def _save_cache(block: Block, key: str, path: Path) -> None:
    from .movingai import atomic_write

    w = block.world
    fp_data, fp_off = _wkb_pack(block.footprints)
    cut_data, cut_off = _wkb_pack(block.cut)
    arrays = {
        "occ": np.packbits(w.occ, axis=None), "shape": np.array(w.shape, dtype=np.int64),
        "endpoints": np.array([*w.start, *w.goal], dtype=np.int64), "cell": np.array([w.cell_size]),
        "heights": block.heights, "fp_data": fp_data, "fp_off": fp_off, "cut_data": cut_data, "cut_off": cut_off,
        "origin": np.array(block.origin, dtype=float),
        "text": np.frombuffer(json.dumps({"key": key, "metadata": w.metadata, "sources": block.sources,
                                          "ids": block.ids}).encode(), dtype=np.uint8),
    }
    arrays["digest"] = np.frombuffer(_payload_digest(arrays).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, buf.getvalue())
    except (OSError, TrapbenchError):
        pass  # a read-only or full cache folder only costs speed


def _load_cache(path: Path, key: str, p: BlockParams) -> Block | None:
    """The cached block, or None when absent or not trustworthy (wrong key, bad checksum, unreadable)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        digest = arrays.pop("digest").tobytes().decode()
        if digest != _payload_digest(arrays):
            return None
        text = json.loads(arrays["text"].tobytes().decode())
        if text.get("key") != key:
            return None
        rows, cols = (int(v) for v in arrays["shape"])
        occ = np.unpackbits(arrays["occ"], count=rows * cols).reshape(rows, cols).astype(bool)
        sr, sc, gr, gc = (int(v) for v in arrays["endpoints"])
        metadata = text["metadata"]
        metadata["source"]["path"] = str(p.source_path())
        world = World(occ, (sr, sc), (gr, gc), cell_size=float(arrays["cell"][0]), altitude=p.altitude,
                      name=p.name, seed=p.seed if p.fill == "sample" else None, metadata=metadata)
        fps = _wkb_unpack(arrays["fp_data"], arrays["fp_off"])
        cut = _wkb_unpack(arrays["cut_data"], arrays["cut_off"])
        if len(fps) != len(arrays["heights"]) or len(text["sources"]) != len(fps):
            return None
        return Block(world=world, params=p, footprints=fps, heights=arrays["heights"], sources=text["sources"],
                     ids=text["ids"], cut=cut, origin=(float(arrays["origin"][0]), float(arrays["origin"][1])))
    except Exception:  # noqa: BLE001 - any damage to a cache entry means: rebuild it
        return None


def build_block(params: BlockParams | None = None, *, use_cache: bool = True) -> Block:
    """Build (or fetch from the in-process memo or the disk cache) the block for ``params``."""
    p = (params or BlockParams()).validated()
    path = p.source_path()
    sha = _sha(path)
    key = cache_key(p, sha)
    memo_key = key + "|" + p.name
    if use_cache and memo_key in _BLOCK_MEMO:
        return _BLOCK_MEMO[memo_key]
    cpath = cache_dir() / f"{key}.npz"
    block = _load_cache(cpath, key, p) if use_cache else None
    if block is None:
        block = _build(p, sha, _footprints(path))
        if use_cache:
            _save_cache(block, key, cpath)
    if use_cache:
        _BLOCK_MEMO[memo_key] = block
    return block


def clear_memo() -> None:
    """Forget in-process results (the disk cache is untouched); for benchmarks and tests."""
    _FILE_MEMO.clear()
    _SHA_MEMO.clear()
    _BLOCK_MEMO.clear()


# ------------------------------------------------------------------------------------------ access

def block_of(world: World) -> Block:
    """The block behind a world built by this module (from its ``metadata["spec"]``)."""
    spec = world.metadata.get("spec")
    if not isinstance(spec, dict):
        raise WorldError(f"world {world.name!r} has no building scene: 3-D views and mesh export need a world "
                         "built from footprints (london, london:..., geojson:PATH)")
    try:
        p = BlockParams.from_json(spec)
    except (TypeError, KeyError, ValueError) as exc:
        raise WorldError(f"world {world.name!r}: unreadable block spec in metadata: {exc}") from None
    block = build_block(p)
    if block.world.shape != world.shape or not np.array_equal(block.world.occ, world.occ):
        raise WorldError(f"world {world.name!r}: its grid no longer matches the block rebuilt from {p.source_path()}")
    return block


def london_obstacle_polygons(world: World) -> list[Polygon]:
    """The obstacle polygons at the flight altitude (continuous frame, metres) of a footprint world."""
    polys = world.metadata.get("obstacle_polygons")
    if polys is not None:
        return [Polygon(e["exterior"], e.get("holes", [])) for e in polys]
    return list(block_of(world).cut)


def london_fcl_objects(world: World, z_min: float = 0.0, z_max: float = 1.0) -> list:
    """The obstacle polygons as FCL collision objects (solid convex prisms over [z_min, z_max])."""
    return scene3d.polygons_to_fcl(london_obstacle_polygons(world), z_min, z_max)


def export_scene(world_or_params: World | BlockParams | None, path: str | Path) -> Path:
    """Write the block's 3D scene to ``.glb`` / ``.obj`` / ``.ply``, with the OSM attribution."""
    block = block_of(world_or_params) if isinstance(world_or_params, World) else build_block(world_or_params)
    comment = f"{block.world.name}: buildings from {block.world.metadata['source']['file']}, {ATTRIBUTION}"
    return scene3d.export_mesh(block.scene(), path, comment)


# ------------------------------------------------------------------------------------------ names

def _parse_bool(key: str, value: str) -> bool:
    v = value.strip().lower()
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("0", "false", "no", "off"):
        return False
    raise ParameterError(f"parameter {key}={value!r}: expected 0/1, true/false or yes/no")


def parse_bbox(value: str) -> tuple[float, float, float, float]:
    """``LON0:LAT0:LON1:LAT1`` → a checked (west, south, east, north) box in degrees."""
    parts = value.split(":")
    if len(parts) != 4:
        raise ParameterError(f"parameter bbox={value!r}: expected LON0:LAT0:LON1:LAT1 (west:south:east:north)")
    return check_bbox([parse_float("bbox", v) for v in parts])


def params_from_spec(kind: str, pos: list[str], kw: dict[str, str]) -> BlockParams:
    """BlockParams from the parts of a ``london:...`` or ``geojson:PATH,...`` name."""
    reject_unknown(kind, kw, _KEYS)
    if kind == "london":
        if pos:
            raise ParameterError(f"london: unexpected argument(s) {', '.join(pos)}; use key=value (e.g. bbox=...)")
        source, bbox = "", DEFAULT_BBOX
    else:
        if len(pos) != 1:
            raise ParameterError(f"geojson: expected exactly one GeoJSON path, got {len(pos)}: {', '.join(pos) or 'none'}")
        source, bbox = str(Path(pos[0]).expanduser().resolve()), None
    if "bbox" in kw:
        bbox = parse_bbox(kw["bbox"])
    fill = kw.get("fill", "fixed")
    if fill not in FILL_POLICIES:
        raise ParameterError(f"parameter fill={fill!r}: expected one of {', '.join(FILL_POLICIES)}")
    name = kind + (":" + ",".join(pos + [f"{k}={kw[k]}" for k in sorted(kw)]) if (pos or kw) else "")
    return BlockParams(
        source=source, bbox=bbox,
        altitude=parse_float("alt", kw["alt"], min_value=0.0, open_min=True) if "alt" in kw else DEFAULT_ALTITUDE,
        cell=parse_float("cell", kw["cell"], min_value=0.0, open_min=True) if "cell" in kw else None,
        storey=parse_float("storey", kw["storey"], min_value=0.0, open_min=True) if "storey" in kw else DEFAULT_STOREY,
        fill=fill,
        fill_height=(parse_float("height", kw["height"], min_value=0.0, open_min=True) if "height" in kw
                     else DEFAULT_FILL_HEIGHT),
        seed=parse_int("seed", kw["seed"], min_value=0) if "seed" in kw else 0,
        conservative=_parse_bool("conservative", kw["conservative"]) if "conservative" in kw else True,
        start=parse_cell("start", kw["start"]) if "start" in kw else None,
        goal=parse_cell("goal", kw["goal"]) if "goal" in kw else None,
        name=name,
    ).validated()


def _note(block: Block) -> str:
    m = block.world.metadata
    c = m["height_sources"]
    return (f"{m['buildings']} buildings ({c['height']} height, {c['levels']} levels, {c['fill']} filled: "
            f"{m['height_policy']['fill']}), {m['buildings_cut']} above {m['altitude_m']:g} m; "
            f"{block.world.shape[0]}x{block.world.shape[1]} cells of {m['cell_size_m']:g} m; {ATTRIBUTION}")


def london_world() -> World:
    """The built-in ``london`` world (see the module docstring)."""
    return build_block(BlockParams()).world


def _family(kind: str):
    def builder(pos: list[str], kw: dict[str, str]) -> Resolved:
        block = build_block(params_from_spec(kind, pos, kw))
        return Resolved(block.world, _note(block))
    return builder


register_world("london", london_world,
               "City of London block by Bank (OSM footprints), cut at 20 m; start top-left, goal bottom-right")
register_family("london", _family("london"),
                "OSM City of London block: bbox=LON0:LAT0:LON1:LAT1,alt=,cell=,storey=,fill=fixed|sample,height=,seed=")
register_family("geojson", _family("geojson"),
                "building footprints from a GeoJSON file: geojson:PATH,bbox=LON0:LAT0:LON1:LAT1,alt=,cell=,fill=...")
