"""The London block: GeoJSON loading, heights, projection, mesh cut, raster, worlds, cache, export."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon, box

from worldgen.errors import FileFormatError, ParameterError
from worldgen.footprints import WGS84_A, WGS84_E2, LocalProjection, load_geojson, parse_height, parse_levels
from worldgen.grid import components, is_reachable
from worldgen import london, scene3d
from worldgen.london import BlockParams, build_block, clear_memo
from worldgen.registry import resolve


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TRAPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


# ----------------------------------------------------------------------------- projection

def test_projection_known_distances() -> None:
    lat = 51.514
    proj = LocalProjection(-0.087, lat)
    # Meridian radius of curvature M and prime vertical N (WGS84), the textbook formulas.
    s2 = math.sin(math.radians(lat)) ** 2
    m = WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * s2) ** 1.5
    n = WGS84_A / math.sqrt(1 - WGS84_E2 * s2)
    e, nn = proj.forward([-0.087, -0.087], [lat - 0.0005, lat + 0.0005])
    assert abs((nn[1] - nn[0]) - m * math.radians(0.001)) < 0.01  # ≈ 111.25 m
    assert abs((nn[1] - nn[0]) - 111.25) < 0.05
    assert abs(e[1] - e[0]) < 1e-6
    e, nn = proj.forward([-0.0905, -0.0835], [lat, lat])
    assert abs((e[1] - e[0]) - n * math.cos(math.radians(lat)) * math.radians(0.007)) < 0.01  # ≈ 486 m
    assert abs(e[1] - e[0] - 111.32 * 7 * math.cos(math.radians(lat))) < 1.0
    x, y = proj.forward(-0.087, lat)
    assert abs(float(x)) < 1e-9 and abs(float(y)) < 1e-9
    lon, la = proj.inverse(np.array([-240.0, 250.0]), np.array([270.0, -280.0]))
    x, y = proj.forward(lon, la)
    np.testing.assert_allclose(x, [-240.0, 250.0], atol=1e-6)
    np.testing.assert_allclose(y, [270.0, -280.0], atol=1e-6)


def test_parse_heights_and_levels() -> None:
    assert parse_height("12") == 12.0
    assert parse_height("12.5 m") == 12.5
    assert parse_height("180m") == 180.0
    assert parse_height("30ft") == pytest.approx(9.144)
    assert parse_height(40) == 40.0
    assert parse_height("12,5") == 12.5
    for bad in ("tall", "5;6", "-3", "0", "", None, True, [], "nan"):
        assert parse_height(bad) is None
    assert parse_levels("7") == 7.0 and parse_levels("0.5") == 0.5 and parse_levels(3) == 3.0
    for bad in ("x", "5;6", "-1", "0", None):
        assert parse_levels(bad) is None


# ----------------------------------------------------------------------------- synthetic block

BBOX = (-0.0905, 51.5115, -0.0885, 51.5125)
CELL = 2.0


def _frame() -> tuple[LocalProjection, float, float]:
    """The projection and the continuous frame's origin (east, north) the builder will use."""
    lon0, lat0, lon1, lat1 = BBOX
    proj = LocalProjection(0.5 * (lon0 + lon1), 0.5 * (lat0 + lat1))
    e, _ = proj.forward([lon0, lon1], [proj.lat0, proj.lat0])
    _, n = proj.forward([proj.lon0, proj.lon0], [lat0, lat1])
    return proj, float(e[0]), float(n[1])


def _ring_ll(ring_xy: list[tuple[float, float]]) -> list[list[float]]:
    """A ring in continuous-frame metres → [lon, lat] positions."""
    proj, e0, n0 = _frame()
    a = np.asarray(ring_xy, dtype=float)
    lon, lat = proj.inverse(a[:, 0] + e0, n0 - a[:, 1])
    out = np.column_stack([lon, lat]).tolist()
    return out + [out[0]]


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _feature(rings: list, props: dict, multi: bool = False) -> dict:
    if multi:
        geom = {"type": "MultiPolygon", "coordinates": [[_ring_ll(r) for r in poly] for poly in rings]}
    else:
        geom = {"type": "Polygon", "coordinates": [_ring_ll(r) for r in rings]}
    return {"type": "Feature", "geometry": geom, "properties": props}


