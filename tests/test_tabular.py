"""Tabular Q-learning (learned/tabular.py): the exact optimum on tiny worlds, a plain single-agent
reference, independence and reproducibility, exploration shared with DQN, the harness backend
end to end, and bad configs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import eval_plugin
from evaluation.experiment import parse_experiment, validate
from evaluation.learned_backends import DQNBackend, QLearningBackend
from evaluation.report import write_report
from evaluation.runner import run_experiment
from evaluation.store import Store
from learned.dqn import BatchedDQNTrainer, DQNConfig
from learned.rng import EXPLORE, TIES, AgentStreams
from learned.gridenv import GridDynamics, GridNavEnv, grid_dynamics, transition_reward
from learned.rewards import RewardConfig, build_grid_reward
from learned.tabular import TABULAR_REVISION, BatchedQLearningTrainer, QLearningConfig, train_qlearning
from worldgen.errors import ParameterError
from worldgen.planning import Outcome
from worldgen.registry import load_world
from worldgen.world import World

from test_dqn import value_iteration
from test_entry_reading import small_entry_world


def q_star(dyn: GridDynamics, reward, gamma: float, crash_ends: bool, iters: int = 2000) -> np.ndarray:
    """Q* over the dynamics' state ids (so also under the entry RS reading), no step cap: (states, 8).
    Goal ends are terminal, crashes too when they end the episode (else the move is refused)."""
    n = dyn.num_states
    tr = dyn.transition(np.repeat(np.arange(n), 8), np.tile(np.arange(8), n))
    r = transition_reward(reward, tr, crash_ends).reshape(n, 8)
    term = (tr.reached | (tr.crashed & crash_ends)).reshape(n, 8)
    nxt = tr.next_state.reshape(n, 8)
    q = np.zeros((n, 8))
    for _ in range(iters):
        q = r + gamma * np.where(term, 0.0, q.max(1)[nxt])
    return q


def open_world(n: int) -> World:
    return World(np.zeros((n, n), dtype=bool), start=(0, 0), goal=(n - 1, n - 1), name=f"open{n}")


def centre_world() -> World:
    """3 × 3 with the centre blocked: every diagonal from an edge midpoint cuts its corner."""
    occ = np.zeros((3, 3), dtype=bool)
    occ[1, 1] = True
    return World(occ, start=(0, 0), goal=(2, 2), name="centre3")


def random_behaviour(**kw) -> QLearningConfig:
    """α = 1 and ε = 1 throughout: every action random, so every pair keeps being visited and
    the table is asynchronous value iteration on the visited pairs."""
    return QLearningConfig(alpha=1.0, eps_start=1.0, eps_min=1.0, **kw)


def test_q_star_helper_agrees_with_the_dqn_tests_value_iteration():
    w = centre_world()
    reward = build_grid_reward(w, RewardConfig(model="traditional"))
    np.testing.assert_allclose(q_star(GridDynamics.from_world(w), reward, 0.95, True), value_iteration(w, reward, 0.95),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("world,crash,gamma,episodes,model", [
    (centre_world, "refuse", 0.95, 400, "traditional"),
    (centre_world, "refuse", 0.95, 400, "potential"),
    (lambda: open_world(3), "end", 0.5, 1000, "traditional"),
    (lambda: open_world(3), "end", 0.5, 1000, "potential"),
])
def test_alpha_one_learns_value_iteration_q_star(world, crash, gamma, episodes, model):
    """Deterministic world, α = 1, enough episodes: Q = Q* at every visited pair, and every pair of
    every free non-goal cell was visited (so the comparison covers the whole MDP). The step cap
    truncates many of these episodes; had truncation been treated as terminal, the pairs last
    updated at a cap would hold r alone and differ from Q*."""
    w = world()
    rc = (RewardConfig(model="traditional", gamma=gamma) if model == "traditional"
          else RewardConfig(model="cumulative", reading="potential", gamma=gamma))
    res = BatchedQLearningTrainer(w, random_behaviour(episodes=episodes, crash=crash, gamma=gamma), [1, 2, 3],
                                  reward_config=rc).run()
    q, visits = res.params[0].numpy(), res.extra["visits"]
    dyn = GridDynamics.from_world(w)
    free = ~w.occ.ravel()
    free[dyn.goal_flat] = False
    assert (visits[:, free] > 0).all()
    assert not visits[:, ~free].any()             # obstacles and the goal are never left from
    qs = q_star(dyn, build_grid_reward(w, rc), gamma, crash == "end")
    assert np.abs(qs[free]).min() > 0             # no pair is trivially equal to q_init
    np.testing.assert_allclose(q[:, free], np.broadcast_to(qs[free], q[:, free].shape), rtol=0, atol=1e-12)


def reference_qlearning(world: World, cfg: QLearningConfig, seed: int, reward_config: RewardConfig):
    """Plain single-agent Watkins Q-learning on the gymnasium env, following the documented
    order and draws: (Q table, per-episode returns, steps, success)."""
    cfg = cfg.resolved(world)
    env = GridNavEnv(world, reward_config=reward_config, step_cap=cfg.step_cap, crash=cfg.crash)
    explore = AgentStreams(np.array([seed]), EXPLORE)
    ties = AgentStreams(np.array([seed]), TIES)
    q = np.full((env.dynamics.num_states, 8), cfg.q_init)
    returns, steps, success = [], [], []
    for episode in range(cfg.episodes):
        _, info = env.reset()
        s, ret, done = info["state"], 0.0, False
        eps = cfg.epsilon(episode)
        while not done:
            best = np.flatnonzero(q[s] == q[s].max())          # random tie-break: largest of 8 draws
            greedy = int(best[np.argmax(ties.uniform(8)[0][best])])
            u = explore.uniform(2)[0]
            a = int(u[1] * 8) if u[0] < eps else greedy
            _, r, term, trunc, info = env.step(a)
            s2 = info["state"]
            q[s, a] += cfg.alpha * (r + (0.0 if term else cfg.gamma * q[s2].max()) - q[s, a])
            s, ret, done = s2, ret + r, term or trunc
        returns.append(ret)
        steps.append(info["steps"])
        success.append(info["reached"])
    return q, np.array(returns), np.array(steps), np.array(success)


@pytest.mark.parametrize("crash", ["end", "refuse"])
def test_batched_matches_plain_single_agent_under_the_entry_reading(crash):
    """Update for update, including the entry RS reading's state ids and the step-cap ends."""
    w, rc = small_entry_world()
    cfg = QLearningConfig(alpha=0.5, episodes=40, step_cap=30, crash=crash, eps_step=0.02)
    res = BatchedQLearningTrainer(w, cfg, [11, 12], reward_config=rc).run()
    assert res.params[0].shape == (2, 49 * 9, 8)
    assert res.extra["visits"][:, 49:].sum() > 0  # states with an entry border were updated
    for k, seed in enumerate([11, 12]):
        q, ret, steps, success = reference_qlearning(w, cfg, seed, rc)
        np.testing.assert_array_equal(res.params[0][k].numpy(), q)
        np.testing.assert_array_equal(res.returns[k], ret)
        np.testing.assert_array_equal(res.steps[k], steps)
        np.testing.assert_array_equal(res.success[k], success)
    assert (res.steps == 30).any()                # some episodes were truncated


