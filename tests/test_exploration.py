"""Exploration and evaluation options of the grid trainers: exploring starts, the step-cap rule,
greedy evaluation during training, the kept snapshot, update_every and the γ check."""
from __future__ import annotations

import numpy as np
import pytest

from learned.batched_env import BatchedGridEnv
from learned.dqn import DQNConfig, train_agents
from learned.gridenv import ExploringStarts, GridNavEnv, RolloutResult, grid_dynamics, resolve_step_cap
from learned.lockstep import GreedyEvaluation
from learned.metrics import greedy_episodes_to_converge
from learned.rewards import RewardConfig
from learned.tabular import QLearningConfig, evaluate_q_greedy, train_qlearning
from worldgen.errors import ParameterError
from worldgen.planning import Outcome
from worldgen.world import World


def small_world() -> World:
    occ = np.zeros((5, 6), dtype=bool)
    occ[1:4, 2] = True
    return World(occ, start=(2, 0), goal=(2, 5), name="small")


def test_step_cap_rule():
    w = small_world()
    assert resolve_step_cap(w, None) == 2 * (5 + 6)
    assert resolve_step_cap(w, "HW") == 30 and resolve_step_cap(w, "hw") == 30
    assert resolve_step_cap(w, 7) == 7
    for bad in (0, -3, "WH", 2.5, True):
        with pytest.raises(ParameterError):
            resolve_step_cap(w, bad)
    assert DQNConfig(step_cap="HW").resolved(w).step_cap == 30
    assert QLearningConfig(step_cap="HW").resolved(w).step_cap == 30


def test_exploring_starts_are_free_non_goal_cells_and_cover_them():
    w = small_world()
    env = BatchedGridEnv(w, 1, reward_config=RewardConfig(), start="random", seeds=[3])
    seen = set()
    for _ in range(400):
        st = env.step(np.array([7]))                        # episodes end by a crash or the cap
        if st.done[0]:
            seen.add(int(st.state[0]))
    free = set(np.flatnonzero(~w.occ.reshape(-1)).tolist()) - {2 * 6 + 5}
    assert seen <= free and len(seen) >= len(free) - 3


def test_batched_starts_equal_single_env_starts_whatever_the_batch():
    w = small_world()
    seeds = [11, 5, 8]
    batched = BatchedGridEnv(w, 3, reward_config=RewardConfig(), start="random", seeds=seeds, step_cap=3)
    starts = [[int(s)] for s in batched.reset()]
    for _ in range(12):                                     # every agent ends an episode every 3 steps
        st = batched.step(np.array([0, 1, 2]))
        for k in np.flatnonzero(st.done):
            starts[k].append(int(st.state[k]))
    for k, seed in enumerate(seeds):
        single = GridNavEnv(w, reward_config=RewardConfig(), start="random", start_seed=seed)
        got = []
        for _ in starts[k]:
            single.reset()
            got.append(single._info()["state"])
        assert got == starts[k]
    alone = ExploringStarts(batched.dynamics, [5])
    assert alone.draw(np.array([0]), np.array([2]))[0] == starts[1][2]


def test_fixed_start_unchanged_and_bad_start_refused():
    w = small_world()
    env = BatchedGridEnv(w, 2, reward_config=RewardConfig())
    assert (env.reset() == 2 * 6).all()
    with pytest.raises(ParameterError):
        BatchedGridEnv(w, 2, reward_config=RewardConfig(), start="random")      # needs seeds
    with pytest.raises(ParameterError):
        BatchedGridEnv(w, 1, reward_config=RewardConfig(), start="anywhere", seeds=[1])


@pytest.mark.parametrize("kw", [dict(keep="best"), dict(converge_on="greedy"), dict(eval_every=-1),
                                dict(keep="last", eval_every=5), dict(converge_on="eval", eval_every=5),
                                dict(start="random-ish"), dict(step_cap="H"), dict(update_every=0)])
def test_bad_episode_settings(kw):
    with pytest.raises(ParameterError):
        DQNConfig(**kw)


def test_greedy_convergence_rule_by_hand():
    n = np.nan
    g = np.array([[n, 0, n, 1, n, 1], [n, 1, n, 0, n, 1], [n, 1, n, 1, n, 0], [n] * 6, [1] * 6])
    assert greedy_episodes_to_converge(g).tolist() == [4, 6, -1, -1, 1]


def test_best_snapshot_rule_is_strict_improvement():
    ev = GreedyEvaluation(2, 6, 2)

    def roll(*outs):
        return RolloutResult(list(outs), [np.zeros((1, 2), int)] * len(outs))

    assert ev.record(np.array([0, 1]), np.array([2, 2]), roll(Outcome.TRAPPED, Outcome.REACHED)).tolist() == [True, True]
    assert ev.record(np.array([0, 1]), np.array([4, 4]), roll(Outcome.REACHED, Outcome.REACHED)).tolist() == [True, False]
    assert ev.best_episode.tolist() == [4, 2]
    assert np.isnan(ev.curve[:, [0, 2, 4, 5]]).all() and ev.curve[:, 1].tolist() == [0.0, 1.0]


