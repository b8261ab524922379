"""World generators: determinism, reachability, fig13 geometry, trap-proneness, parameter errors."""
from __future__ import annotations

import json
import math
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from worldgen.errors import ParameterError, UnknownNameError
from worldgen.generators import env1, env2, env3, env4, fig13, trap_world
from worldgen.grid import MOVES, is_reachable
from worldgen.registry import listing, load_world, resolve
from worldgen.world import Cell, World

FIXED = {"fig13": fig13, "env1": env1, "env2": env2, "env3": env3, "env4": env4}


# ------------------------------------------------------------------ plain reference implementations

def legal(occ: np.ndarray, cell: Cell, move: tuple[int, int]) -> bool:
    """The MovingAI move rule, written out again: in bounds, free, no corner cutting."""
    r, c = cell
    dr, dc = move
    h, w = occ.shape
    nr, nc = r + dr, c + dc
    if not (0 <= nr < h and 0 <= nc < w) or occ[nr, nc]:
        return False
    return not (dr and dc and (occ[r + dr, c] or occ[r, c + dc]))


def greedy_descent(occ: np.ndarray, start: Cell, goal: Cell) -> tuple[list[Cell], str]:
    """Always move to the legal neighbour that most reduces the Euclidean distance to the goal
    (first in MOVES order on ties); stop when none improves. Outcome 'reached' or 'trapped'."""
    cur, cells = start, [start]
    while cur != goal:
        best, best_d = None, math.dist(cur, goal)
        for m in MOVES:
            if legal(occ, cur, m):
                nxt = (cur[0] + m[0], cur[1] + m[1])
                d = math.dist(nxt, goal)
                if d < best_d - 1e-12:
                    best, best_d = nxt, d
        if best is None:
            return cells, "trapped"
        cur = best
        cells.append(cur)
    return cells, "reached"


def dijkstra_length(occ: np.ndarray, start: Cell, goal: Cell) -> float:
    """Optimal 8-connected path length by a plain Dijkstra (inf when unreachable)."""
    import heapq

    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, cur = heapq.heappop(heap)
        if cur == goal:
            return d
        if d > dist[cur]:
            continue
        for m in MOVES:
            if legal(occ, cur, m):
                nxt = (cur[0] + m[0], cur[1] + m[1])
                nd = d + (math.sqrt(2) if m[0] and m[1] else 1.0)
                if nd < dist.get(nxt, math.inf):
                    dist[nxt] = nd
                    heapq.heappush(heap, (nd, nxt))
    return math.inf


def bfs_reachable(occ: np.ndarray, start: Cell, goal: Cell) -> bool:
    seen = {start}
    q = deque([start])
    while q:
        cur = q.popleft()
        if cur == goal:
            return True
        for m in MOVES:
            if legal(occ, cur, m):
                nxt = (cur[0] + m[0], cur[1] + m[1])
                if nxt not in seen:
                    seen.add(nxt)
                    q.append(nxt)
    return False


# ------------------------------------------------------------------------------ fixed worlds

@pytest.mark.parametrize("name", sorted(FIXED))
def test_fixed_worlds_are_deterministic_and_registered(name: str) -> None:
    a, b = FIXED[name](), load_world(name)
    assert a.name == name
    assert np.array_equal(a.occ, b.occ) and a.start == b.start and a.goal == b.goal
    assert a.content_hash() == b.content_hash()
    assert a.cell_size == 1.0 and a.altitude == 20.0
    assert a.metadata["segmentation"] == {"region": 6, "parts": 2}
    json.dumps(a.metadata)  # JSON data only, so it survives the world file


@pytest.mark.parametrize("name", sorted(FIXED))
def test_fixed_worlds_trap_a_greedy_pull(name: str) -> None:
    """Trap-proneness: a greedy descent on Euclidean distance stalls, yet the goal is reachable
    and not trivially close, and the optimal route is a real detour."""
    w = FIXED[name]()
    cells, outcome = greedy_descent(w.occ, w.start, w.goal)
    assert outcome == "trapped", f"{name}: greedy descent reached the goal"
    assert bfs_reachable(w.occ, w.start, w.goal)
    assert is_reachable(w)
    straight = math.dist(w.start, w.goal)
    assert straight >= 15
    optimal = dijkstra_length(w.occ, w.start, w.goal)
    assert optimal > 1.2 * straight
    # The greedy run ends in the pocket of a large obstacle, well away from the goal.
    assert math.dist(cells[-1], w.goal) >= 4
    assert len(cells) >= 8


