"""Building footprints from GeoJSON: loading, OSM height attributes, projection to local metres.

The loader reads a GeoJSON ``FeatureCollection`` (or a single ``Feature``) of ``Polygon`` and
``MultiPolygon`` geometries in WGS84 lon/lat; holes are kept. Height attributes follow the OSM
conventions: ``height`` (metres; ``"12"``, ``"12.5 m"``, ``"40ft"`` are understood) and
``building:levels`` / ``building_levels`` (storeys). A value that is present but cannot be read
(``"tall"``, ``"5;6"``, a negative number) is treated as missing and counted, never fatal; a
malformed *file* (bad JSON, no features, bad coordinates) raises :class:`FileFormatError` naming
the file and, where known, the line and the feature index.

Projection: WGS84 geodetic → ECEF → local east/north tangent plane (ENU) about a centre point.
For a block a few hundred metres across the tangent plane differs from the ellipsoid surface by
micrometres horizontally, far below a metre, with no projection library needed.
"""
from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from .errors import FileFormatError, ParameterError

#: WGS84 ellipsoid.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

_FT = 0.3048
_HEIGHT_RE = re.compile(r"^\s*([0-9]+(?:[.,][0-9]+)?|\.[0-9]+)\s*(m|metres|meters|metre|meter|ft|feet|foot|')?\s*$",
                        re.IGNORECASE)
LEVEL_KEYS = ("building:levels", "building_levels")


@dataclass(frozen=True)
class Footprint:
    """One building as read from the file: its lon/lat geometry and its raw height attributes."""

    index: int                       #: feature index in the file (0-based)
    osm_id: Any                      #: the feature's ``id`` property (or top-level id), may be None
    name: str | None
    geometry: Polygon | MultiPolygon  #: lon/lat (x = lon, y = lat)
    height: float | None             #: parsed ``height`` in metres, None when absent or unreadable
    levels: float | None             #: parsed storeys, None when absent or unreadable
    height_invalid: bool             #: ``height`` was present but unreadable
    levels_invalid: bool             #: a levels attribute was present but unreadable


def parse_height(value: Any) -> float | None:
    """Metres from an OSM ``height`` value (number, ``"12"``, ``"12.5 m"``, ``"40ft"``); None if unreadable or ≤ 0."""
    if value is None or isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        v = float(value)
    elif isinstance(value, str):
        m = _HEIGHT_RE.match(value)
        if not m:
            return None
        v = float(m.group(1).replace(",", "."))
        unit = (m.group(2) or "m").lower()
        if unit in ("ft", "feet", "foot", "'"):
            v *= _FT
    else:
        return None
    return v if math.isfinite(v) and v > 0 else None


def parse_levels(value: Any) -> float | None:
    """Storeys from an OSM ``building:levels`` value (``"7"``, ``7``, ``"0.5"``); None if unreadable or ≤ 0."""
    if value is None or isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        v = float(value)
    elif isinstance(value, str):
        try:
            v = float(value.strip().replace(",", "."))
        except ValueError:
            return None
    else:
        return None
    return v if math.isfinite(v) and v > 0 else None


def _feature_lines(text: str) -> list[int]:
    """1-based line of each ``"Feature"`` occurrence in the raw text (to name lines in errors)."""
    lines = []
    for m in re.finditer(r'"type"\s*:\s*"Feature"', text):
        lines.append(text.count("\n", 0, m.start()) + 1)
    return lines