def test_same_seeds_same_result_and_batch_equals_alone():
    w = centre_world()
    rc = RewardConfig(model="cumulative", reading="potential")
    cfg = QLearningConfig(episodes=60)
    a = BatchedQLearningTrainer(w, cfg, [7, 8, 9], reward_config=rc).run()
    b = BatchedQLearningTrainer(w, cfg, [7, 8, 9], reward_config=rc).run()
    for name in ("returns", "success", "crashed", "steps", "epsilon", "losses", "episodes_to_converge"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.params[0].numpy(), b.params[0].numpy())
    assert len(set(a.steps.sum(1).tolist())) > 1  # the agents finished at different steps
    assert not np.array_equal(a.params[0][0].numpy(), a.params[0][1].numpy())
    for k, seed in enumerate([7, 8, 9]):
        alone = BatchedQLearningTrainer(w, cfg, [seed], reward_config=rc).run()
        np.testing.assert_array_equal(a.params[0][k].numpy(), alone.params[0][0].numpy())
        for name in ("returns", "success", "crashed", "steps", "epsilon"):
            np.testing.assert_array_equal(getattr(a, name)[k], getattr(alone, name)[0])
        assert a.rollout.outcomes[k] == alone.rollout.outcomes[0]
        np.testing.assert_array_equal(a.rollout.paths[k], alone.rollout.paths[0])