def test_fig13_geometry() -> None:
    w = fig13()
    assert w.shape == (20, 20)
    bars = w.metadata["layout"]["bars"]
    assert len(bars) == 3
    union = np.zeros((20, 20), dtype=bool)
    for r0, c0, h, wd in bars:
        assert sorted((h, wd)) == [3, 15]
        union[r0:r0 + h, c0:c0 + wd] = True
    assert np.array_equal(union, w.occ)
    # Hand-checked layout: arms at columns 2-4 and 14-16 (rows 3-17), base at rows 15-17.
    assert w.occ[3:18, 2:5].all() and w.occ[3:18, 14:17].all() and w.occ[15:18, 2:17].all()
    assert int(w.occ.sum()) == 3 * 45 - 2 * 9  # two 3x3 corner overlaps
    assert not w.occ[3:15, 5:14].any()  # the pocket is empty
    # The bars lie between start and goal: start above the mouth, goal below the base.
    assert w.start[0] < 3 and w.goal[0] > 17 and 5 <= w.start[1] <= 13 and 5 <= w.goal[1] <= 13


def test_cluttered_envs_extend_their_base() -> None:
    for clut, base in ((env3(), env1()), (env4(), env2())):
        assert clut.start == base.start and clut.goal == base.goal
        assert (clut.occ | base.occ == clut.occ).all()  # every large obstacle is kept
        extra = clut.occ & ~base.occ
        assert 30 <= extra.sum() <= 4 * 30
        assert clut.seed is not None
        assert len(clut.metadata["layout"]["small_obstacles"]) == 30


def test_env_sizes_and_registry_listing() -> None:
    for name in ("env1", "env2", "env3", "env4"):
        assert FIXED[name]().shape == (26, 26)
    names = [n for n, _ in listing()]
    for name in ("fig13", "env1", "env2", "env3", "env4", "trap:..."):
        assert name in names


# ------------------------------------------------------------------------------ trap family

def test_trap_family_determinism_and_seed_sensitivity() -> None:
    a, b = trap_world(seed=7), trap_world(seed=7)
    assert np.array_equal(a.occ, b.occ) and a.start == b.start and a.goal == b.goal
    hashes = {trap_world(seed=s).content_hash() for s in range(8)}
    assert len(hashes) == 8
    c1, c2 = trap_world(seed=3, clutter=0.2), trap_world(seed=4, clutter=0.2)
    assert not np.array_equal(c1.occ, c2.occ)


def test_trap_family_canonical_name_round_trip() -> None:
    w = resolve("trap:seed=7").world
    assert w.name == "trap:size=40,traps=3,seed=7"
    assert w.seed == 7
    same = resolve("trap:traps=3, size=40 ,seed=7").world
    assert same.content_hash() == w.content_hash()
    odd = resolve("trap:size=30,clutter=0.15,walls=0,depth=5,opening=6,thickness=2,seed=1").world
    assert odd.name == "trap:size=30,traps=3,depth=5,opening=6,thickness=2,walls=0,clutter=0.15,seed=1"
    assert load_world(odd.name).content_hash() == odd.content_hash()
    assert odd.metadata["params"] == {"size": 30, "traps": 3, "depth": 5, "opening": 6, "thickness": 2,
                                      "walls": 0, "clutter": 0.15, "start_inside": 0, "seed": 1}
    json.dumps(odd.metadata)
    scaled = resolve("trap:seed=2,cell=2.5,alt=30").world
    assert scaled.cell_size == 2.5 and scaled.altitude == 30.0