# Buildings (continuous frame metres, cell 2 m, so cell (r, c) has its centre at (2c+1, 2r+1)).
# Every edge lies 0.3 m past a cell boundary and 0.7 m short of the next centre, so the two raster
# rules differ by one ring of cells and nothing is ambiguous.
SYNTH = [
    # A: 30 m by "height"; cells rows 1-3, cols 2-4 (centre rule).
    _feature([_rect(3.7, 1.7, 10.3, 8.3)], {"id": "A", "height": "30 m"}),
    # B: 4 levels -> 14 m, below 20 m, never cut.
    _feature([_rect(15.7, 1.7, 20.3, 6.3)], {"id": "B", "building:levels": "4"}),
    # C: no height -> fill.
    _feature([_rect(25.7, 1.7, 30.3, 4.3)], {"id": "C"}),
    # D: unreadable height, 10 levels -> 35 m (source: levels; one invalid height value).
    _feature([_rect(3.7, 13.7, 8.3, 16.3)], {"id": "D", "height": "tall", "building_levels": "10"}),
    # E: MultiPolygon of a 40 m courtyard block (ring with a hole) and a small square.
    _feature([[_rect(15.7, 11.7, 26.3, 22.3), _rect(18.3, 14.3, 23.7, 19.7)], [[*_rect(29.7, 19.7, 32.3, 22.3)]]],
             {"id": "E", "height": 40}, multi=True),
]


@pytest.fixture()
def synth_file(tmp_path: Path) -> Path:
    p = tmp_path / "synth.geojson"
    p.write_text(json.dumps({"type": "FeatureCollection", "features": SYNTH}, indent=1))
    return p


def _block(path: Path, **kw) -> london.Block:
    clear_memo()
    return build_block(BlockParams(source=str(path), bbox=BBOX, cell=CELL, name="synth", **kw), use_cache=False)


def test_synthetic_cut_and_raster_cell_by_cell(synth_file: Path) -> None:
    b = _block(synth_file, conservative=False)
    w = b.world
    occ = w.occ
    # Centre rule, by hand.
    exp = np.zeros_like(occ)
    exp[1:4, 2:5] = True          # A
    exp[1:2, 13:15] = True        # C (fill 25 m > 20 m)
    exp[7:8, 2:4] = True          # D
    exp[6:11, 8:13] = True        # E outer ring ...
    exp[7:10, 9:12] = False       # ... minus the courtyard (centres 19, 21, 23 / 15, 17, 19)
    exp[10:11, 15:16] = True      # E's small square
    assert np.array_equal(occ, exp), np.argwhere(occ != exp)
    # Conservative rule, by hand: one more ring of cells around every edge (holes shrink).
    b2 = _block(synth_file, conservative=True)
    exp2 = np.zeros_like(occ)
    exp2[0:5, 1:6] = True
    exp2[0:3, 12:16] = True
    exp2[6:9, 1:5] = True
    exp2[5:12, 7:14] = True
    exp2[8:9, 10:11] = False      # the only cell wholly inside the courtyard: [20,22)x[16,18)
    exp2[9:12, 14:17] = True
    assert np.array_equal(b2.world.occ, exp2), np.argwhere(b2.world.occ != exp2)
    assert w.cell_size == CELL and w.altitude == 20.0


def test_conservative_raster_matches_box_overlap_reference(synth_file: Path) -> None:
    b = _block(synth_file, conservative=True)
    rows, cols = b.world.shape
    union = shapely.union_all(b.cut)
    ref = np.array([[union.intersection(box(c * CELL, r * CELL, (c + 1) * CELL, (r + 1) * CELL)).area > 1e-9
                     for c in range(cols)] for r in range(rows)])
    assert np.array_equal(b.world.occ, ref)