def test_explores_exactly_like_dqn_while_every_action_is_random():
    """Same seeds, same streams, same ε: with ε = 1 no greedy action is ever taken, so a tabular
    and a DQN agent of one seed play the very same episodes."""
    w = open_world(4)
    rc = RewardConfig(model="traditional")
    common = dict(eps_start=1.0, eps_min=1.0, episodes=25, step_cap=12)
    tab = BatchedQLearningTrainer(w, QLearningConfig(**common), [3, 4], reward_config=rc).run()
    dqn = BatchedDQNTrainer(w, DQNConfig(hidden=(8,), batch_size=4, capacity=50, **common), [3, 4],
                            reward_config=rc).run()
    for name in ("returns", "success", "crashed", "steps", "epsilon"):
        np.testing.assert_array_equal(getattr(tab, name), getattr(dqn, name))
    assert tab.crashed.any() and tab.agent_steps == dqn.agent_steps


def test_greedy_agents_reach_the_goal_on_small_open_worlds():
    """Traditional reward, the paper's ε schedule. On 3 × 3 every agent reaches, most by the
    shortest route (two diagonal moves), and converges within the 300 episodes. The all-zero
    initial table makes untried actions tie. Broken at random (the default), every agent reaches
    on 6 × 6 (20 of 20 seeds measured); broken toward action 0 (up), untried states always send
    the agent into the top wall, and with crash-ends a goal 3 moves away is found by only some
    agents (8 of 20 on 4 × 4) and one 5 moves away by none (0 of 20 on 6 × 6, no training success
    at all); an optimistic q_init = R_reach makes untried moves preferred, and every agent reaches
    on 4 × 4 again (docs/qlearning.md)."""
    rc = RewardConfig(model="traditional")
    seeds = list(range(8))
    res = BatchedQLearningTrainer(open_world(3), QLearningConfig(), seeds, reward_config=rc).run()
    assert all(o is Outcome.REACHED for o in res.rollout.outcomes)
    moves = np.array([len(p) - 1 for p in res.rollout.paths])
    assert (moves <= 3).all() and (moves == 2).sum() >= 6, moves
    assert (res.episodes_to_converge > 0).all()
    rand = BatchedQLearningTrainer(open_world(6), QLearningConfig(), seeds, reward_config=rc).run()
    assert all(o is Outcome.REACHED for o in rand.rollout.outcomes)
    first = BatchedQLearningTrainer(open_world(6), QLearningConfig(ties="first"), seeds, reward_config=rc).run()
    assert not first.success.any() and first.outcome_counts()["reached"] == 0
    opt = BatchedQLearningTrainer(open_world(4), QLearningConfig(q_init=1.0, ties="first"), seeds, reward_config=rc).run()
    assert all(o is Outcome.REACHED for o in opt.rollout.outcomes)
    assert all(len(p) == 4 for p in opt.rollout.paths)
    zero = BatchedQLearningTrainer(open_world(4), QLearningConfig(ties="first"), seeds, reward_config=rc).run()
    assert 0 < zero.outcome_counts()["reached"] < 8


EXP = """
name = "tabular"
plugins = ["eval_plugin"]
worlds = ["evaltest-wall"]
[[agent]]
algo = "qlearning"
label = "Q-table potential"
agents = 3
config = { reward = "cumulative", reading = "potential", episodes = 40, alpha = 0.5, step_cap = 60 }
"""


