"""The exact optimum (learned.optimum): a plain-Python value iteration, hand-checked small worlds,
closed forms of the traditional and potential readings, and the measured outcomes per reading."""
from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from learned.gridenv import GridDynamics, greedy_rollout
from learned.optimum import solve, transition_table, value_iteration
from learned.rewards import RewardConfig, build_grid_reward
from worldgen.errors import ParameterError
from worldgen.grid import MOVES
from worldgen.planning import Outcome
from worldgen.registry import load_world
from worldgen.world import World


def plain_move(occ: np.ndarray, cell: tuple[int, int], move: tuple[int, int]) -> tuple[tuple[int, int], bool]:
    """(landing cell, crashed) by the grid's move rule, written out: off the map, into an obstacle
    or cutting a corner is a crash (the agent stays)."""
    h, w = occ.shape
    r, c = cell
    nr, nc = r + move[0], c + move[1]
    if not (0 <= nr < h and 0 <= nc < w) or occ[nr, nc]:
        return cell, True
    if move[0] and move[1] and (occ[nr, c] or occ[r, nc]):
        return cell, True
    return (nr, nc), False


def plain_value_iteration(world: World, cfg: RewardConfig, crash_ends: bool, tol: float = 1e-13) -> dict:
    """V* by Jacobi value iteration over a dict of free non-goal cells; each step reward asked of
    the reward module one transition at a time."""
    reward = build_grid_reward(world, cfg)
    h, w = world.shape
    cells = [(r, c) for r in range(h) for c in range(w) if not world.occ[r, c] and (r, c) != world.goal]
    succ = {}
    for s in cells:
        row = []
        for m in MOVES:
            s2, crashed = plain_move(world.occ, s, m)
            reached = s2 == world.goal
            rew = float(reward.step_reward(s[0] * w + s[1], s2[0] * w + s2[1], crashed, reached,
                                           crash_ends=crash_ends))
            row.append((s2, rew, reached or (crashed and crash_ends)))
        succ[s] = row
    v = {s: 0.0 for s in cells}
    while True:
        new = {s: max(rew + (0.0 if term else cfg.gamma * v[s2]) for s2, rew, term in succ[s]) for s in cells}
        if max((abs(new[s] - v[s]) for s in cells), default=0.0) < tol:
            return new
        v = new


def random_world(seed: int, n: int = 7, density: float = 0.25) -> World:
    rng = np.random.default_rng(seed)
    occ = rng.random((n, n)) < density
    occ[0, 0] = occ[n - 1, n - 1] = False
    return World(occ, start=(0, 0), goal=(n - 1, n - 1), name=f"rand{seed}")


CONFIGS = [
    RewardConfig(model="traditional"),
    RewardConfig(model="cumulative", reading="literal"),
    RewardConfig(model="cumulative", reading="literal", rs="hard"),
    RewardConfig(model="cumulative", reading="potential"),
    RewardConfig(model="cumulative", reading="potential", goal_phi="map", rs="soft"),
    RewardConfig(model="cumulative", reading="increment"),
    RewardConfig(model="cumulative", reading="increment", rs="hard", gamma=0.8),
]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("crash", ["end", "refuse"])
@pytest.mark.parametrize("cfg", CONFIGS, ids=lambda c: f"{c.model}-{c.reading}-{c.rs}")
def test_values_match_plain_value_iteration(seed, crash, cfg):
    world = random_world(seed)
    opt = solve(world, cfg, crash=crash, tol=1e-11)
    ref = plain_value_iteration(world, cfg, crash == "end")
    w = world.shape[1]
    assert opt.converged
    for (r, c), val in ref.items():
        assert opt.values[r * w + c] == pytest.approx(val, abs=1e-8), (r, c)


def test_open_3x3_by_hand():
    """Open 3×3, start (0, 0), goal (2, 2): one diagonal to the centre, one into the goal."""
    world = World(np.zeros((3, 3), bool), start=(0, 0), goal=(2, 2))
    opt = solve(world, RewardConfig(model="traditional"))
    assert opt.outcome is Outcome.REACHED
    assert opt.moves == 2 and opt.length_cells == pytest.approx(2 * math.sqrt(2))
    assert opt.start_value == pytest.approx(0.95)
    assert opt.cell_values[1, 1] == pytest.approx(1.0)
    assert opt.cell_values[2, 2] == 0.0
    # right or down leaves the goal 2 moves away (Q = 0.95²), the off-map moves crash (−1).
    assert opt.start_gap == pytest.approx(0.95 - 0.95 ** 2)


