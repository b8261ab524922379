"""Range sensors and the polygon motion test of the continuous world against shapely."""
from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Point, box
from shapely.ops import unary_union

from learned.uav_geometry import RayCaster, ray_angles, segment_clear_edges
from worldgen.continuous import ContinuousWorld
from worldgen.errors import ParameterError
from worldgen.registry import load_world
from worldgen.world import World


def shapely_readings(cw: ContinuousWorld, pts: np.ndarray, angles: np.ndarray, cap: float) -> np.ndarray:
    """Reference: distance from each point to the first obstacle or frame point along each ray."""
    obst = unary_union(cw.polygons)
    frame = box(0, 0, cw.width, cw.height).exterior
    out = np.empty((len(pts), len(angles)))
    for m, p in enumerate(pts):
        o = Point(p)
        for k, a in enumerate(angles):
            ray = LineString([p, p + cap * np.array([np.cos(a), np.sin(a)])])
            g = ray.intersection(obst).union(ray.intersection(frame))
            out[m, k] = cap if g.is_empty else o.distance(g)
    return out


@pytest.mark.parametrize("name", ["env1", "fig13", "london"])
def test_rays_match_shapely_on_random_rays(name):
    w = load_world(name)
    cw = ContinuousWorld.from_world(w)
    rc = RayCaster(cw, 36, 6 * w.cell_size)
    rng = np.random.default_rng(7)
    pts = rng.uniform([0, 0], [cw.width, cw.height], (60, 2))
    got, _ = rc.cast(pts, inside_check=True)
    ref = shapely_readings(cw, pts, rc.angles, rc.sensor_range)
    np.testing.assert_allclose(got, ref, atol=1e-9 * cw.width)


def test_random_headings_and_corner_grazing_rays():
    occ = np.zeros((6, 6), dtype=bool)
    occ[2, 3] = True
    w = World(occ, start=(0, 0), goal=(5, 5), name="corner")
    cw = ContinuousWorld.from_world(w)
    rc = RayCaster(cw, 1, 10.0)
    # a 45° ray from (1, 0) passes exactly through the corner (3, 2) of the obstacle: it touches it
    rc._cos[:] = np.cos(np.pi / 4)
    rc._sin[:] = np.sin(np.pi / 4)
    d, hit = rc.cast(np.array([[1.0, 0.0]]))
    assert d[0, 0] == pytest.approx(2 * np.sqrt(2))
    assert tuple(hit[0, 0]) == (2, 3)
    rng = np.random.default_rng(3)
    for _ in range(5):
        a = rng.uniform(0, 2 * np.pi, 1)
        rc.angles = a
        rc._cos, rc._sin = np.cos(a), np.sin(a)
        p = rng.uniform(0.1, 5.9, (20, 2))
        got, _ = rc.cast(p, inside_check=True)
        np.testing.assert_allclose(got, shapely_readings(cw, p, a, 10.0), atol=1e-9)


def test_hand_checked_readings_and_hit_cells():
    occ = np.zeros((5, 5), dtype=bool)
    occ[2, 4] = True
    w = World(occ, start=(2, 0), goal=(0, 0), name="hand")
    rc = RayCaster(ContinuousWorld.from_world(w), 4, 6.0)
    d, hit = rc.cast(np.array([[0.5, 2.5]]))
    # east: the obstacle cell (2, 4) starts at x = 4; south (+y) and north: the frame; west: the frame
    np.testing.assert_allclose(d[0], [3.5, 2.5, 0.5, 2.5])
    assert tuple(hit[0, 0]) == (2, 4) and (hit[0, 1:] == -1).all()
    d, _ = rc.cast(np.array([[4.5, 2.5]]))          # inside the obstacle cell
    assert (d == 0).all()
    np.testing.assert_allclose(np.degrees(ray_angles(36))[:3], [0, 10, 20])


@pytest.mark.parametrize("name", ["env1", "london"])
def test_cast_into_overwrites_only_the_masked_rows(name):
    w = load_world(name)
    rc = RayCaster(ContinuousWorld.from_world(w), 36, 6 * w.cell_size)
    free = np.argwhere(~w.occ)
    xy = (free[np.random.default_rng(8).integers(len(free), size=20)][:, ::-1] + 0.5) * w.cell_size
    which = np.arange(20) % 3 == 0
    dist, hits = np.full((20, 36), -7.0), np.full((20, 36, 2), -7, dtype=np.int64)
    rc.cast_into(xy, which, dist, hits)
    d, h = rc.cast(xy[which])
    np.testing.assert_array_equal(dist[which], d)
    np.testing.assert_array_equal(hits[which], h)
    assert (dist[~which] == -7.0).all() and (hits[~which] == -7).all()
    assert (h[..., 0] >= 0).any()                    # some rays hit an obstacle cell


def test_sensor_range_caps_and_bad_input():
    w = World(np.zeros((30, 30), dtype=bool), start=(0, 0), goal=(29, 29), name="open")
    cw = ContinuousWorld.from_world(w)
    d, hit = RayCaster(cw, 36, 6.0).cast(np.array([[15.0, 15.0]]))
    assert (d == 6.0).all() and (hit == -1).all()
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ParameterError):
            RayCaster(cw, 36, bad)
    with pytest.raises(ParameterError):
        RayCaster(cw, 0, 6.0)


def test_polygon_segment_test_matches_shapely():
    w = load_world("london")
    cw = ContinuousWorld.from_world(w)
    rc = RayCaster(cw, 36, 24.0)
    s = w.cell_size
    H, W = w.shape
    rng = np.random.default_rng(11)
    free = np.argwhere(~w.occ)
    a = (free[rng.integers(len(free), size=3000)][:, ::-1] + rng.uniform(0, 1, (3000, 2))) * s
    a = a[cw.points_free_exact(a)][:1500]
    ang = rng.uniform(-np.pi, np.pi, len(a))
    b = a + rng.uniform(0, 2.5 * s, len(a))[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    ref = cw.segments_free_exact(a, b)
    got = np.array([segment_clear_edges(rc._start, rc._bedges, H, W, *(p / s), *(q / s), cw.radius / s)
                    for p, q in zip(a, b)])
    assert ref.sum() > 100 and (~ref).sum() > 50
    assert (got == ref).all()