def test_height_sources_counted(synth_file: Path) -> None:
    m = _block(synth_file).world.metadata
    assert m["height_sources"] == {"height": 2, "levels": 2, "fill": 1}
    assert m["invalid_height_values"] == {"height": 1, "levels": 0}
    assert m["buildings"] == 5 and m["buildings_cut"] == 4
    assert m["attribution"] == "© OpenStreetMap contributors (ODbL)"
    heights = dict(zip(_block(synth_file).ids, _block(synth_file).heights))
    assert heights == {"A": 30.0, "B": 14.0, "C": 25.0, "D": 35.0, "E": 40.0}


def test_fill_policies(synth_file: Path) -> None:
    low = _block(synth_file, fill_height=10.0)
    assert not low.world.occ[1, 13:15].any()  # C at 10 m is under the UAV
    s1 = _block(synth_file, fill="sample", seed=1)
    s2 = _block(synth_file, fill="sample", seed=1)
    assert s1.heights.tolist() == s2.heights.tolist()
    known = {30.0, 14.0, 35.0, 40.0}
    assert s1.heights[s1.ids.index("C")] in known
    draws = {float(_block(synth_file, fill="sample", seed=s).heights[2]) for s in range(12)}
    assert len(draws) > 1 and draws <= known


def test_mesh_cut_equals_footprint_filter_synthetic(synth_file: Path) -> None:
    b = _block(synth_file)
    for alt in (5.0, 20.0, 30.0, 35.0, 39.9):
        mesh = scene3d.section_meshes(b.meshes(), alt)
        foot = scene3d.footprint_cut(b.footprints, b.heights, alt)
        for m, f in zip(mesh, foot):
            assert (m is None) == (f is None)
            if m is not None:
                assert m.symmetric_difference(f).area < 1e-6 * f.area


def test_altitude_above_all_buildings_gives_empty_map(synth_file: Path) -> None:
    b = _block(synth_file, altitude=40.0)  # E is exactly 40 m: flying at its roof is allowed
    assert not b.world.occ.any() and b.cut == []
    assert b.world.start == (0, 0)


# ----------------------------------------------------------------------------- malformed files

@pytest.mark.parametrize("text, line, words", [
    ('{"type": "FeatureCollection", "features": [\n  {"type": "Feature",,}\n]}', 2, "not valid JSON"),
    ('{"type": "FeatureCollection"}', None, "no 'features'"),
    ('{"type": "FeatureCollection", "features": []}', None, "no features"),
    ('[1, 2]', 1, "not a GeoJSON"),
    ('{"type": "FeatureCollection", "features": [\n{"type": "Feature", "properties": {},\n "geometry": '
     '{"type": "Polygon", "coordinates": [[[0, 51], [0.001, 51], [0.001, 51.001], [0, 51]]]}},\n'
     '{"type": "Feature", "properties": {},\n "geometry": {"type": "Polygon", "coordinates": [[[0, 51], ["a", 51]]]}}\n]}',
     4, "feature 1"),
    ('{"type": "FeatureCollection", "features": [\n{"type": "Feature", "properties": {}, "geometry": '
     '{"type": "Polygon", "coordinates": [[[0, 951], [1, 51], [1, 52], [0, 951]]]}}]}', 2, "outside"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": '
     '{"type": "Point", "coordinates": [0, 51]}}]}', 1, "Point"),
    ('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}}]}', 1, "geometry"),
])
def test_malformed_geojson_raises_file_format_error(tmp_path: Path, text: str, line: int | None, words: str) -> None:
    p = tmp_path / "bad.geojson"
    p.write_text(text)
    with pytest.raises(FileFormatError) as ei:
        load_geojson(p)
    assert ei.value.path == str(p) and ei.value.line == line and words in str(ei.value)
    with pytest.raises(FileFormatError):
        resolve(f"geojson:{p}")


def test_bad_parameters() -> None:
    for spec in ("london:bbox=1:2:3", "london:alt=0", "london:fill=guess", "london:colour=red",
                 "london:bbox=-0.08:51.5:-0.09:51.6", "london:conservative=maybe", "london:extra",
                 "london:start=1:1"):
        with pytest.raises(ParameterError):
            resolve(spec)
    with pytest.raises(FileFormatError, match="not found"):
        resolve("geojson:/no/such/file.geojson")