def open_world(n: int = 6) -> World:
    return World(np.zeros((n, n), bool), (0, 0), (n - 1, n - 1), name="open")


def test_tabular_greedy_curve_kept_snapshot_and_batch_equals_alone():
    w = open_world()
    cfg = QLearningConfig(episodes=40, eval_every=5, keep="best", converge_on="greedy", start="random",
                          crash="refuse", step_cap="HW", alpha=0.5)
    rc = RewardConfig(model="traditional")
    res = train_qlearning(w, cfg, [1, 2, 3], reward_config=rc)
    g = res.greedy
    assert g.shape == (3, 40)
    assert np.isnan(np.delete(g, np.arange(4, 40, 5), axis=1)).all()
    assert set(np.unique(g[:, 4::5])) <= {0.0, 1.0}
    for k in range(3):
        evals = g[k, 4::5]
        want = 5 * (int(np.argmax(evals)) + 1)                  # first reaching evaluation, else the first one
        assert res.kept_episode[k] == want
        if evals.any():
            assert res.rollout.outcomes[k] == Outcome.REACHED    # the kept snapshot reaches
    assert (res.episodes_to_converge == greedy_episodes_to_converge(g)).all()
    alone = train_qlearning(w, cfg, [2], reward_config=rc)
    np.testing.assert_array_equal(alone.greedy[0], g[1])
    np.testing.assert_array_equal(alone.params[0][0].numpy(), res.params[0][1].numpy())
    np.testing.assert_array_equal(alone.steps[0], res.steps[1])


def test_tabular_final_keeps_the_last_table():
    w = open_world()
    cfg = QLearningConfig(episodes=10, eval_every=3)
    res = train_qlearning(w, cfg, [4], reward_config=RewardConfig(model="traditional"))
    assert res.kept_episode.tolist() == [10]
    again = evaluate_q_greedy(res.params[0].numpy(), res.config.step_cap, grid_dynamics(w))
    assert again.outcomes == res.rollout.outcomes


def test_dqn_update_every_counts_updates_and_greedy_evaluation_runs():
    w = open_world(5)
    base = dict(algo="ddqn", head="action-out", episodes=6, step_cap=10, hidden=(16,), batch_size=4)
    r1 = train_agents(w, DQNConfig(**base), [0, 1], reward_config=RewardConfig(model="traditional"))
    r4 = train_agents(w, DQNConfig(update_every=4, eval_every=2, keep="best", **base), [0, 1],
                      reward_config=RewardConfig(model="traditional"))
    starts = 4 - 1                                      # updates begin once a mini-batch is stored
    assert len(r1.losses) == r1.env_steps - starts
    steps4 = np.arange(1, r4.env_steps + 1)
    assert len(r4.losses) == int(((steps4 - 1) % 4 == 0)[steps4 >= 4].sum())
    assert r4.greedy.shape == (2, 6) and not np.isnan(r4.greedy[:, [1, 3, 5]]).any()
    assert np.isnan(r4.greedy[:, [0, 2, 4]]).all()


def test_trainers_refuse_two_gammas_for_the_potential_reading():
    w = open_world(5)
    rc = RewardConfig(reading="potential", gamma=0.9)
    with pytest.raises(ParameterError, match="0.9.*0.95"):
        train_qlearning(w, QLearningConfig(episodes=1), [0], reward_config=rc)
    with pytest.raises(ParameterError, match="0.9.*0.95"):
        train_agents(w, DQNConfig(episodes=1), [0], reward_config=rc)
    train_qlearning(w, QLearningConfig(episodes=1, gamma=0.9), [0], reward_config=rc)
    train_qlearning(w, QLearningConfig(episodes=1), [0], reward_config=RewardConfig(reading="increment", gamma=0.9))


def test_sb3_reference_takes_the_exploration_and_evaluation_options():
    from learned.sb3_reference import train_sb3_agents

    w = open_world(5)
    cfg = DQNConfig(head="action-out", episodes=6, step_cap="HW", crash="refuse", start="random", update_every=2,
                    eval_every=3, keep="best", converge_on="greedy", hidden=(16,), batch_size=4)
    res = train_sb3_agents(w, cfg, [0], reward_config=RewardConfig(model="traditional"), jobs=1)
    assert res.config.step_cap == 25 and res.greedy.shape == (1, 6)
    assert np.isnan(res.greedy[0, [0, 1, 3, 4]]).all() and set(res.greedy[0, [2, 5]]) <= {0.0, 1.0}
    assert res.kept_episode[0] in (3, 6)
    with pytest.raises(ParameterError, match="γ"):
        train_sb3_agents(w, cfg, [0], reward_config=RewardConfig(reading="potential", gamma=0.9), jobs=1)