def _ring(coords: Any) -> np.ndarray:
    arr = np.asarray(coords, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 2 or arr.shape[0] < 3:
        raise ValueError(f"a ring needs at least 3 [lon, lat] positions, got {np.shape(coords)}")
    arr = arr[:, :2]
    if not np.isfinite(arr).all():
        raise ValueError("a ring has a non-finite coordinate")
    if (np.abs(arr[:, 0]) > 180).any() or (np.abs(arr[:, 1]) > 90).any():
        raise ValueError("a coordinate is outside lon [-180, 180] / lat [-90, 90]")
    return arr


def _polygon(rings: Any) -> Polygon:
    if not isinstance(rings, list) or not rings:
        raise ValueError("a Polygon needs a non-empty list of rings")
    shell = _ring(rings[0])
    holes = [_ring(r) for r in rings[1:]]
    return Polygon(shell, holes)


def _geometry(geom: Any) -> Polygon | MultiPolygon:
    if not isinstance(geom, dict):
        raise ValueError("missing or non-object 'geometry'")
    kind = geom.get("type")
    coords = geom.get("coordinates")
    try:
        if kind == "Polygon":
            g: Polygon | MultiPolygon = _polygon(coords)
        elif kind == "MultiPolygon":
            if not isinstance(coords, list) or not coords:
                raise ValueError("a MultiPolygon needs a non-empty list of polygons")
            g = MultiPolygon([_polygon(p) for p in coords])
        else:
            raise ValueError(f"geometry type {kind!r} is not a building footprint (expected Polygon or MultiPolygon)")
    except (TypeError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    if not g.is_valid:  # self-touching rings are common in OSM; make_valid keeps the area
        g = shapely.make_valid(g)
        polys = [p for p in getattr(g, "geoms", [g]) if isinstance(p, (Polygon, MultiPolygon))]
        g = shapely.union_all(polys) if polys else Polygon()
        if isinstance(g, shapely.GeometryCollection):
            g = MultiPolygon([p for p in g.geoms if isinstance(p, Polygon)])
    return g


def load_geojson(path: str | Path) -> list[Footprint]:
    """Read building footprints from a GeoJSON file; raises :class:`FileFormatError` on a malformed file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileFormatError(path, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(path, None, f"cannot read: {exc}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(path, exc.lineno, f"not valid JSON: {exc.msg} (column {exc.colno})") from None
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        features = [doc]
    elif isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise FileFormatError(path, None, "FeatureCollection has no 'features' list")
    else:
        raise FileFormatError(path, 1, "not a GeoJSON FeatureCollection or Feature (top-level 'type' missing or wrong)")
    if not features:
        raise FileFormatError(path, None, "the FeatureCollection has no features")
    lines: list[int] | None = None
    out: list[Footprint] = []
    for i, feat in enumerate(features):
        try:
            if not isinstance(feat, dict) or feat.get("type") != "Feature":
                raise ValueError("not a GeoJSON Feature object")
            geom = _geometry(feat.get("geometry"))
            props = feat.get("properties") or {}
            if not isinstance(props, dict):
                raise ValueError("'properties' is not an object")
        except ValueError as exc:
            if lines is None:
                lines = _feature_lines(text)
            line = lines[i] if lines is not None and len(lines) == len(features) else None
            raise FileFormatError(path, line, f"feature {i}: {exc}") from None
        if geom.is_empty:
            continue
        raw_h = props.get("height")
        raw_l = next((props[k] for k in LEVEL_KEYS if props.get(k) is not None), None)
        h = parse_height(raw_h)
        lv = parse_levels(raw_l)
        name = props.get("name")
        out.append(Footprint(index=i, osm_id=props.get("id", feat.get("id")),
                             name=None if name is None else str(name), geometry=geom,
                             height=h, levels=lv,
                             height_invalid=raw_h is not None and h is None,
                             levels_invalid=raw_l is not None and lv is None))
    if not out:
        raise FileFormatError(path, None, "no non-empty building footprints in the file")
    return out


@dataclass(frozen=True)
class LocalProjection:
    """WGS84 lon/lat (degrees) ↔ local east/north metres on the tangent plane at (lon0, lat0)."""

    lon0: float
    lat0: float

    def _ecef(self, lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
        lam, phi = np.radians(lon), np.radians(lat)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * np.sin(phi) ** 2)
        return np.stack([n * np.cos(phi) * np.cos(lam), n * np.cos(phi) * np.sin(lam),
                         n * (1.0 - WGS84_E2) * np.sin(phi)], axis=-1)

    def _basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lam, phi = math.radians(self.lon0), math.radians(self.lat0)
        east = np.array([-math.sin(lam), math.cos(lam), 0.0])
        north = np.array([-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam), math.cos(phi)])
        up = np.array([math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)])
        return east, north, up

    def forward(self, lon: Any, lat: Any) -> tuple[np.ndarray, np.ndarray]:
        """(east, north) metres of lon/lat degrees (arrays broadcast)."""
        lon, lat = np.broadcast_arrays(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        d = self._ecef(lon, lat) - self._ecef(np.array(self.lon0), np.array(self.lat0))
        east, north, _ = self._basis()
        return d @ east, d @ north

    def inverse(self, x: Any, y: Any, iterations: int = 4) -> tuple[np.ndarray, np.ndarray]:
        """lon/lat degrees of local (east, north) metres (Newton iteration on :meth:`forward`)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        phi0 = math.radians(self.lat0)
        m = WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * math.sin(phi0) ** 2) ** 1.5
        n = WGS84_A / math.sqrt(1 - WGS84_E2 * math.sin(phi0) ** 2)
        lon = self.lon0 + np.degrees(x / (n * math.cos(phi0)))
        lat = self.lat0 + np.degrees(y / m)
        for _ in range(iterations):
            fx, fy = self.forward(lon, lat)
            lon = lon + np.degrees((x - fx) / (n * np.cos(np.radians(lat))))
            lat = lat + np.degrees((y - fy) / m)
        return lon, lat

    def geometry(self, geom: Polygon | MultiPolygon) -> Polygon | MultiPolygon:
        """A lon/lat shapely geometry in local metres (x east, y north)."""
        def fn(coords: np.ndarray) -> np.ndarray:
            e, n = self.forward(coords[:, 0], coords[:, 1])
            return np.column_stack([e, n])
        return shapely.transform(geom, fn)


def bbox_of(footprints: Sequence[Footprint]) -> tuple[float, float, float, float]:
    """(lon0, lat0, lon1, lat1) covering every footprint."""
    b = shapely.total_bounds([f.geometry for f in footprints])
    return (float(b[0]), float(b[1]), float(b[2]), float(b[3]))


def check_bbox(bbox: Sequence[float]) -> tuple[float, float, float, float]:
    """Validate a (lon0, lat0, lon1, lat1) box: finite, in range, lon0 < lon1, lat0 < lat1."""
    if len(bbox) != 4:
        raise ParameterError(f"bbox needs 4 numbers LON0:LAT0:LON1:LAT1, got {len(bbox)}")
    lon0, lat0, lon1, lat1 = (float(v) for v in bbox)
    if not all(math.isfinite(v) for v in (lon0, lat0, lon1, lat1)):
        raise ParameterError(f"bbox {bbox!r}: values must be finite")
    if not (-180 <= lon0 < lon1 <= 180 and -90 <= lat0 < lat1 <= 90):
        raise ParameterError(f"bbox {lon0}:{lat0}:{lon1}:{lat1}: need -180 <= LON0 < LON1 <= 180 and -90 <= LAT0 < LAT1 <= 90")
    return (lon0, lat0, lon1, lat1)


#: Fill policies for buildings with neither a readable height nor readable levels.
FILL_POLICIES = ("fixed", "sample")


def resolve_heights(footprints: Sequence[Footprint], *, storey_m: float = 3.5, fill: str = "fixed",
                    default_height: float = 25.0, seed: int = 0) -> tuple[np.ndarray, list[str]]:
    """Height in metres and its source (``height``, ``levels``, ``fill``) for every footprint.

    ``height`` wins, else ``levels × storey_m``, else the fill policy: ``fixed`` gives
    ``default_height``; ``sample`` draws, with ``seed``, from the heights known in ``footprints``
    (one draw per building in file order, so a building keeps its height whatever block is cut).
    """
    if fill not in FILL_POLICIES:
        raise ParameterError(f"fill={fill!r}: expected one of {', '.join(FILL_POLICIES)}")
    if not (math.isfinite(storey_m) and storey_m > 0):
        raise ParameterError(f"storey height {storey_m!r} must be a positive number of metres")
    if not (math.isfinite(default_height) and default_height > 0):
        raise ParameterError(f"default height {default_height!r} must be a positive number of metres")
    n = len(footprints)
    heights = np.full(n, np.nan)
    sources = ["fill"] * n
    for i, f in enumerate(footprints):
        if f.height is not None:
            heights[i], sources[i] = f.height, "height"
        elif f.levels is not None:
            heights[i], sources[i] = f.levels * storey_m, "levels"
    missing = np.isnan(heights)
    if missing.any():
        if fill == "fixed":
            heights[missing] = default_height
        else:
            known = heights[~missing]
            if known.size == 0:
                raise ParameterError("fill=sample: no building in the file has a known height to sample from; use fill=fixed")
            rng = np.random.default_rng(seed)
            heights[missing] = rng.choice(known, size=int(missing.sum()), replace=True)
    return heights, sources