def test_literal_reading_hovers_in_a_corridor_by_hand():
    """1×3 corridor, goal at the right end. Literal reward (l = 1: 9-cell square, 6 of it outside
    the map at (0, 1), 7 at (0, 0)): R(0, 1) = 0.5·9/(1·7), R(0, 0) = 0.5·9/(2·8). Hovering
    between them is worth (R(0,0) + γR(0,1)) / (1 − γ²) from (0, 1), far above R_reach = 1."""
    world = World(np.zeros((1, 3), bool), start=(0, 0), goal=(0, 2))
    cfg = RewardConfig(model="cumulative", reading="literal")
    g = cfg.gamma
    r1, r0 = 0.5 * 9 / 7, 0.5 * 9 / 16
    hover_1 = (r0 + g * r1) / (1 - g * g)
    hover_0 = (r1 + g * r0) / (1 - g * g)
    # a refused crash would pay R_crash and stay; crash ends here, so the best is the hover.
    opt = solve(world, cfg)
    assert opt.cell_values[0, 1] == pytest.approx(hover_1)
    assert opt.cell_values[0, 0] == pytest.approx(hover_0)
    assert opt.outcome is Outcome.TRAPPED
    assert [tuple(p) for p in opt.path] == [(0, 0), (0, 1), (0, 0)]    # the revisit ends the rollout
    # the potential reading cannot pay for the loop: it arrives.
    assert solve(world, RewardConfig(model="cumulative", reading="potential")).outcome is Outcome.REACHED


def bfs_moves(world: World) -> np.ndarray:
    """Fewest moves from each cell to the goal (the move rule is symmetric), inf where none."""
    h, w = world.shape
    d = np.full((h, w), np.inf)
    d[world.goal] = 0
    q = deque([world.goal])
    while q:
        s = q.popleft()
        for m in MOVES:
            s2, crashed = plain_move(world.occ, s, m)
            if not crashed and d[s2] == np.inf:
                d[s2] = d[s] + 1
                q.append(s2)
    return d


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("crash", ["end", "refuse"])
def test_traditional_optimum_is_gamma_to_the_moves(seed, crash):
    """Traditional reward: V*(s) = γ^(k − 1) R_reach with k the fewest moves to the goal (a crash,
    ended or refused, never helps); with refused crashes a cut-off cell is worth 0, or
    R_crash / (1 − γ) when every move from it crashes."""
    world = random_world(seed, n=9)
    opt = solve(world, RewardConfig(model="traditional"), crash=crash, tol=1e-12)
    k = bfs_moves(world)
    free = ~world.occ
    free[world.goal] = False
    reach = free & np.isfinite(k)
    np.testing.assert_allclose(opt.cell_values[reach], 0.95 ** (k[reach] - 1), atol=1e-11)
    if crash == "refuse":
        for r, c in zip(*np.nonzero(free & ~reach)):
            stuck = all(plain_move(world.occ, (r, c), m)[1] for m in MOVES)
            assert opt.cell_values[r, c] == pytest.approx(-20.0 if stuck else 0.0, abs=1e-9)
    if np.isfinite(k[world.start]):
        assert opt.outcome is Outcome.REACHED and opt.moves == k[world.start]


@pytest.mark.parametrize("world_name", ["fig13", "env1"])
def test_potential_with_goal_map_is_the_traditional_reward_with_a_bigger_goal_bonus(world_name):
    """goal_phi = map: V*_potential = V*_traditional(R_reach + γΦ(goal)) − Φ (DESIGN.md)."""
    world = load_world(world_name)
    cfg = RewardConfig(model="cumulative", reading="potential", goal_phi="map")
    reward = build_grid_reward(world, cfg)
    pot = solve(world, cfg, tol=1e-12)
    trad = solve(world, RewardConfig(model="traditional", r_reach=1.0 + cfg.gamma * reward.phi_goal), tol=1e-12)
    free = ~world.occ
    free[world.goal] = False
    np.testing.assert_allclose(pot.cell_values[free], trad.cell_values[free] - reward.phi[free], atol=1e-9)
    assert pot.outcome is trad.outcome is Outcome.REACHED and pot.moves == trad.moves


