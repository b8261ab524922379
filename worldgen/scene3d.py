"""3D building scenes (trimesh), their cross-section at a flight altitude, rasterisation, FCL objects.

Buildings are vertical prisms: a footprint (shapely polygon, holes kept) extruded from the ground
(z = 0) to its height. The footprint is triangulated with GEOS's constrained Delaunay
triangulation (``shapely.constrained_delaunay_triangles``) and extruded with
``trimesh.creation.extrude_triangulation``; this is what ``trimesh.creation.extrude_polygon``
does, without needing one of its optional triangulation engines (none is installed).

Raster rules (documented, checked cell by cell in the tests), on a grid of ``cell``-metre squares
whose row 0 is the top edge (continuous frame: x right, y down, metres):

- ``conservative=False`` (default): a cell is an obstacle when its centre lies in a polygon
  (boundary included).
- ``conservative=True``: a cell is an obstacle when its square overlaps a polygon with positive
  area (any cell a building touches, beyond a shared edge or corner).

Both are exact GEOS predicates, vectorised over all cells (``shapely.intersects_xy`` and an
``STRtree`` query). OpenCV's ``fillPoly`` rounds polygon edges to the nearest pixel and also draws
the outline, which gives neither rule exactly, so it is not used for the grid itself.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import shapely
import trimesh
from shapely.geometry import MultiPolygon, Polygon

from .errors import ParameterError


def _parts(geom: Polygon | MultiPolygon) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


def triangulate(poly: Polygon) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V,2), faces (F,3) counter-clockwise) of a polygon with holes, no Steiner points."""
    tris = shapely.constrained_delaunay_triangles(poly)
    geoms = np.asarray(shapely.get_parts(tris))
    if len(geoms) == 0:
        return np.zeros((0, 2)), np.zeros((0, 3), dtype=np.int64)
    pts = shapely.get_coordinates(shapely.get_exterior_ring(geoms)).reshape(len(geoms), 4, 2)[:, :3]
    verts, inv = np.unique(pts.reshape(-1, 2), axis=0, return_inverse=True)
    faces = inv.reshape(-1, 3)
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    faces = faces[cross != 0]
    flip = cross[cross != 0] < 0
    faces[flip] = faces[flip][:, ::-1]
    return verts, faces


def extrude(geom: Polygon | MultiPolygon, height: float, z0: float = 0.0) -> trimesh.Trimesh:
    """A watertight prism of ``geom`` from ``z0`` to ``z0 + height``."""
    meshes = []
    for part in _parts(geom):
        verts, faces = triangulate(part)
        if len(faces):
            m = trimesh.creation.extrude_triangulation(verts, faces, height)
            if z0:
                m.apply_translation([0.0, 0.0, z0])
            meshes.append(m)
    if not meshes:
        return trimesh.Trimesh()
    return meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)


def build_meshes(footprints: Sequence[Polygon | MultiPolygon], heights: Sequence[float]) -> list[trimesh.Trimesh]:
    """One extruded prism per building."""
    return [extrude(g, float(h)) for g, h in zip(footprints, heights)]


def build_scene(meshes: Sequence[trimesh.Trimesh], names: Sequence[str] | None = None,
                metadata: dict | None = None) -> trimesh.Scene:
    """A trimesh scene holding each building as its own named node."""
    scene = trimesh.Scene()
    for i, m in enumerate(meshes):
        if len(m.faces):
            scene.add_geometry(m, geom_name=names[i] if names else f"building_{i}")
    if metadata:
        scene.metadata.update(metadata)
    return scene


def section_meshes(meshes: Sequence[trimesh.Trimesh], altitude: float) -> list[Polygon | MultiPolygon | None]:
    """Cross-section of each mesh with the plane z = ``altitude`` as shapely geometry (None: no cut).

    A building whose top is at or below the altitude is not cut (the UAV flies over a roof at
    exactly its altitude); this matches :func:`footprint_cut`.
    """
    to_2d = np.eye(4)
    to_2d[2, 3] = -altitude
    out: list[Polygon | MultiPolygon | None] = []
    for m in meshes:
        if len(m.faces) == 0 or m.bounds[1, 2] <= altitude or m.bounds[0, 2] > altitude:
            out.append(None)
            continue
        sec = m.section(plane_origin=[0.0, 0.0, altitude], plane_normal=[0.0, 0.0, 1.0])
        if sec is None:
            out.append(None)
            continue
        planar, _ = sec.to_2D(to_2D=to_2d)
        # Closed loops combined by the even-odd rule: a loop inside another is a hole (a courtyard).
        # (trimesh's polygons_full would do the nesting too but needs the optional rtree package.)
        g: Polygon | MultiPolygon = Polygon()
        for loop in planar.polygons_closed:
            if loop is not None and not loop.is_empty:
                g = g.symmetric_difference(shapely.make_valid(loop))
        g = shapely.union_all([p for p in _parts(g)]) if not g.is_empty else g
        out.append(g if not g.is_empty else None)
    return out


def footprint_cut(footprints: Sequence[Polygon | MultiPolygon], heights: Sequence[float],
                  altitude: float) -> list[Polygon | MultiPolygon | None]:
    """The cut without a mesh: each footprint whose building is taller than ``altitude``, else None."""
    return [g if h > altitude and not g.is_empty else None for g, h in zip(footprints, heights)]