# ----------------------------------------------------------------------------- the real block

@pytest.fixture(scope="module")
def real_block() -> london.Block:
    clear_memo()
    return build_block(BlockParams())


def test_london_world_reachable_with_corner_endpoints(real_block: london.Block) -> None:
    w = resolve("london").world
    assert np.array_equal(w.occ, real_block.world.occ)
    h, wd = w.shape
    assert is_reachable(w)
    # the conservative raster closes the streets nearest the corner: start (16, 0) of 140 x 122
    assert w.start[0] < h / 6 and w.start[1] < wd / 6
    assert w.goal[0] > 0.9 * h and w.goal[1] > 0.9 * wd
    # Plain reference: nearest cells to the corners among the largest region's well-clear cells.
    labels, _ = components(w.occ)
    main = labels == np.bincount(labels.ravel())[1:].argmax() + 1
    union = shapely.union_all(real_block.cut)
    best_s = best_g = None
    for r, c in zip(*np.nonzero(main)):
        if union.distance(shapely.Point((c + 0.5) * w.cell_size, (r + 0.5) * w.cell_size)) < 0.5 * w.cell_size:
            continue
        ds, dg = r * r + c * c, (h - 1 - r) ** 2 + (wd - 1 - c) ** 2
        if best_s is None or ds < best_s[0]:
            best_s = (ds, (r, c))
        if best_g is None or dg < best_g[0]:
            best_g = (dg, (r, c))
    assert w.start == best_s[1] and w.goal == best_g[1]
    # Dense buildings around the start: at least a third of the 21x21 cells around it are obstacles.
    r, c = w.start
    assert w.occ[max(0, r - 10):r + 11, max(0, c - 10):c + 11].mean() > 1 / 3
    m = w.metadata
    assert m["altitude_m"] == 20.0 and m["bbox"] == list(london.DEFAULT_BBOX)
    assert m["cell_size_m"] == 4.0 and m["attribution"] == london.ATTRIBUTION
    assert sum(m["height_sources"].values()) == m["buildings"] > 100


def test_mesh_cut_equals_footprint_filter_real_data() -> None:
    clear_memo()
    b = build_block(BlockParams(fill="sample", seed=3), use_cache=False)
    mesh = scene3d.section_meshes(b.meshes(), 20.0)
    foot = scene3d.footprint_cut(b.footprints, b.heights, 20.0)
    assert sum(f is not None for f in foot) > 10 and sum(f is None for f in foot) > 10
    for m, f in zip(mesh, foot):
        assert (m is None) == (f is None)
        if m is not None:
            assert m.symmetric_difference(f).area < 1e-6 * f.area
    frame = [b.enu_to_frame(f) for f in foot if f is not None]
    occ = scene3d.rasterise(frame, b.world.shape, b.world.cell_size, conservative=True)
    assert (occ != b.world.occ).sum() <= 2  # the world's polygons are snapped to 1 mm


def test_obstacle_polygons_and_fcl(real_block: london.Block) -> None:
    import fcl

    w = real_block.world
    polys = london.london_obstacle_polygons(w)
    assert len(polys) == len(real_block.cut) and all(isinstance(p, Polygon) for p in polys)
    assert np.array_equal(scene3d.rasterise(polys, w.shape, w.cell_size, conservative=True), w.occ)
    objs = london.london_fcl_objects(w)
    mgr = scene3d.fcl_manager(objs)
    req = fcl.CollisionRequest()

    def hits(cell: tuple[int, int]) -> bool:
        x, y = w.cell_to_xy(cell)
        o = fcl.CollisionObject(fcl.Sphere(0.1), fcl.Transform(np.array([x, y, 0.5])))
        d = fcl.CollisionData(request=req)
        mgr.collide(o, d, fcl.defaultCollisionCallback)
        return d.result.is_collision

    rng = np.random.default_rng(0)
    cells = [tuple(int(v) for v in c) for c in rng.integers(0, w.shape, size=(60, 2))]
    union = shapely.union_all(polys)
    for cell in cells:
        x, y = w.cell_to_xy(cell)
        assert hits(cell) == union.intersects(Point(x, y).buffer(0.1, quad_segs=32))
        assert not hits(cell) or bool(w.occ[cell])  # the conservative raster covers every building