# Measured outcome of the optimum per reading (no RS, hard, soft: RS never changes the outcome).
OUTCOMES = {
    "literal": dict.fromkeys(["fig13", "env1", "env2", "env3", "env4"], Outcome.TRAPPED),
    "potential": dict.fromkeys(["fig13", "env1", "env2", "env3", "env4"], Outcome.REACHED),
    "increment": {"fig13": Outcome.TRAPPED, **dict.fromkeys(["env1", "env2", "env3", "env4"], Outcome.REACHED)},
}


@pytest.mark.parametrize("reading", sorted(OUTCOMES))
@pytest.mark.parametrize("rs", ["none", "hard", "soft"])
def test_optimum_outcome_per_reading_on_the_paper_worlds(reading, rs):
    for name, expected in OUTCOMES[reading].items():
        opt = solve(load_world(name), RewardConfig(model="cumulative", reading=reading, rs=rs))
        assert opt.converged and opt.outcome is expected, (name, opt.outcome)


def test_rollout_is_the_agents_greedy_rollout_and_the_cap_applies():
    world = load_world("fig13")
    opt = solve(world, RewardConfig(model="traditional"))
    assert opt.moves == 32 and opt.astar_cells == pytest.approx(32.41, abs=0.01) and opt.step_cap == 80
    roll = greedy_rollout(GridDynamics.from_world(world), lambda s: opt.policy[s], 1, 80)
    np.testing.assert_array_equal(roll.paths[0], opt.path)
    short = solve(world, RewardConfig(model="traditional"), step_cap=10)
    assert short.outcome is Outcome.TRAPPED and short.moves == 10
    assert solve(world, RewardConfig(model="traditional"), step_cap="HW").step_cap == 400


def test_entry_reading_states_are_solved_too():
    """Under the entry RS reading the MDP state carries the entry border: V* over every state id
    matches a plain Jacobi iteration on the same table."""
    world = load_world("fig13")
    cfg = RewardConfig(model="cumulative", reading="literal", rs="hard", rs_reading="entry")
    opt = solve(world, cfg, tol=1e-11)
    reward = build_grid_reward(world, cfg)
    from learned.gridenv import grid_dynamics

    dyn = grid_dynamics(world, reward)
    assert opt.values.shape == (dyn.num_states,)
    tab = transition_table(dyn, reward, True)
    v = np.zeros(dyn.num_states)
    for _ in range(2000):
        v = np.where(tab.active, (tab.reward + 0.95 * np.where(tab.terminal, 0.0, v[tab.next_state])).max(1), 0.0)
    np.testing.assert_allclose(opt.values, v, atol=1e-8)


def test_gamma_one_with_a_paying_loop_does_not_converge():
    world = World(np.zeros((1, 3), bool), start=(0, 0), goal=(0, 2))
    reward = build_grid_reward(world, RewardConfig(model="cumulative", reading="literal", gamma=1.0))
    dyn = GridDynamics.from_world(world)
    vi = value_iteration(transition_table(dyn, reward, True), dyn, 1.0, max_sweeps=50)
    assert not vi.converged and vi.sweeps == 50
    trad = build_grid_reward(world, RewardConfig(model="traditional", gamma=1.0))
    vi = value_iteration(transition_table(dyn, trad, True), dyn, 1.0)
    assert vi.converged and vi.values[0] == pytest.approx(1.0)


def test_bad_input_is_one_parameter_error():
    world = load_world("fig13")
    with pytest.raises(ParameterError):
        solve(world, RewardConfig(model="traditional"), crash="bounce")
    with pytest.raises(ParameterError):
        solve(world, RewardConfig(model="traditional"), step_cap=0)
    with pytest.raises(ParameterError):
        solve(world, RewardConfig(model="traditional"), tol=0)