@pytest.mark.parametrize("seed", range(10))
def test_trap_family_defaults_trap_a_greedy_pull(seed: int) -> None:
    w = trap_world(seed=seed)
    assert greedy_descent(w.occ, w.start, w.goal)[1] == "trapped"
    assert bfs_reachable(w.occ, w.start, w.goal)


@st.composite
def trap_params(draw: st.DrawFn) -> dict:
    size = draw(st.integers(8, 64))
    thickness = draw(st.integers(1, 2))
    room = size - 4
    depth = draw(st.integers(1, room - thickness))
    opening = draw(st.integers(1, max(1, room - 2 * thickness)))
    return {"size": size, "traps": draw(st.integers(0, 6)), "depth": depth, "opening": opening,
            "thickness": thickness, "walls": draw(st.integers(0, 6)),
            "clutter": draw(st.floats(0.0, 0.5)), "seed": draw(st.integers(0, 2**32))}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trap_params())
def test_trap_family_always_reachable(params: dict) -> None:
    if params["opening"] + 2 * params["thickness"] > params["size"] - 4:
        with pytest.raises(ParameterError):
            trap_world(**params)
        return
    w = trap_world(**params)
    assert w.shape == (params["size"], params["size"])
    assert is_reachable(w)
    assert bfs_reachable(w.occ, w.start, w.goal)
    assert w.start != w.goal
    r, c = w.start  # the start's and goal's neighbourhoods are kept free
    assert not w.occ[max(0, r - 1):r + 2, max(0, c - 1):c + 2].any()
    again = load_world(w.name)  # the canonical name rebuilds the same world
    assert again.content_hash() == w.content_hash()


def test_trap_family_large_map_with_heavy_clutter_is_repaired() -> None:
    w = trap_world(size=300, traps=6, walls=8, clutter=0.5, seed=11)
    assert is_reachable(w)
    assert w.metadata["layout"]["carved_cells"] > 0


@pytest.mark.parametrize("kwargs", [
    {"size": 7}, {"size": 5000}, {"traps": -1}, {"clutter": 0.51}, {"clutter": -0.1}, {"clutter": float("nan")},
    {"size": 20, "depth": 16}, {"size": 20, "opening": 15}, {"thickness": 0}, {"walls": -2}, {"seed": -1},
    {"depth": 0}, {"opening": 0}, {"size": 20.5}, {"traps": True},
])
def test_trap_family_bad_parameters(kwargs: dict) -> None:
    with pytest.raises(ParameterError):
        trap_world(**kwargs)


@pytest.mark.parametrize("spec", [
    "trap:size=3", "trap:size=abc", "trap:clutter=0.9", "trap:traps=-1", "trap:colour=red",
    "trap:40", "trap:size=20,depth=17", "trap:seed=1,seed=2", "trap:cell=0",
])
def test_trap_family_bad_specs(spec: str) -> None:
    with pytest.raises(ParameterError):
        resolve(spec)


#: Content hashes, start and goal of existing specs, recorded before ``start_inside`` existed:
#: a new parameter must not change a world that does not use it (stored runs are keyed by them).
EXISTING_SPECS = {
    "trap:seed=7": ("151bcdb825df9140", (2, 35), (36, 1)),
    "trap:size=16,traps=1,walls=0,seed=0": ("73805e9a6034871d", (14, 14), (2, 2)),
    "trap:size=30,clutter=0.15,walls=0,depth=5,opening=6,thickness=2,seed=1": ("9af8b5aad1a67ba8", (2, 27), (28, 2)),
    "trap:size=64,traps=5,walls=4,clutter=0.1,seed=3": ("c6ab601e26cf5621", (8, 2), (57, 55)),
    "trap:size=16,traps=1,walls=0,depth=8,opening=3,seed=4": ("562fd7a27c93bcef", (14, 1), (1, 13)),
}


@pytest.mark.parametrize("spec", sorted(EXISTING_SPECS))
def test_existing_trap_specs_hash_as_before(spec: str) -> None:
    w = resolve(spec).world
    assert (w.content_hash(), w.start, w.goal) == EXISTING_SPECS[spec]
    assert "start_inside" not in w.name
    assert resolve(spec + ",start_inside=0").world.content_hash() == EXISTING_SPECS[spec][0]