def test_backend_runs_an_experiment_entry_end_to_end(tmp_path: Path):
    store = Store(tmp_path / "t.db")
    exp = validate(parse_experiment(EXP, "tabular.toml"))
    summary = run_experiment(exp, store, jobs=1, show_progress=False)
    assert summary.done_runs == 3 and summary.error_runs == 0
    rows = sorted(store.runs(trajectories=True), key=lambda r: r["seed"])
    assert [r["planner"] for r in rows] == ["qlearning"] * 3 and [r["seed"] for r in rows] == [0, 1, 2]
    # the stored runs are exactly what the trainer gives for those seeds
    rc = RewardConfig(model="cumulative", reading="potential")
    direct = train_qlearning(load_world("evaltest-wall"), QLearningConfig(episodes=40, alpha=0.5, step_cap=60),
                             [0, 1, 2], reward_config=rc)
    for k, r in enumerate(rows):
        assert r["outcome"] == direct.rollout.outcomes[k].value
        np.testing.assert_array_equal(np.asarray(r["trajectory"])[:, :2] - 0.5, direct.rollout.paths[k][:, ::-1])
    curves = store.curves([r["run_key"] for r in rows])
    np.testing.assert_array_equal(curves[rows[1]["run_key"]]["steps"], direct.steps[1])
    cell = exp.cells()[0]
    assert cell.entry.config()["resolved"]["tabular_revision"] == TABULAR_REVISION
    assert cell.entry.config()["resolved"]["qlearning"]["alpha"] == 0.5
    text = write_report(store, "tabular", tmp_path / "tabular.md").read_text()
    assert "Q-table potential" in text and "## Learning curves" in text
    assert eval_plugin is not None


def test_resolved_settings_go_into_the_run_key():
    q = QLearningBackend("qlearning")
    base = q.resolved({"reward": "traditional"})
    assert base["qlearning"]["step_cap"] is None and base["qlearning"]["eps_start"] == DQNConfig().eps_start
    assert q.resolved({"reward": "traditional", "alpha": 0.2}) != base
    assert q.resolved({"reward": "traditional", "gamma": 0.9})["reward"]["gamma"] == 0.9
    d = DQNBackend("dqn").resolved({"reward": "traditional", "hidden": "16x16"})
    assert set(d) == {"trainer_revision", "dqn", "reward"} and d["dqn"]["hidden"] == (16, 16)


@pytest.mark.parametrize("config,needle", [
    ({"alpha": 0.0}, "alpha"),
    ({"alpha": 1.5}, "alpha"),
    ({"hidden": "8x8"}, "hidden"),          # a network key: unknown to the tabular agent
    ({"alphas": 0.1}, "alphas"),
    ({"q_init": float("nan")}, "q_init"),
    ({"ties": "last"}, "ties"),
    ({"eps_start": 0.05}, "eps_min"),       # ε start below its floor
    ({"episodes": 0}, "episodes"),
])
def test_bad_config_names_the_bad_key(config, needle):
    with pytest.raises(ParameterError, match=needle):
        QLearningBackend("qlearning").check(config)


def test_config_defaults_and_from_dict():
    d = DQNConfig()
    c = QLearningConfig()
    for name in ("gamma", "eps_start", "eps_step", "eps_min", "episodes", "step_cap", "crash", "converge_window",
                 "converge_threshold"):
        assert getattr(c, name) == getattr(d, name), name
    np.testing.assert_array_equal(c.epsilon(np.arange(0, 120, 7)), d.epsilon(np.arange(0, 120, 7)))
    assert QLearningConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ParameterError, match="lr"):
        QLearningConfig.from_dict({"lr": 0.1})
    assert c.resolved(open_world(5)).step_cap == 20
    w, rc = small_entry_world()
    assert BatchedQLearningTrainer(w, c, [1], reward_config=rc).q.shape == (1, grid_dynamics(w, reward_config=rc).num_states, 8)


def test_cli_trains_tabular_agents(tmp_path, capsys):
    import json

    from evaluation.cli.main import main

    out = tmp_path / "run"
    assert main(["train", "trap:size=12,traps=0,walls=0", "--agent", "qlearning", "--alpha", "0.5", "--agents", "3",
                 "--episodes", "5", "--reward", "traditional", "-o", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["agent"] == "qlearning" and s["config"]["alpha"] == 0.5 and s["agents"] == 3
    saved = np.load(out / "qtables.npz")
    assert saved["q"].shape == (3, 144, 8) and saved["seeds"].tolist() == s["seeds"]
    assert not (out / "agents.pt").exists()
    for argv in (["--agent", "qlearning", "--lr", "0.1"], ["--alpha", "0.5"], ["--agent", "qlearning", "--alpha", "2"]):
        assert main(["train", "fig13", "--agents", "2", *argv]) == 2
        assert "error" in capsys.readouterr().err