def test_continuous_world_reads_the_polygons(real_block: london.Block) -> None:
    from worldgen.continuous import ContinuousWorld

    cw = ContinuousWorld.from_world(real_block.world)
    assert cw.point_free(*real_block.world.cell_to_xy(real_block.world.start))


def test_disk_cache_round_trip_and_corrupt_entry(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TRAPBENCH_CACHE", str(tmp_path))
    clear_memo()
    b1 = build_block(BlockParams(cell=5.0))
    files = list((tmp_path / "london").glob("*.npz"))
    assert len(files) == 1
    clear_memo()
    b2 = build_block(BlockParams(cell=5.0))
    assert np.array_equal(b1.world.occ, b2.world.occ) and b1.world.start == b2.world.start
    assert b1.world.metadata == b2.world.metadata and len(b2.cut) == len(b1.cut)
    data = bytearray(files[0].read_bytes())
    data[len(data) // 2] ^= 0xFF
    files[0].write_bytes(bytes(data))
    clear_memo()
    b3 = build_block(BlockParams(cell=5.0))
    assert np.array_equal(b3.world.occ, b1.world.occ)
    files[0].write_bytes(b"not a cache entry")
    clear_memo()
    b4 = build_block(BlockParams(cell=5.0))
    assert np.array_equal(b4.world.occ, b1.world.occ)
    p = BlockParams(cell=5.0).validated()
    key = london.cache_key(p, london._sha(p.source_path()))
    assert london._load_cache(files[0], key, p) is not None  # the damaged entry was rewritten


def test_family_names_and_bbox(synth_file: Path) -> None:
    r = resolve("london:bbox=-0.0905:51.5115:-0.0870:51.5140,alt=30,cell=3")
    w = r.world
    assert w.cell_size == 3.0 and w.altitude == 30.0 and w.metadata["bbox"] == [-0.0905, 51.5115, -0.087, 51.514]
    assert w.shape == (math.ceil(w.metadata["bbox_extent_m"][1] / 3), math.ceil(w.metadata["bbox_extent_m"][0] / 3))
    assert "OpenStreetMap" in r.note
    g = resolve(f"geojson:{synth_file},bbox={':'.join(map(str, BBOX))},cell=2").world
    assert g.metadata["source"]["file"] == "synth.geojson" and g.occ[2, 3]


def test_export_mesh_formats(synth_file: Path, tmp_path: Path) -> None:
    import trimesh

    b = _block(synth_file)
    for ext in ("glb", "obj", "ply"):
        out = scene3d.export_mesh(b.scene(), tmp_path / f"s.{ext}", london.ATTRIBUTION)
        m = trimesh.load(out, force="mesh")
        assert len(m.faces) > 0
        up = 1 if ext == "glb" else 2  # glTF is y-up
        assert m.bounds[1, up] == pytest.approx(40.0)
    assert b"OpenStreetMap" in (tmp_path / "s.ply").read_bytes()[:400]
    assert "OpenStreetMap" in (tmp_path / "s.obj").read_text()[:300]
    with pytest.raises(ParameterError):
        scene3d.export_mesh(b.scene(), tmp_path / "s.stl")


def test_pictures(tmp_path: Path, synth_file: Path) -> None:
    from worldgen.london_render import render_3d, render_side_by_side

    b = _block(synth_file)
    w = b.world
    p3 = render_3d(w, tmp_path / "a.png")
    ps = render_side_by_side(w, tmp_path / "b.png", [w.start, (0, 1), (0, 2)])
    for p in (p3, ps):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    with pytest.raises(ParameterError):
        render_side_by_side(w, tmp_path / "c.png", [(0, 0), (999, 0)])