def free_run(occ: np.ndarray, cell: Cell, d: tuple[int, int]) -> int:
    """Free cells from ``cell`` (excluded) in direction ``d`` before an obstacle or the map edge."""
    r, c = cell
    n = 0
    while 0 <= r + d[0] < occ.shape[0] and 0 <= c + d[1] < occ.shape[1] and not occ[r + d[0], c + d[1]]:
        r, c, n = r + d[0], c + d[1], n + 1
    return n


def test_start_inside_hand_checked() -> None:
    w = resolve("trap:size=16,traps=1,walls=0,depth=6,opening=3,start_inside=1,seed=0").world
    assert w.name == "trap:size=16,traps=1,depth=6,walls=0,start_inside=1,seed=0"
    # the U opens south (rows 2-7 of columns 7-9 are the pocket, row 1 its base): start mid-base
    assert w.start == (2, 8) and w.goal == (2, 2)
    assert w.occ[1, 6:11].all() and w.occ[2:8, 6].all() and w.occ[2:8, 10].all() and not w.occ[2:9, 7:10].any()
    assert w.metadata["layout"]["start_inside"] == {"outside_start": [1, 1], "trap": 0}


@pytest.mark.parametrize("depth,opening,seed", [(1, 3, 0), (3, 3, 1), (5, 4, 2), (9, 3, 3), (4, 1, 4), (7, 2, 5)])
def test_start_inside_is_the_bottom_of_the_pocket_facing_its_mouth(depth: int, opening: int, seed: int) -> None:
    out = trap_world(size=16, traps=1, walls=0, depth=depth, opening=opening, seed=seed)
    w = trap_world(size=16, traps=1, walls=0, depth=depth, opening=opening, seed=seed, start_inside=1)
    # no random number is drawn for it: the same map and goal, only the start moves
    assert np.array_equal(w.occ, out.occ) and w.goal == out.goal and w.start != out.start
    runs = {d: free_run(w.occ, w.start, d) for d in ((-1, 0), (1, 0), (0, -1), (0, 1))}
    ahead = max(runs, key=runs.get)
    behind = (-ahead[0], -ahead[1])
    side = [n for d, n in runs.items() if d not in (ahead, behind)]
    assert runs[ahead] >= depth and runs[ahead] > max(side)  # the mouth straight ahead, then open space
    assert runs[behind] == 0  # the trap's base right behind the start
    assert sorted(side) == sorted([opening // 2, opening - 1 - opening // 2])  # mid-opening, arms either side
    assert is_reachable(w)


@pytest.mark.parametrize("kwargs,needle", [
    ({"start_inside": 2}, "start_inside=2"), ({"start_inside": -1}, "start_inside=-1"),
    ({"start_inside": True}, "start_inside=True"), ({"start_inside": 1, "traps": 0}, "traps=0"),
    ({"start_inside": 1, "size": 16, "traps": 1, "walls": 0, "depth": 11, "seed": 0}, "no U-trap could be placed"),
])
def test_start_inside_bad_values(kwargs: dict, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle):
        trap_world(**kwargs)
    spec = "trap:" + ",".join(f"{k}={v}" for k, v in kwargs.items())
    if not isinstance(kwargs["start_inside"], bool):
        with pytest.raises(ParameterError, match=needle):
            resolve(spec)


def test_start_inside_bad_spec_text() -> None:
    with pytest.raises(ParameterError, match="start_inside"):
        resolve("trap:start_inside=yes")


def test_unknown_world_name() -> None:
    with pytest.raises(UnknownNameError):
        resolve("fig14")


def test_world_file_round_trip_of_generated_worlds(tmp_path) -> None:
    worldfile = pytest.importorskip("worldgen.worldfile")
    for w in (fig13(), env3(), trap_world(seed=5, clutter=0.1)):
        p = worldfile.save_world(w, tmp_path / "w.world.json")
        back: World = worldfile.load_world_file(p)
        assert back.content_hash() == w.content_hash()
        assert back.name == w.name and back.seed == w.seed and back.metadata == w.metadata
