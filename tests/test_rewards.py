"""Reward models: hand-computed values, box filter vs direct sum, continuous exact area, readings, RS."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learned.rewards import RewardConfig, build_grid_reward, cumulative_at, cumulative_map
from worldgen.errors import ParameterError
from worldgen.grid import MOVES
from worldgen.segmentation import SegmentationParams, segment
from worldgen.world import World


def _world(occ, start=(0, 0), goal=None):
    occ = np.asarray(occ, bool)
    goal = goal if goal is not None else (occ.shape[0] - 1, occ.shape[1] - 1)
    return World(occ, start, goal)


def test_hand_computed_cumulative_values():
    occ = np.zeros((5, 5), bool)
    occ[1, 1] = True
    w = _world(occ)                                    # goal (4, 4)
    g = build_grid_reward(w, RewardConfig())           # C = 0.5, l = 1, S = 9
    # (0, 0): 3x3 square has 5 cells outside the map + the obstacle (1, 1): Obs = 6, d = 4√2.
    assert g.arrive[0, 0] == pytest.approx(0.5 * 9 / (4 * math.sqrt(2) * 7))
    # (2, 2): one obstacle in the square, d = 2√2.
    assert g.arrive[2, 2] == pytest.approx(0.5 * 9 / (2 * math.sqrt(2) * 2))
    # (3, 4): 3 outside cells, d = 1.
    assert g.arrive[3, 4] == pytest.approx(0.5 * 9 / (1 * 4))
    assert g.arrive[1, 1] == -1.0 and g.arrive[4, 4] == 1.0
    # l = 0: S = 1, Obs = 0 on free cells: R = C / d.
    g0 = build_grid_reward(w, RewardConfig(l=0))
    assert g0.arrive[0, 4] == pytest.approx(0.5 / 4)
    # The distance floor caps d from below (only matters near the goal here).
    gf = build_grid_reward(w, RewardConfig(d_floor=2.0))
    assert gf.arrive[3, 4] == pytest.approx(0.5 * 9 / (2 * 4))


def test_traditional_model():
    occ = np.zeros((4, 4), bool)
    occ[2, 2] = True
    g = build_grid_reward(_world(occ), RewardConfig(model="traditional"))
    assert g.arrive[3, 3] == 1.0 and g.arrive[2, 2] == -1.0
    assert (g.arrive[~occ & (np.arange(16).reshape(4, 4) != 15)] == 0).all()
    r = g.step_reward(np.array([0, 0, 14]), np.array([1, 0, 15]), np.array([False, True, False]), np.array([False, False, True]))
    np.testing.assert_array_equal(r, [0.0, -1.0, 1.0])


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 15), st.integers(1, 15), st.integers(0, 3), st.integers(0, 2**31 - 1))
def test_box_filter_matches_direct_sum(H, W, l, seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((H, W)) < 0.3
    goal = (int(rng.integers(H)), int(rng.integers(W)))
    cfg = RewardConfig(l=l)
    got = cumulative_map(occ, goal, cfg)
    S = (2 * l + 1) ** 2
    for r in range(H):
        for c in range(W):
            obs = 0
            for dr in range(-l, l + 1):
                for dc in range(-l, l + 1):
                    rr, cc = r + dr, c + dc
                    obs += 1 if not (0 <= rr < H and 0 <= cc < W) or occ[rr, cc] else 0
            d = max(math.hypot(r - goal[0], c - goal[1]), cfg.d_floor)
            assert got[r, c] == pytest.approx(cfg.C / (d * (1 + obs) / S))


def test_continuous_matches_grid_at_cell_centres_and_is_exact_off_centre():
    occ = np.zeros((6, 7), bool)
    occ[2, 3] = occ[4, 1] = True
    w = World(occ, (0, 0), (5, 6), cell_size=2.0)
    cfg = RewardConfig()
    g = build_grid_reward(w, cfg)
    rows, cols = np.nonzero(~occ)
    xy = np.stack([(cols + 0.5) * 2.0, (rows + 0.5) * 2.0], axis=1)
    np.testing.assert_allclose(cumulative_at(w, xy, cfg), g.base[rows, cols], rtol=1e-12)
    # Off-centre: square [x-1.5, x+1.5] cells around (x, y) = (3.25, 2.5) cells overlaps the
    # obstacle (2, 3) = [3, 4] x [2, 3] fully; area outside the map: none; Obs = 1.
    x, y = 3.25, 2.5
    obs = 1.0
    d = math.hypot(x - 6.5, y - 5.5)
    assert cumulative_at(w, np.array([[x * 2, y * 2]]), cfg)[0] == pytest.approx(0.5 * 9 / (d * (1 + obs)))
    # Near the map corner: square [-1.2, 1.8] x [-1.1, 1.9] around (0.3, 0.4): outside area
    # = 9 - 1.8 * 1.9; no obstacle inside the map part.
    x, y = 0.3, 0.4
    obs = 9 - 1.8 * 1.9
    d = math.hypot(x - 6.5, y - 5.5)
    assert cumulative_at(w, np.array([[x * 2, y * 2]]), cfg)[0] == pytest.approx(0.5 * 9 / (d * (1 + obs)))
    # Partial overlap with obstacle (4, 1) = cols [1, 2], rows [4, 5]: square around (2.9, 3.7)
    # spans cols [1.4, 4.4], rows [2.2, 5.2]: overlap with (4,1): 0.6 x 1; with (2,3): 1 x 0.8.
    x, y = 2.9, 3.7
    obs = 0.6 * 1.0 + 1.0 * 0.8
    d = math.hypot(x - 6.5, y - 5.5)
    assert cumulative_at(w, np.array([[x * 2, y * 2]]), cfg)[0] == pytest.approx(0.5 * 9 / (d * (1 + obs)))


def _u_world():
    occ = np.zeros((16, 16), bool)
    occ[3, 3:9] = True
    occ[9, 3:9] = True
    occ[3:10, 8] = True
    return World(occ, (6, 0), (6, 15))


def test_hard_and_soft_region_segmentation():
    w = _u_world()
    base = build_grid_reward(w, RewardConfig())
    hard = build_grid_reward(w, RewardConfig(rs="hard"))
    soft = build_grid_reward(w, RewardConfig(rs="soft", omega=0.4, rho=0.3))
    m = segment(w.occ, SegmentationParams(6, 2), goal=w.goal).multiplier(w.goal)
    free = ~w.occ
    free[w.goal] = False
    blocked = free & (m == 0)
    open_ = free & (m == 1)
    assert blocked.any() and open_.any()
    np.testing.assert_allclose(hard.arrive[open_], base.arrive[open_])
    assert (hard.arrive[blocked] == 0).all()
    R = base.arrive[blocked]
    np.testing.assert_allclose(soft.arrive[blocked], 0.4 * R * 0.3 ** R)
    np.testing.assert_allclose(soft.arrive[open_], base.arrive[open_])


def test_literal_step_rewards():
    w = _u_world()
    g = build_grid_reward(w, RewardConfig(rs="hard"))
    W = w.shape[1]
    prev = np.array([6 * W + 0, 6 * W + 0, 6 * W + 14])
    nxt = np.array([6 * W + 1, 6 * W + 0, 6 * W + 15])
    r = g.step_reward(prev, nxt, np.array([False, True, False]), np.array([False, False, True]))
    np.testing.assert_allclose(r, [g.arrive[6, 1], -1.0, 1.0])
    assert float(g.step_reward(6 * W, 6 * W + 1, False, False)) == pytest.approx(g.arrive[6, 1])


@pytest.mark.parametrize("rs,rs_reading", [("none", "markov"), ("hard", "markov"), ("soft", "markov"),
                                           ("hard", "entry"), ("soft", "entry")])
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_potential_reading_zero_return_around_loops(rs, rs_reading, seed):
    w = _u_world()
    g = build_grid_reward(w, RewardConfig(reading="potential", gamma=1.0, rs=rs, rs_reading=rs_reading))
    rng = np.random.default_rng(seed)
    H, W = w.shape
    free = np.argwhere(~w.occ)
    # A random walk of legal moves, then back along the same cells: a closed loop.
    cell = tuple(free[rng.integers(len(free))])
    path = [cell]
    for _ in range(int(rng.integers(1, 30))):
        options = [(cell[0] + dr, cell[1] + dc) for dr, dc in MOVES
                   if 0 <= cell[0] + dr < H and 0 <= cell[1] + dc < W and not w.occ[cell[0] + dr, cell[1] + dc]
                   and not (dr and dc and (w.occ[cell[0] + dr, cell[1]] or w.occ[cell[0], cell[1] + dc]))]
        cell = options[rng.integers(len(options))]
        path.append(cell)
    loop = path + path[-2::-1]
    flat = np.array([r * W + c for r, c in loop])
    entry = None
    if rs_reading == "entry":                       # the entry part is part of the state: a loop
        entry = rng.integers(-1, 10, len(flat))      # returns to the same (cell, entry)
        entry[-1] = entry[0]
    kw = {} if entry is None else {"entry": entry[1:], "prev_entry": entry[:-1]}
    r = g.step_reward(flat[:-1], flat[1:], np.zeros(len(flat) - 1, bool), np.zeros(len(flat) - 1, bool), **kw)
    assert abs(r.sum()) < 1e-9


def test_potential_terminal_transitions():
    w = _u_world()
    cfg = RewardConfig(reading="potential")
    g = build_grid_reward(w, cfg)
    W = w.shape[1]
    s = 6 * W + 14
    phi = g.phi[6, 14]
    assert phi > 0 and g.phi[w.goal] == 0
    assert float(g.step_reward(s, 6 * W + 15, False, True)) == pytest.approx(1.0 - phi)
    assert float(g.step_reward(s, s, True, False)) == pytest.approx(-1.0 - phi)
    assert float(g.step_reward(s, s, True, False, crash_ends=False)) == pytest.approx(-1.0 + (0.95 - 1) * phi)
    assert float(g.step_reward(s, s - 1, False, False)) == pytest.approx(0.95 * g.phi[6, 13] - phi)


@pytest.mark.parametrize("kw", [dict(C=0.6), dict(C=0.0), dict(l=-1), dict(omega=1.0), dict(rho=0.0),
                                dict(omega=1.5), dict(gamma=0.0), dict(r_crash=1.0), dict(model="x"),
                                dict(model="traditional", rs="hard"), dict(parts=0), dict(region=2),
                                dict(d_floor=0.0), dict(l=1.5), dict(rs="none", rs_reading="entry"),
                                dict(reading="increments"), dict(reading="potential", goal_phi="one"),
                                dict(goal_phi="map"), dict(model="traditional", reading="potential"),
                                dict(model="traditional", reading="increment")])
def test_bad_reward_params(kw):
    with pytest.raises(ParameterError):
        RewardConfig(**kw)


def test_c_scales_with_r_reach():
    RewardConfig(r_reach=4.0, C=2.0)


def _random_path(w, rng, steps):
    """A random walk of legal moves from a random free cell (cells as (row, col))."""
    H, W = w.shape
    free = np.argwhere(~w.occ)
    cell = tuple(free[rng.integers(len(free))])
    path = [cell]
    for _ in range(steps):
        options = [(cell[0] + dr, cell[1] + dc) for dr, dc in MOVES
                   if 0 <= cell[0] + dr < H and 0 <= cell[1] + dc < W and not w.occ[cell[0] + dr, cell[1] + dc]
                   and not (dr and dc and (w.occ[cell[0] + dr, cell[1]] or w.occ[cell[0], cell[1] + dc]))]
        cell = options[rng.integers(len(options))]
        path.append(cell)
    return path


def test_goal_phi_defaults_by_reading():
    assert RewardConfig().goal_phi == "zero"
    assert RewardConfig(reading="potential").goal_phi == "zero"
    assert RewardConfig(reading="increment").goal_phi == "map"
    assert RewardConfig(reading="increment", goal_phi="zero").goal_phi == "zero"


def test_goal_phi_map_terminal_transitions():
    w = _u_world()
    g = build_grid_reward(w, RewardConfig(reading="potential", goal_phi="map"))
    W = w.shape[1]
    s = 6 * W + 14
    phi, phi_goal = g.phi[6, 14], g.phi[w.goal]
    assert phi_goal == pytest.approx(g.base[w.goal]) and phi_goal > 0 and g.phi_goal == phi_goal
    assert float(g.step_reward(s, 6 * W + 15, False, True)) == pytest.approx(1.0 + 0.95 * phi_goal - phi)
    assert float(g.step_reward(s, s, True, False)) == pytest.approx(-1.0 - phi)        # crash end: Φ = 0
    assert float(g.step_reward(s, s - 1, False, False)) == pytest.approx(0.95 * g.phi[6, 13] - phi)


def test_increment_transitions_by_hand():
    w = _u_world()
    g = build_grid_reward(w, RewardConfig(reading="increment"))
    W = w.shape[1]
    s = 6 * W + 14
    phi, phi_goal = g.phi[6, 14], g.base[w.goal]
    assert g.phi[w.goal] == pytest.approx(phi_goal)
    assert float(g.step_reward(s, s - 1, False, False)) == pytest.approx(g.phi[6, 13] - phi)   # no γ
    assert float(g.step_reward(s, 6 * W + 15, False, True)) == pytest.approx(1.0 + phi_goal - phi)
    assert float(g.step_reward(s, s, True, False)) == pytest.approx(-1.0 - phi)
    assert float(g.step_reward(s, s, True, False, crash_ends=False)) == pytest.approx(-1.0)
    g0 = build_grid_reward(w, RewardConfig(reading="increment", goal_phi="zero"))
    assert float(g0.step_reward(s, 6 * W + 15, False, True)) == pytest.approx(1.0 - phi)


@pytest.mark.parametrize("rs", ["none", "hard", "soft"])
@pytest.mark.parametrize("end", ["goal", "crash"])
@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), gamma=st.floats(0.5, 1.0))
def test_goal_phi_map_equals_traditional_with_bigger_reach(rs, end, seed, gamma):
    """Potential with Φ(goal) = map: the discounted return of any path ending at the goal (or in a
    crash) is the traditional one with R_reach' = R_reach + γ Φ(goal), minus Φ(s_0)."""
    w = _u_world()
    rng = np.random.default_rng(seed)
    H, W = w.shape
    g = build_grid_reward(w, RewardConfig(reading="potential", goal_phi="map", gamma=gamma, rs=rs))
    path = _random_path(w, rng, int(rng.integers(1, 25)))
    flat = np.array([r * W + c for r, c in path])
    goal = w.goal[0] * W + w.goal[1]
    if (flat == goal).any():                        # stop before the walk first reaches the goal
        flat = flat[: int(np.argmax(flat == goal))]
    if len(flat) < 1:
        return
    n = len(flat)                                   # moves among the walk's cells, then the last step
    prev, nxt = flat[:-1], flat[1:]
    crashed = np.zeros(n - 1, bool)
    reached = np.zeros(n - 1, bool)
    last_crash, last_reach = end == "crash", end == "goal"
    prev = np.append(prev, flat[-1])
    nxt = np.append(nxt, goal if last_reach else flat[-1])
    crashed = np.append(crashed, last_crash)
    reached = np.append(reached, last_reach)
    r = g.step_reward(prev, nxt, crashed, reached)
    disc = gamma ** np.arange(n)
    shaped = float((disc * r).sum())
    r_reach2 = 1.0 + gamma * g.phi_goal
    trad = disc[-1] * (r_reach2 if last_reach else -1.0)
    assert shaped == pytest.approx(trad - g.phi.reshape(-1)[flat[0]], abs=1e-9)
