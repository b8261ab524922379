"""A* and the distance field against plain reference searches, hand cases and the MovingAI optima."""
from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.astar import AStarPlanner, astar, distance_field
from worldgen.errors import ParameterError, WorldError
from worldgen.grid import MOVES, SQRT2, is_valid_path, path_length
from worldgen.movingai import read_map, read_scen
from worldgen.planning import Budget, Outcome, Planner, trajectory_length
from worldgen.world import World


def dijkstra_ref(occ: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """Brute-force Dijkstra (plain Python) under the move rule: the cost from ``source`` to every cell."""
    h, w = occ.shape
    dist = np.full((h, w), np.inf)
    dist[source] = 0.0
    heap = [(0.0, source)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr, dc in MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < h and 0 <= nc < w) or occ[nr, nc]:
                continue
            if dr and dc and (occ[r + dr, c] or occ[r, c + dc]):
                continue
            nd = d + (SQRT2 if dr and dc else 1.0)
            if nd < dist[nr, nc]:
                dist[nr, nc] = nd
                heapq.heappush(heap, (nd, (nr, nc)))
    return dist


@st.composite
def grid_problem(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """A random grid (density 0 to 0.6) with a free start and goal (possibly equal, possibly disconnected)."""
    h = draw(st.integers(1, 12))
    w = draw(st.integers(1, 12))
    density = draw(st.sampled_from([0.0, 0.1, 0.25, 0.4, 0.6]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < density
    free = np.argwhere(~occ)
    if len(free) == 0:
        occ[0, 0] = False
        free = np.argwhere(~occ)
    i = draw(st.integers(0, len(free) - 1))
    j = draw(st.sampled_from([i, draw(st.integers(0, len(free) - 1))]))
    return occ, tuple(map(int, free[i])), tuple(map(int, free[j]))


@settings(max_examples=300, deadline=None)
@given(grid_problem())
def test_astar_matches_dijkstra(problem: tuple[np.ndarray, tuple[int, int], tuple[int, int]]) -> None:
    occ, start, goal = problem
    ref = dijkstra_ref(occ, start)[goal]
    res = astar(occ, start, goal)
    if math.isinf(ref):
        assert res.cells is None and math.isinf(res.length)
        return
    assert res.cells is not None
    assert res.length == pytest.approx(ref, abs=1e-9)
    assert res.cells[0] == start and res.cells[-1] == goal
    assert is_valid_path(occ, res.cells)
    assert path_length(res.cells) == res.length
    assert res.expanded >= 1
    if start == goal:
        assert res.cells == [start] and res.length == 0.0


@settings(max_examples=120, deadline=None)
@given(grid_problem())
def test_distance_field_matches_dijkstra(problem: tuple[np.ndarray, tuple[int, int], tuple[int, int]]) -> None:
    occ, _, goal = problem
    field = distance_field(occ, goal)
    ref = dijkstra_ref(occ, goal)
    assert field.dtype == np.float64 and field.shape == occ.shape
    assert np.array_equal(np.isinf(field), np.isinf(ref))
    assert np.isinf(field[occ]).all()
    np.testing.assert_allclose(field[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)


def test_field_is_cost_to_go_of_astar() -> None:
    rng = np.random.default_rng(3)
    occ = rng.random((30, 40)) < 0.3
    free = np.argwhere(~occ)
    goal = tuple(map(int, free[-1]))
    field = distance_field(occ, goal)
    for r, c in free[rng.choice(len(free), 25, replace=False)]:
        res = astar(occ, (int(r), int(c)), goal)
        assert res.length == pytest.approx(field[r, c], abs=1e-9) if np.isfinite(field[r, c]) else math.isinf(res.length)


def test_corner_cutting_is_forbidden() -> None:
    # . @        start (0,0), goal (1,1): the diagonal passes the obstacle at (0,1)'s corner,
    # . .        so the path must go around: down then right, length 2 (not sqrt(2)).
    occ = np.array([[False, True], [False, False]])
    res = astar(occ, (0, 0), (1, 1))
    assert res.length == 2.0
    assert res.cells == [(0, 0), (1, 0), (1, 1)]
    # Two obstacles on the anti-diagonal wall the cells off from each other: no path at all.
    occ = np.array([[False, True], [True, False]])
    res = astar(occ, (0, 0), (1, 1))
    assert res.cells is None and math.isinf(res.length)
    assert math.isinf(distance_field(occ, (1, 1))[0, 0])


def test_open_grid_lengths() -> None:
    occ = np.zeros((10, 20), dtype=bool)
    res = astar(occ, (0, 0), (9, 19))
    assert res.length == pytest.approx(10 + 9 * SQRT2)
    field = distance_field(occ, (0, 0))
    rr, cc = np.mgrid[0:10, 0:20]
    lo, hi = np.minimum(rr, cc), np.maximum(rr, cc)
    np.testing.assert_allclose(field, hi - lo + SQRT2 * lo, atol=1e-12)


def test_buffers_reused_across_grids_and_queries() -> None:
    a = np.zeros((8, 8), dtype=bool)
    b = a.copy()
    b[:, 4] = True
    b[7, 4] = False
    assert astar(a, (0, 0), (0, 7)).length == 7.0
    assert astar(b, (0, 0), (0, 7)).length == pytest.approx(dijkstra_ref(b, (0, 0))[0, 7])
    # the same array object mutated between calls must not be served from stale buffers
    b[7, 4] = True
    assert astar(b, (0, 0), (0, 7)).cells is None
    for _ in range(3):
        assert astar(a, (0, 0), (7, 7)).length == pytest.approx(7 * SQRT2)


def test_expansion_cap() -> None:
    occ = np.zeros((50, 50), dtype=bool)
    occ[1:, 25] = True
    res = astar(occ, (49, 0), (49, 49), max_expansions=10)
    assert res.capped and res.cells is None and res.expanded == 10
    assert not astar(occ, (49, 0), (49, 49)).capped
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ParameterError, match="expansion cap"):
            astar(occ, (49, 0), (49, 49), max_expansions=bad)


@pytest.mark.parametrize("start, goal, message", [
    ((0, 0), (5, 5), "outside"),
    ((0, 1), (0, 0), "inside an obstacle"),
    ((0, 0.5), (0, 0), "integers"),
])
def test_bad_endpoints(start: tuple, goal: tuple, message: str) -> None:
    occ = np.array([[False, True], [False, False]])
    with pytest.raises(WorldError, match=message):
        astar(occ, start, goal)


def test_stamp_wraparound() -> None:
    from worldgen.distance import prepared_grid

    rng = np.random.default_rng(5)
    occ = rng.random((15, 15)) < 0.25
    occ[0, 0] = occ[14, 14] = False
    expect = dijkstra_ref(occ, (0, 0))[14, 14]
    astar(occ, (0, 0), (14, 14))
    prep = prepared_grid(occ)
    prep.stamp = prep._STAMP_LIMIT - 1
    for _ in range(3):  # the last stamp before the limit, the reset, and one after
        res = astar(occ, (0, 0), (14, 14))
        assert res.length == pytest.approx(expect) if np.isfinite(expect) else res.cells is None
    assert prep.stamp == 2


def test_distance_field_bad_goal() -> None:
    occ = np.array([[False, True], [False, False]])
    with pytest.raises(WorldError, match="inside an obstacle"):
        distance_field(occ, (0, 1))
    with pytest.raises(WorldError, match="outside"):
        distance_field(occ, (2, 0))


def test_bad_grid() -> None:
    with pytest.raises(WorldError, match="boolean"):
        astar(np.zeros((3, 3), dtype=int), (0, 0), (1, 1))
    with pytest.raises(WorldError, match="2-D"):
        distance_field(np.zeros((0, 3), dtype=bool), (0, 0))


def test_london_256_scenarios(movingai_dir) -> None:
    occ = read_map(movingai_dir / "London_0_256.map")
    scens = read_scen(movingai_dir / "London_0_256.map.scen")
    assert len(scens) == 1000
    bad = []
    for s in scens:
        res = astar(occ, s.start, s.goal)
        if not abs(res.length - s.optimal) <= 1e-6 * max(1.0, s.optimal):
            bad.append((s.line, res.length, s.optimal))
    assert not bad, bad[:5]


def test_london_256_field_agrees_with_scenarios(movingai_dir) -> None:
    occ = read_map(movingai_dir / "London_0_256.map")
    scens = read_scen(movingai_dir / "London_0_256.map.scen")
    goal = scens[-1].goal
    field = distance_field(occ, goal)
    same_goal = [s for s in scens if s.goal == goal]
    assert same_goal
    for s in same_goal:
        assert field[s.start] == pytest.approx(s.optimal, rel=1e-6)


def test_planner_protocol() -> None:
    occ = np.zeros((6, 6), dtype=bool)
    occ[1:5, 2] = True
    world = World(occ, (5, 0), (0, 5), cell_size=2.5, name="t")
    planner = AStarPlanner()
    assert isinstance(planner, Planner) and planner.name == "astar"
    res = planner.plan(world, Budget(), seed=0)
    assert res.outcome is Outcome.REACHED and res.planner == "astar"
    ref = dijkstra_ref(occ, (5, 0))[0, 5]
    assert res.length_m == pytest.approx(ref * 2.5)
    assert res.stats["length_cells"] == pytest.approx(ref)
    assert res.stats["expanded"] >= 1
    assert res.cells[0] == world.start and res.cells[-1] == world.goal
    np.testing.assert_allclose(res.trajectory[0], [0.5 * 2.5, 5.5 * 2.5])
    assert trajectory_length(res.trajectory) == pytest.approx(res.length_m)
    res.to_json(world)


def test_planner_unreachable_and_capped() -> None:
    occ = np.zeros((5, 5), dtype=bool)
    occ[:, 2] = True
    world = World(occ, (0, 0), (4, 4))
    res = AStarPlanner().plan(world, Budget(), seed=0)
    assert res.outcome is Outcome.FAILED and res.cells is None and math.isinf(res.length_m)
    assert res.trajectory.shape == (0, 2)
    assert res.to_json(world)["length_m"] is None
    occ[4, 2] = False
    world = World(occ, (0, 0), (4, 4))
    assert AStarPlanner().plan(world, Budget(), seed=0).outcome is Outcome.REACHED
    capped = AStarPlanner().plan(world, Budget(steps=2), seed=0)
    assert capped.outcome is Outcome.FAILED and "cap" in capped.stats["reason"]
