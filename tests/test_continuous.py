"""Continuous world: geometry, the three collision tests (exact, raster, FCL) against plain references."""
from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from baselines.astar import astar
from worldgen.continuous import (ContinuousWorld, FclChecker, GRID_PATH_MAX_RADIUS_CELLS, merge_rectangles,
                                 validate_trajectory)
from worldgen.errors import WorldError
from worldgen.planning import cells_to_trajectory
from worldgen.world import World


# ----------------------------------------------------------------------------- plain references

def ref_point_clearance(occ: np.ndarray, s: float, p: np.ndarray) -> float:
    """Distance from p to every obstacle square and to the frame, by brute force."""
    h, w = occ.shape
    best = min(p[0], w * s - p[0], p[1], h * s - p[1])
    for r, c in np.argwhere(occ):
        dx = max(c * s - p[0], 0.0, p[0] - (c + 1) * s)
        dy = max(r * s - p[1], 0.0, p[1] - (r + 1) * s)
        best = min(best, math.hypot(dx, dy))
    return max(best, 0.0)


def _seg_point(a: np.ndarray, b: np.ndarray, q: np.ndarray) -> float:
    d = b - a
    L2 = float(d @ d)
    t = 0.0 if L2 == 0 else min(max(float((q - a) @ d) / L2, 0.0), 1.0)
    return float(np.linalg.norm(a + t * d - q))