def rasterise(polygons: Iterable[Polygon | MultiPolygon | None], shape: tuple[int, int], cell: float,
              conservative: bool = False) -> np.ndarray:
    """Boolean occupancy grid of ``polygons`` (continuous frame, metres); see the module's raster rules."""
    if not (np.isfinite(cell) and cell > 0):
        raise ParameterError(f"cell size {cell!r} must be a positive number of metres")
    rows, cols = shape
    occ = np.zeros((rows, cols), dtype=bool)
    geoms = [g for g in polygons if g is not None and not g.is_empty]
    if not geoms:
        return occ
    if not conservative:
        union = shapely.union_all(geoms)
        shapely.prepare(union)
        minx, miny, maxx, maxy = union.bounds
        c0 = max(0, int(np.floor(minx / cell - 0.5)))
        c1 = min(cols, int(np.ceil(maxx / cell + 0.5)))
        r0 = max(0, int(np.floor(miny / cell - 0.5)))
        r1 = min(rows, int(np.ceil(maxy / cell + 0.5)))
        if c1 <= c0 or r1 <= r0:
            return occ
        xs = (np.arange(c0, c1) + 0.5) * cell
        ys = (np.arange(r0, r1) + 0.5) * cell
        xx, yy = np.meshgrid(xs, ys)
        occ[r0:r1, c0:c1] = shapely.intersects_xy(union, xx.ravel(), yy.ravel()).reshape(xx.shape)
        return occ
    tree = shapely.STRtree(geoms)
    rr, cc = np.mgrid[0:rows, 0:cols]
    rr, cc = rr.ravel(), cc.ravel()
    boxes = shapely.box(cc * cell, rr * cell, (cc + 1) * cell, (rr + 1) * cell)
    hit = tree.query(boxes, predicate="intersects")
    if hit.shape[1] == 0:
        return occ
    touch_only = shapely.touches(boxes[hit[0]], np.asarray(geoms, dtype=object)[hit[1]])
    idx = hit[0][~touch_only]
    occ.ravel()[idx] = True
    return occ


def polygons_to_fcl(polygons: Iterable[Polygon | MultiPolygon | None], z_min: float = 0.0,
                    z_max: float = 1.0) -> list:
    """FCL collision objects of the polygons extruded over [z_min, z_max]: one solid convex
    triangular prism (``fcl.Convex``) per triangle of each polygon's constrained Delaunay
    triangulation. Solid convex pieces (not a triangle-mesh ``BVHModel``) so that a shape lying
    wholly inside a building collides: FCL tests a BVH mesh by its surface only.

    For planar planning, query with a shape centred between ``z_min`` and ``z_max`` (e.g. an
    ``fcl.Cylinder`` of the UAV's radius). Returns a list of ``fcl.CollisionObject``.
    """
    import fcl

    if not z_max > z_min:
        raise ParameterError(f"FCL prism needs z_max > z_min, got [{z_min}, {z_max}]")
    # Prism faces over vertices 0-2 (bottom, counter-clockwise) and 3-5 (top), outward normals.
    faces = np.array([3, 0, 2, 1, 3, 3, 4, 5, 4, 0, 1, 4, 3, 4, 1, 2, 5, 4, 4, 2, 0, 3, 5], dtype=np.int32)
    objs = []
    for g in polygons:
        if g is None or g.is_empty:
            continue
        for part in _parts(g):
            verts, tris = triangulate(part)
            for tri in verts[tris]:
                v = np.vstack([np.column_stack([tri, np.full(3, z_min)]), np.column_stack([tri, np.full(3, z_max)])])
                objs.append(fcl.CollisionObject(fcl.Convex(v, 5, faces), fcl.Transform()))
    return objs


def fcl_manager(objects: Sequence) -> "object":
    """A set-up ``fcl.DynamicAABBTreeCollisionManager`` over ``objects`` for broad-phase queries."""
    import fcl

    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(list(objects))
    manager.setup()
    return manager


Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])
"""(east, north, up) → (x, y, z) with y up, the glTF convention: x east, y up, z south."""


def export_mesh(scene: trimesh.Scene, path: str | Path, comment: str = "") -> Path:
    """Write ``scene`` to ``.glb`` (y-up, glTF convention; ``comment`` in the scene extras),
    ``.obj`` (``comment`` in the header) or ``.ply`` (z-up; ``comment`` as a header comment)."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".glb", ".obj", ".ply"):
        raise ParameterError(f"mesh export: unsupported extension {ext!r} (use .glb, .obj or .ply)")
    path.parent.mkdir(parents=True, exist_ok=True)
    if ext == ".glb":
        sc = scene.copy()
        sc.apply_transform(Y_UP)
        if comment:
            sc.metadata["attribution"] = comment
        data = sc.export(file_type="glb")
        path.write_bytes(data)
        return path
    mesh = scene.to_mesh() if hasattr(scene, "to_mesh") else trimesh.util.concatenate(scene.dump())
    if ext == ".obj":
        text = trimesh.exchange.obj.export_obj(mesh, include_color=False, include_texture=False,
                                               header=comment.replace("\n", " ") or None)
        path.write_text(text)
        return path
    data = trimesh.exchange.ply.export_ply(mesh, encoding="binary")
    if comment:  # PLY header comment lines go right after the 'format' line
        head, sep, rest = data.partition(b"\nend_header\n")
        lines = head.split(b"\n")
        lines.insert(2, b"comment " + comment.replace("\n", " ").encode("utf-8"))
        data = b"\n".join(lines) + sep + rest
    path.write_bytes(data)
    return path
