"""The grid MDP env, its batched form and the greedy-rollout trap test."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from learned.batched_env import BatchedGridEnv
from learned.gridenv import ENV_ID, GridDynamics, GridNavEnv, greedy_rollout, input_table, position_table
from worldgen.errors import ParameterError
from worldgen.planning import Outcome
from worldgen.world import World


class TableReward:
    """A small reward following the learned.rewards step_reward interface: R(s') from a table."""

    def __init__(self, world: World, r_reach: float = 1.0, r_crash: float = -1.0) -> None:
        h, w = world.shape
        rr, cc = np.mgrid[0:h, 0:w]
        self.flat = (0.1 / np.maximum(np.hypot(rr - world.goal[0], cc - world.goal[1]), 1.0)).ravel()
        self.r_reach, self.r_crash = r_reach, r_crash

    def step_reward(self, prev_flat, next_flat, crashed, reached, entry=None, crash_ends=True):
        r = np.where(reached, self.r_reach, self.flat[np.asarray(next_flat)])
        return np.where(crashed, self.r_crash, r)


def small_world() -> World:
    occ = np.zeros((5, 6), dtype=bool)
    occ[1, 2] = True
    occ[2, 2] = True
    occ[3, 4] = True
    return World(occ, start=(2, 0), goal=(2, 5), name="small")


def test_check_env_passes():
    w = small_world()
    check_env(GridNavEnv(w, reward=TableReward(w)), skip_render_check=True)


def test_check_env_with_real_reward():
    from learned.rewards import RewardConfig

    w = small_world()
    check_env(GridNavEnv(w, reward_config=RewardConfig(model="cumulative", rs="hard")), skip_render_check=True)


def test_registered_with_gymnasium():
    w = small_world()
    env = gym.make(ENV_ID, world=w, reward=TableReward(w))
    obs, info = env.reset(seed=0)
    assert info["cell"] == (2, 0)
    np.testing.assert_allclose(obs, [2 * 0.5 / 6 - 1, 2 * 2.5 / 5 - 1])  # centred: (2 (col + 0.5) / W - 1, ...)


def test_move_rule_hand_checked():
    w = small_world()
    dyn = GridDynamics.from_world(w)
    W = w.shape[1]
    f = lambda r, c: r * W + c  # noqa: E731
    # moves: 0 N, 1 S, 2 W, 3 E, 4 NW, 5 NE, 6 SW, 7 SE
    cells = np.array([f(2, 0), f(2, 0), f(2, 1), f(1, 1), f(3, 1), f(0, 0), f(4, 3), f(2, 4)])
    acts = np.array([0, 2, 3, 3, 5, 4, 7, 3])
    nxt, crashed, reached = dyn.step(cells, acts)
    assert nxt[0] == f(1, 0) and not crashed[0]           # plain move north
    assert crashed[1] and nxt[1] == f(2, 0)               # leaves the map: crash, stays
    assert crashed[2]                                     # into the obstacle (2, 2)
    assert crashed[3]                                     # into the obstacle (1, 2)
    assert crashed[4]                                     # NE from (3,1) to (2,2) is an obstacle
    assert crashed[5]                                     # NW out of the map
    assert crashed[6]                                     # SE from (4,3) leaves the map
    assert reached[7] and nxt[7] == f(2, 5)
    # corner cutting: from (3, 3) moving NE to (2, 4) is free, but (3, 4) is an obstacle
    n2, c2, _ = dyn.step(np.array([f(3, 3)]), np.array([5]))
    assert c2[0] and n2[0] == f(3, 3)
    # a legal diagonal
    n3, c3, _ = dyn.step(np.array([f(1, 3)]), np.array([7]))
    assert not c3[0] and n3[0] == f(2, 4)


def test_episode_ends_and_refuse_mode():
    w = small_world()
    env = GridNavEnv(w, reward=TableReward(w), step_cap=3)
    env.reset()
    _, r, term, trunc, info = env.step(2)  # west off the map
    assert term and not trunc and info["crashed"] and r == -1.0
    env = GridNavEnv(w, reward=TableReward(w), step_cap=3, crash="refuse")
    env.reset()
    _, r, term, trunc, info = env.step(2)
    assert not term and info["crashed"] and info["cell"] == (2, 0) and r == -1.0
    env.step(2)
    _, _, term, trunc, _ = env.step(2)
    assert trunc and not term                               # step cap


def test_batched_env_matches_single_env():
    w = small_world()
    rng = np.random.default_rng(3)
    for crash in ("end", "refuse"):
        m = 5
        benv = BatchedGridEnv(w, m, reward=TableReward(w), step_cap=7, crash=crash)
        envs = [GridNavEnv(w, reward=TableReward(w), step_cap=7, crash=crash) for _ in range(m)]
        for e in envs:
            e.reset()
        benv.reset()
        pos = position_table(w.shape)
        for _ in range(60):
            a = rng.integers(0, 8, size=m)
            st = benv.step(a)
            for k, e in enumerate(envs):
                obs, r, term, trunc, info = e.step(int(a[k]))
                assert st.reward[k] == pytest.approx(r)
                assert st.terminated[k] == term and st.truncated[k] == trunc
                assert divmod(int(st.next_flat[k]), w.shape[1]) == info["cell"]
                np.testing.assert_array_equal(pos[st.next_flat[k]], obs)
                if term or trunc:
                    e.reset()
            assert [divmod(int(s), w.shape[1]) for s in st.state] == [e._info()["cell"] for e in envs]


def test_bad_parameters():
    w = small_world()
    with pytest.raises(ParameterError):
        GridNavEnv(w, reward=TableReward(w), crash="bounce")
    with pytest.raises(ParameterError):
        BatchedGridEnv(w, 0, reward=TableReward(w))
    with pytest.raises(ParameterError):
        GridNavEnv(w, reward=TableReward(w)).step(8)


def test_trap_test_on_hand_made_policies():
    w = small_world()
    dyn = GridDynamics.from_world(w)
    W = w.shape[1]

    def looping(flat):                      # east from (2,0) to (2,1), then west back: a loop
        return np.where(flat % W == 0, 3, 2)

    def straight_then_around(flat):         # over the wall: (2,0) (1,0) (0,1) (0,2) (0,3) (1,4) (2,5)
        table = {(2, 0): 0, (1, 0): 5, (0, 1): 3, (0, 2): 3, (0, 3): 7, (1, 4): 7}
        return np.array([table.get(divmod(int(f), W), 0) for f in flat])

    def into_wall(flat):
        return np.full(len(flat), 2)

    res = greedy_rollout(dyn, looping, 1, 50)
    assert res.outcomes == [Outcome.TRAPPED]
    assert [tuple(c) for c in res.paths[0]] == [(2, 0), (2, 1), (2, 0)]
    res = greedy_rollout(dyn, straight_then_around, 1, 50)
    assert res.outcomes == [Outcome.REACHED]
    assert [tuple(c) for c in res.paths[0]] == [(2, 0), (1, 0), (0, 1), (0, 2), (0, 3), (1, 4), (2, 5)]
    res = greedy_rollout(dyn, into_wall, 1, 50)
    assert res.outcomes == [Outcome.CRASHED] and len(res.paths[0]) == 1
    # step cap before the goal counts as trapped; several agents at once
    def mixed(flat):
        return np.array([straight_then_around(flat[:1])[0], looping(flat[1:2])[0], 2])
    res = greedy_rollout(dyn, mixed, 3, 3)
    assert res.outcomes == [Outcome.TRAPPED, Outcome.TRAPPED, Outcome.CRASHED]
    res = greedy_rollout(dyn, mixed, 3, 50)
    assert res.outcomes == [Outcome.REACHED, Outcome.TRAPPED, Outcome.CRASHED]


def test_rowcol_inputs_hand_checked():
    """``rowcol``: one-hot column then one-hot row; every cell's code distinct; the env's
    observation is the table row of its cell, under the entry reading with j_norm appended."""
    t = input_table((2, 3), "rowcol")
    assert t.shape == (6, 5)
    np.testing.assert_array_equal(t[5], [0, 0, 1, 0, 1])          # row 1, col 2
    np.testing.assert_array_equal(t[1], [0, 1, 0, 1, 0])          # row 0, col 1
    assert (t.sum(1) == 2).all() and len({tuple(r) for r in t}) == 6
    np.testing.assert_array_equal(input_table((2, 3)), position_table((2, 3)))
    w = small_world()
    env = GridNavEnv(w, reward=TableReward(w), inputs="rowcol")
    obs, info = env.reset()
    h, wd = w.shape
    r, c = divmod(info["cell"] if np.ndim(info["cell"]) == 0 else info["cell"][0] * wd + info["cell"][1], wd)
    assert obs.shape == (h + wd,) and obs[c] == 1 and obs[wd + r] == 1 and obs.sum() == 2
    check_env(env, skip_render_check=True)
    with pytest.raises(ParameterError, match="inputs"):
        input_table((2, 3), "pixels")