def _seg_hits_box(a: np.ndarray, b: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Liang-Barsky clipping of the segment against the closed box."""
    t0, t1 = 0.0, 1.0
    d = b - a
    for p, q in ((-d[0], a[0] - x0), (d[0], x1 - a[0]), (-d[1], a[1] - y0), (d[1], y1 - a[1])):
        if p == 0:
            if q < 0:
                return False
        else:
            t = q / p
            if p < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
            if t0 > t1:
                return False
    return True


def ref_segment_clearance(occ: np.ndarray, s: float, a: np.ndarray, b: np.ndarray) -> float:
    """Min distance from the segment to the obstacle squares (vertex-edge pairs) and the frame."""
    h, w = occ.shape
    best = min(min(a[0], w * s - a[0], a[1], h * s - a[1]), min(b[0], w * s - b[0], b[1], h * s - b[1]))
    for r, c in np.argwhere(occ):
        x0, y0, x1, y1 = c * s, r * s, (c + 1) * s, (r + 1) * s
        if _seg_hits_box(a, b, x0, y0, x1, y1):
            return 0.0
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        d = min(_seg_point(a, b, q) for q in corners)
        for e in (a, b):
            dx = max(x0 - e[0], 0.0, e[0] - x1)
            dy = max(y0 - e[1], 0.0, e[1] - y1)
            d = min(d, math.hypot(dx, dy))
        best = min(best, d)
    return max(best, 0.0)


def random_world(seed: int, shape=(14, 17), density=0.25, cell=1.5) -> World:
    rng = np.random.default_rng(seed)
    occ = rng.random(shape) < density
    occ[0, 0] = occ[-1, -1] = False
    return World(occ, (0, 0), (shape[0] - 1, shape[1] - 1), cell_size=cell, name=f"rand{seed}")


# ----------------------------------------------------------------------------- tests

@pytest.mark.parametrize("seed", range(5))
def test_merge_rectangles_is_an_exact_disjoint_cover(seed: int) -> None:
    occ = np.random.default_rng(seed).random((23, 31)) < 0.4
    rects = merge_rectangles(occ)
    cover = np.zeros(occ.shape, dtype=int)
    for r0, c0, r1, c1 in rects:
        assert r0 < r1 and c0 < c1
        cover[r0:r1, c0:c1] += 1
    assert np.array_equal(cover, occ.astype(int))
    assert len(rects) <= occ.sum()


def test_merge_rectangles_merges_blocks() -> None:
    occ = np.zeros((8, 8), dtype=bool)
    occ[1:4, 2:6] = True
    occ[6, :] = True
    assert sorted(merge_rectangles(occ).tolist()) == [[1, 2, 4, 6], [6, 0, 7, 8]]
    assert merge_rectangles(np.zeros((3, 3), dtype=bool)).shape == (0, 4)


@pytest.mark.parametrize("seed,radius_cells", [(0, 0.25), (1, 0.45), (2, 0.1)])
def test_exact_clearance_matches_brute_force(seed: int, radius_cells: float) -> None:
    world = random_world(seed)
    cw = ContinuousWorld.from_world(world, radius_cells=radius_cells)
    rng = np.random.default_rng(100 + seed)
    w, h = world.extent_m
    pts = rng.random((300, 2)) * [w, h]
    ref = np.array([ref_point_clearance(world.occ, world.cell_size, p) for p in pts])
    assert np.allclose(cw.clearance_exact(pts), ref, atol=1e-9)
    a = rng.random((200, 2)) * [w, h]
    b = np.clip(a + rng.normal(scale=2.0, size=a.shape), 0, [w, h])
    ref_s = np.array([ref_segment_clearance(world.occ, world.cell_size, x, y) for x, y in zip(a, b)])
    assert np.allclose(cw.segment_clearance_exact(a, b), ref_s, atol=1e-9)


@pytest.mark.parametrize("seed,radius_cells", [(3, 0.25), (4, 0.45), (5, 0.05)])
def test_raster_fcl_and_exact_agree_on_points_and_segments(seed: int, radius_cells: float) -> None:
    world = random_world(seed)
    cw = ContinuousWorld.from_world(world, radius_cells=radius_cells)
    fc = FclChecker(cw)
    rng = np.random.default_rng(200 + seed)
    w, h = world.extent_m
    pts = rng.random((4000, 2)) * [w, h]
    ex_c = cw.clearance_exact(pts)
    keep = np.abs(ex_c - cw.radius) > 1e-7  # exact touching is a tie: FCL's tolerance decides it
    ex = ex_c >= cw.radius
    raster_scalar = np.array([cw.point_free(x, y) for x, y in pts])
    assert np.array_equal(raster_scalar, ex)
    assert np.array_equal(cw.points_free(pts), ex)
    assert np.array_equal(fc.points_free(pts)[keep], ex[keep])
    a = rng.random((1500, 2)) * [w, h]
    b = np.clip(a + rng.normal(scale=3.0, size=a.shape), 0, [w, h])
    sc = cw.segment_clearance_exact(a, b)
    keep = np.abs(sc - cw.radius) > 1e-7
    exs = sc >= cw.radius
    ras = np.array([cw.segment_free(*p, *q) for p, q in zip(a, b)])
    fcs = np.array([fc.segment_free(*p, *q) for p, q in zip(a, b)])
    assert np.array_equal(ras[keep], exs[keep])
    assert np.array_equal(fcs[keep], exs[keep])
    assert 0.05 < exs.mean() < 0.95  # the sample exercises both answers


def test_segment_grazing_a_corner_is_decided_exactly() -> None:
    occ = np.zeros((10, 10), dtype=bool)
    occ[5, 5] = True
    world = World(occ, (0, 0), (9, 9))
    cw = ContinuousWorld.from_world(world, radius_cells=0.25)
    fc = FclChecker(cw)
    # segments along the diagonal direction passing the corner (5, 5) at distance r -/+ eps
    u = np.array([1.0, -1.0]) / math.sqrt(2)
    nrm = np.array([-1.0, -1.0]) / math.sqrt(2)  # points away from the obstacle's top-left corner
    for eps, expect in ((-1e-4, False), (1e-4, True)):
        mid = np.array([5.0, 5.0]) + nrm * (0.25 + eps)
        a, b = mid - 3 * u, mid + 3 * u
        assert cw.segment_free(*a, *b) is expect
        assert fc.segment_free(*a, *b) is expect
        assert bool(cw.segments_free_exact(a, b)[0]) is expect
    # endpoints both free, long step over the corner: a fixed-resolution check could miss it
    a, b = np.array([4.0, 6.2]), np.array([6.2, 4.0])
    assert cw.point_free(*a) and cw.point_free(*b)
    assert not cw.segment_free(*a, *b) and not fc.segment_free(*a, *b)


@pytest.mark.parametrize("seed", range(4))
def test_grid_paths_are_valid_for_discs_up_to_half_a_cell(seed: int) -> None:
    for k in range(100):  # the first random world (from this seed) with a path
        world = random_world(1000 * seed + k, shape=(25, 25), density=0.3, cell=2.0)
        res = astar(world.occ, world.start, world.goal)
        if res.cells is not None:
            break
    assert res.cells is not None
    traj = cells_to_trajectory(world, res.cells)
    for r in (0.25, GRID_PATH_MAX_RADIUS_CELLS):
        cw = ContinuousWorld.from_world(world, radius_cells=r)
        chk = validate_trajectory(cw, traj)
        assert chk.ok, chk.reason
        assert chk.min_clearance >= 0.5 * world.cell_size - 1e-9
    cw = ContinuousWorld.from_world(world, radius_cells=0.51)
    assert validate_trajectory(cw, traj).min_clearance >= 0.5 * world.cell_size - 1e-9


def test_validator_rejects_a_corner_cut_and_reports_the_segment() -> None:
    occ = np.zeros((5, 5), dtype=bool)
    occ[1, 2] = True
    world = World(occ, (0, 0), (4, 4))
    cw = ContinuousWorld.from_world(world)
    # (row 1, col 1) -> (row 0, col 2) diagonally: the disc clips the obstacle cell (1, 2)
    traj = cells_to_trajectory(world, [(2, 1), (1, 1), (0, 2)])
    chk = validate_trajectory(cw, traj)
    assert not chk.ok and chk.first_bad == 1 and "clearance" in chk.reason
    assert not validate_trajectory(cw, np.empty((0, 2))).ok
    # leaving the map is a collision with the frame
    assert not validate_trajectory(cw, np.array([[0.5, 0.5], [-1.0, 0.5]])).ok


def test_polygon_geometry_from_metadata_agrees_three_ways() -> None:
    occ = np.zeros((20, 20), dtype=bool)
    occ[5:12, 6:14] = True  # the grid rasterisation (coarse); the polygons are the geometry
    tri = [[6.0, 5.0], [14.0, 6.0], [9.0, 12.0]]
    hole_poly = {"exterior": [[1.0, 14.0], [5.0, 14.0], [5.0, 18.0], [1.0, 18.0]],
                 "holes": [[[2.0, 15.0], [4.0, 15.0], [4.0, 17.0], [2.0, 17.0]]]}
    world = World(occ, (0, 0), (19, 19), metadata={"obstacle_polygons": [tri, hole_poly]})
    cw = ContinuousWorld.from_world(world, radius_cells=0.3)
    assert not cw.from_cells and len(cw.polygons) == 2
    fc = FclChecker(cw)
    rng = np.random.default_rng(7)
    pts = rng.random((2000, 2)) * 20
    ex_c = cw.clearance_exact(pts)
    shapely_ref = np.array([min(Polygon(tri).distance(_P(p)), _ring_dist(hole_poly, p), p[0], 20 - p[0], p[1], 20 - p[1])
                            for p in pts])
    assert np.allclose(ex_c, np.maximum(shapely_ref, 0), atol=1e-9)
    keep = np.abs(ex_c - cw.radius) > 1e-7
    ex = ex_c >= cw.radius
    assert np.array_equal(np.array([cw.point_free(*p) for p in pts]), ex)
    assert np.array_equal(fc.points_free(pts)[keep], ex[keep])
    a = rng.random((600, 2)) * 20
    b = np.clip(a + rng.normal(scale=3.0, size=a.shape), 0, 20)
    sc = cw.segment_clearance_exact(a, b)
    keep = np.abs(sc - cw.radius) > 1e-7
    exs = sc >= cw.radius
    assert np.array_equal(np.array([cw.segment_free(*p, *q) for p, q in zip(a, b)])[keep], exs[keep])
    assert np.array_equal(np.array([fc.segment_free(*p, *q) for p, q in zip(a, b)])[keep], exs[keep])


def _P(p):  # noqa: N802
    from shapely.geometry import Point
    return Point(p)


def _ring_dist(poly: dict, p) -> float:
    return Polygon(poly["exterior"], poly["holes"]).distance(_P(p))


def test_disc_at_the_start_inside_an_obstacle_is_a_clear_error() -> None:
    occ = np.zeros((6, 6), dtype=bool)
    occ[0, 1] = True
    world = World(occ, (0, 0), (5, 5), name="tight")
    ContinuousWorld.from_world(world, radius_cells=0.5).check_start_goal()  # touching is allowed
    with pytest.raises(WorldError, match="start .* inside an obstacle for a disc"):
        ContinuousWorld.from_world(world, radius_cells=0.6).check_start_goal()
