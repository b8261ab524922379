"""The batched DQN/DDQN trainer against a plain single-agent implementation, independence of
agents, replay growth, convergence metric, save/load and the planner interface."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from torch import nn

from learned.agent_io import FORMAT_VERSION, load_agents, save_agents
from learned.agent_planner import GridAgentPlanner
from learned.dqn import BatchedDQNTrainer, DQNConfig, episodes_to_converge
from learned.dqn.nets import init_agent_params, layer_sizes
from learned.dqn.replay import StackedReplay
from learned.rng import EXPLORE, SAMPLE, AgentStreams, init_seed
from learned.gridenv import MOVE_DXDY, GridNavEnv
from worldgen.errors import FileFormatError, ParameterError, WorldError
from worldgen.planning import Budget, Outcome, Planner
from worldgen.world import World

from test_gridenv import TableReward, small_world


class RefQ(nn.Module):
    """A plain MLP Q network with the trainer's initial weights."""

    def __init__(self, sizes: list[int], seed: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        init = init_agent_params(init_seed(seed), sizes)
        with torch.no_grad():
            for i, layer in enumerate(self.layers):
                layer.weight.copy_(init[2 * i].t())
                layer.bias.copy_(init[2 * i + 1].reshape(-1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = torch.relu(x)
        return x


def ref_q_all(net: RefQ, head: str, pos: torch.Tensor) -> torch.Tensor:
    if head == "action-out":
        return net(pos)
    k, d = pos.shape
    x = torch.cat([pos[:, None, :].expand(k, 8, d), torch.from_numpy(MOVE_DXDY).expand(k, 8, 2)], -1)
    return net(x.reshape(k * 8, d + 2)).reshape(k, 8)


def reference_train(world: World, cfg: DQNConfig, seed: int, reward) -> tuple[list[float], RefQ]:
    """Straightforward single-agent DQN / Double DQN following the documented order and draws."""
    env = GridNavEnv(world, reward=reward, step_cap=cfg.step_cap, crash=cfg.crash, inputs=cfg.inputs)
    explore = AgentStreams(np.array([seed]), EXPLORE)
    sample = AgentStreams(np.array([seed]), SAMPLE)
    online = RefQ(layer_sizes(cfg.head, cfg.hidden, env.observation_space.shape[0]), seed)
    target = copy.deepcopy(online)
    opt = torch.optim.Adam(online.parameters(), lr=cfg.lr, betas=cfg.adam_betas, eps=cfg.adam_eps)
    buf: list[tuple] = []
    pos_next = 0
    losses: list[float] = []
    updates = 0
    pos = torch.from_numpy(env.dynamics.observations(cfg.inputs))   # observation of each state id (the cell, Markov)
    for ep in range(cfg.episodes):
        eps = float(cfg.epsilon(ep))
        obs, info = env.reset()
        s = info["state"]
        while True:
            u = explore.uniform(2)[0]
            if u[0] < eps:
                a = int(math.floor(u[1] * 8))
            else:
                with torch.no_grad():
                    a = int(ref_q_all(online, cfg.head, torch.from_numpy(obs)[None])[0].argmax())
            obs, r, term, trunc, info = env.step(a)
            s2 = info["state"]
            tr = (s, a, np.float32(r), s2, term)
            if len(buf) < cfg.capacity:
                buf.append(tr)
            else:
                buf[pos_next] = tr
            pos_next = (pos_next + 1) % cfg.capacity
            if len(buf) >= cfg.learning_starts:
                idx = np.floor(sample.uniform(cfg.batch_size)[0] * len(buf)).astype(int)
                bs, ba, br, bs2, bt = zip(*[buf[i] for i in idx])
                x, x2 = pos[list(bs)], pos[list(bs2)]
                with torch.no_grad():
                    q2 = ref_q_all(target, cfg.head, x2)
                    if cfg.algo == "ddqn":
                        v2 = q2.gather(1, ref_q_all(online, cfg.head, x2).argmax(1, keepdim=True))[:, 0]
                    else:
                        v2 = q2.max(1).values
                    y = torch.tensor(np.array(br, np.float32)) + cfg.gamma * (1.0 - torch.tensor(np.array(bt, np.float32))) * v2
                q = ref_q_all(online, cfg.head, x).gather(1, torch.tensor(ba)[:, None])[:, 0]
                loss = ((q - y) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                updates += 1
                if updates % cfg.target_update == 0:
                    target.load_state_dict(online.state_dict())
                losses.append(float(loss.detach()))
            s = s2
            if term or trunc:
                break
    return losses, online


def tiny_config(**kw) -> DQNConfig:
    base = dict(hidden=(32, 32), episodes=8, step_cap=12, batch_size=8, capacity=40, target_update=7)
    base.update(kw)
    return DQNConfig(**base)


@pytest.mark.parametrize("algo,head,crash,inputs", [("dqn", "action-in", "end", "position"),
                                                    ("ddqn", "action-in", "refuse", "position"),
                                                    ("dqn", "action-out", "refuse", "position"),
                                                    ("ddqn", "action-out", "end", "position"),
                                                    ("ddqn", "action-out", "refuse", "rowcol"),
                                                    ("dqn", "action-in", "end", "rowcol")])
def test_batched_matches_plain_single_agent(algo, head, crash, inputs):
    w = small_world()
    cfg = tiny_config(algo=algo, head=head, crash=crash, episodes=20, hidden=(16, 16), inputs=inputs)
    assert_matches_plain(w, cfg, 12345, TableReward)


@pytest.mark.parametrize("algo,head,crash", [("dqn", "action-in", "end"), ("ddqn", "action-out", "refuse")])
def test_batched_matches_plain_single_agent_under_entry_reading(algo, head, crash):
    """The entry RS reading: states are (cell, entry border) ids and the input is [x, y, j]."""
    from learned.rewards import RewardConfig, build_grid_reward

    w = small_world()
    rc = RewardConfig(rs="soft", reading="potential", rs_reading="entry", region=3, parts=2)
    cfg = tiny_config(algo=algo, head=head, crash=crash, episodes=20, hidden=(16, 16))
    assert_matches_plain(w, cfg, 54321, lambda world: build_grid_reward(world, rc))


def assert_matches_plain(w: World, cfg: DQNConfig, seed: int, make_reward) -> None:
    """The batched trainer with one agent equals :func:`reference_train`: losses and weights."""
    res = BatchedDQNTrainer(w, cfg, [seed], reward=make_reward(w)).run()
    ref_losses, ref_net = reference_train(w, res.config, seed, make_reward(w))
    assert len(ref_losses) == res.losses.shape[0] > 40
    np.testing.assert_allclose(res.losses[:, 0], ref_losses, rtol=1e-4, atol=1e-7)
    for i, layer in enumerate(ref_net.layers):
        np.testing.assert_allclose(res.params[2 * i][0].numpy(), layer.weight.detach().t().numpy(), rtol=1e-4, atol=1e-6)
        np.testing.assert_allclose(res.params[2 * i + 1][0, 0].numpy(), layer.bias.detach().numpy(), rtol=1e-4, atol=1e-6)


def test_agents_are_independent():
    w = small_world()
    cfg = tiny_config(episodes=6)
    a = BatchedDQNTrainer(w, cfg, [11, 22, 33], reward=TableReward(w)).run()
    b = BatchedDQNTrainer(w, cfg, [11, 99, 33], reward=TableReward(w)).run()
    for k in (0, 2):
        np.testing.assert_array_equal(a.steps[k], b.steps[k])
        np.testing.assert_array_equal(a.returns[k], b.returns[k])
        n = min(np.isfinite(a.losses[:, k]).sum(), np.isfinite(b.losses[:, k]).sum())
        np.testing.assert_allclose(a.losses[:n, k], b.losses[:n, k], rtol=1e-6)
        for pa, pb in zip(a.params, b.params):
            np.testing.assert_allclose(pa[k].numpy(), pb[k].numpy(), rtol=1e-6, atol=1e-7)
    assert not np.array_equal(a.steps[1], b.steps[1]) or not np.allclose(a.params[0][1], b.params[0][1])


def test_epsilon_schedule_per_episode():
    cfg = DQNConfig()
    np.testing.assert_allclose(cfg.epsilon([0, 1, 79, 80, 200]), [0.9, 0.89, 0.11, 0.1, 0.1])
    w = small_world()
    res = BatchedDQNTrainer(w, tiny_config(episodes=4), [1, 2], reward=TableReward(w)).run()
    np.testing.assert_allclose(res.epsilon, [[0.9, 0.89, 0.88, 0.87]] * 2)


def test_paper_defaults_resolved_from_map_side():
    occ = np.zeros((20, 26), dtype=bool)
    cfg = DQNConfig().resolved(World(occ, (0, 0), (19, 25)))
    assert cfg.batch_size == 52 and cfg.capacity == 2_600_000 and cfg.gamma == 0.95
    assert cfg.hidden == (128, 128) and cfg.learning_starts == 52
    with pytest.raises(ParameterError):
        DQNConfig(algo="sarsa")
    with pytest.raises(ParameterError):
        DQNConfig(eps_min=0.95)


def test_replay_grows_and_wraps():
    big = StackedReplay(100, 2_600_000, 676)
    assert big.nbytes < 2_000_000 and big.state_dtype == np.uint16
    for t in range(3000):
        big.add(np.full(100, t % 676), np.zeros(100), np.zeros(100), np.zeros(100), np.zeros(100))
    assert big.size == 3000 and big.allocated == 4096
    small = StackedReplay(2, 5, 10, initial=2)
    for t in range(8):
        small.add(np.array([t, t]), np.array([1, 2]), np.array([t, -t]), np.array([t, t]), np.array([0, 1]))
    assert small.size == 5 and small.allocated == 5
    assert sorted(small.s[0].tolist()) == [3, 4, 5, 6, 7]
    s, a, r, s2, term = small.gather(np.array([[0, 1], [2, 3]]))
    assert s.tolist() == [[5, 6], [7, 3]] and r[1].tolist() == [-7, -3]


def test_episodes_to_converge_hand_checked():
    s = np.array([[0, 0, 1, 1, 1, 1], [1, 1, 0, 1, 1, 1], [1, 1, 1, 1, 1, 0]])
    np.testing.assert_array_equal(episodes_to_converge(s, 2, 1.0), [4, 5, -1])
    np.testing.assert_array_equal(episodes_to_converge(s, 1, 1.0), [3, 4, -1])
    np.testing.assert_array_equal(episodes_to_converge(s, 3, 0.6), [4, 3, 3])
    assert episodes_to_converge(s[:, :2], 3, 0.5).tolist() == [-1, -1, -1]


@pytest.mark.parametrize("inputs", ["position", "rowcol"])
def test_save_load_round_trip_plans_same_path(tmp_path, inputs):
    w = small_world()
    res = BatchedDQNTrainer(w, tiny_config(episodes=5, inputs=inputs), [5, 6], reward=TableReward(w)).run()
    path = save_agents(tmp_path / "agents.pt", res)
    bundle = load_agents(path)
    assert bundle.agents == 2 and bundle.config == res.config and bundle.seeds == [5, 6]
    for k in range(2):
        planner = GridAgentPlanner(bundle, k)
        assert isinstance(planner, Planner)
        out = planner.plan(w, Budget(), seed=0)
        assert out.outcome is res.rollout.outcomes[k]
        assert out.cells == [tuple(map(int, c)) for c in res.rollout.paths[k]]
        assert out.time_s > 0 and out.stats["same_world"]
        assert out.trajectory.shape == (len(out.cells), 2)
    with pytest.raises(WorldError):
        GridAgentPlanner(bundle, 0).plan(World(np.zeros((4, 4), bool), (0, 0), (3, 3)), Budget(), 0)
    with pytest.raises(ParameterError):
        GridAgentPlanner(bundle, 2)
    d = torch.load(path, weights_only=True)
    d["version"] = FORMAT_VERSION + 1
    torch.save(d, tmp_path / "future.pt")
    with pytest.raises(FileFormatError):
        load_agents(tmp_path / "future.pt")
    (tmp_path / "junk.pt").write_text("not an agents file")
    with pytest.raises(FileFormatError):
        load_agents(tmp_path / "junk.pt")


@pytest.mark.slow
def test_sb3_and_trapbench_reach_comparable_success():
    """Like with like: the 2-in/8-out head (SB3's only one), the same hyper-parameters, world,
    reward and per-episode ε. SB3 keeps its Huber loss and global-RNG exploration, so only the
    rates are compared (8 agents each; the late training success is a 20-episode mean)."""
    from learned.rewards import RewardConfig
    from learned.sb3_reference import train_sb3_agents

    w = World(np.zeros((6, 6), dtype=bool), start=(0, 0), goal=(5, 5), name="open6")
    cfg = DQNConfig(head="action-out", episodes=150)
    rc = RewardConfig(model="traditional")
    ours = BatchedDQNTrainer(w, cfg, list(range(8)), reward_config=rc).run()
    sb3 = train_sb3_agents(w, cfg, list(range(8)), reward_config=rc, jobs=1)
    ours_rate, sb3_rate = ours.success[:, -20:].mean(), sb3.success[:, -20:].mean()
    ours_reached = ours.outcome_counts()["reached"]
    sb3_reached = sb3.outcome_counts()["reached"]
    # Measured: trapbench 0.49 late success, 6/8 reached; SB3 0.24. Both must learn, and
    # trapbench must be at least as good as the reference up to the noise of 8 agents.
    assert ours_rate > 0.3 and sb3_rate > 0.1, (ours_rate, sb3_rate)
    assert ours_rate >= sb3_rate - 0.15, (ours_rate, sb3_rate)
    assert ours_reached >= 4 and ours_reached >= sb3_reached - 2, (ours_reached, sb3_reached)


# --- learning checks against the exact optimum (value iteration on the grid MDP) ---------------

def value_iteration(world: World, reward, gamma: float, iters: int = 400) -> np.ndarray:
    """Plain Q* of the grid MDP (crash and goal terminal, no step cap): (cells, 8), by loops."""
    from learned.gridenv import GridDynamics

    dyn = GridDynamics.from_world(world)
    n = dyn.num_cells
    nxt = np.zeros((n, 8), dtype=np.int64)
    rew = np.zeros((n, 8))
    term = np.zeros((n, 8), dtype=bool)
    for s in range(n):
        for a in range(8):
            s2, c, g = dyn.step(np.array([s]), np.array([a]))
            nxt[s, a] = s2[0]
            rew[s, a] = float(np.asarray(reward.step_reward(np.array([s]), s2, c, g)).reshape(-1)[0])
            term[s, a] = bool(c[0] or g[0])
    q = np.zeros((n, 8))
    for _ in range(iters):
        v = q.max(1)
        q = rew + gamma * np.where(term, 0.0, v[nxt])
    return q


def optimal_steps(q_star: np.ndarray, world: World) -> int:
    """Steps of the VI-optimal route from the start (traditional reward: V* = γ^(k-1) R_reach)."""
    roll = greedy_policy_rollout(world, lambda f: q_star[f].argmax(-1))
    assert roll.outcomes == [Outcome.REACHED]
    return len(roll.paths[0]) - 1


def greedy_policy_rollout(world: World, act):
    from learned.gridenv import GridDynamics, greedy_rollout

    return greedy_rollout(GridDynamics.from_world(world), act, 1, 4 * sum(world.shape))


def wall_world() -> World:
    occ = np.zeros((6, 6), dtype=bool)
    occ[1:5, 3] = True
    return World(occ, start=(0, 0), goal=(5, 5), name="wall6")


@pytest.fixture(autouse=True)
def _one_thread():
    """One torch thread: the machine is shared, and small matmuls only lose from threading."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.mark.parametrize("head", ["action-out", "action-in"])
def test_td_update_on_exhaustive_replay_converges_to_value_iteration(head):
    """Fed every transition of the MDP, the trainer's own update must fit Q* (this checks reward
    signs, terminal masking, the action ↔ move mapping and the target, independently of
    exploration). With the old (0, 1) position input the fit drifted to errors of several units."""
    from learned.dqn.nets import q_all
    from learned.gridenv import GridDynamics, position_table
    from learned.rewards import RewardConfig, build_grid_reward

    w = wall_world()
    reward = build_grid_reward(w, RewardConfig(model="traditional"))
    cfg = DQNConfig(head=head, algo="ddqn", batch_size=64, target_update=100)
    tr = BatchedDQNTrainer(w, cfg, [3, 4], reward=reward)
    dyn = GridDynamics.from_world(w)
    free = ~w.occ.ravel()
    free[dyn.goal_flat] = False
    s = np.repeat(np.flatnonzero(free), 8)
    a = np.tile(np.arange(8), int(free.sum()))
    s2, c, g = dyn.step(s, a)
    r = reward.step_reward(s, s2, c, g)
    for i in range(len(s)):
        tr.replay.add(np.full(2, s[i]), np.full(2, a[i]), np.full(2, r[i]), np.full(2, s2[i]), np.full(2, c[i] | g[i]))
    for _ in range(6000):
        tr._update()
    q_star = value_iteration(w, reward, cfg.gamma)
    with torch.no_grad():
        q = q_all(tr.online, head, torch.from_numpy(position_table(w.shape)).expand(2, -1, -1)).numpy()
    err = np.abs(q[:, free] - q_star[free][None])
    assert (err.mean(axis=(1, 2)) < 0.08).all() and (err.max(axis=(1, 2)) < 0.4).all(), err.max(axis=(1, 2))
    # the learned greedy action is (near-)optimal in most cells
    qs = q_star[free]
    chosen = qs[np.arange(len(qs))[None, :], q[:, free].argmax(-1)]
    assert ((chosen >= qs.max(1)[None] - 0.05).mean(1) > 0.85).all()


def test_literal_reading_optimum_hovers_and_is_reported_trapped():
    """Under the literal cumulative reading, circling next to the goal pays more than arriving
    (learned/rewards.py): the exactly optimal policy never arrives, and the greedy evaluation
    must call it trapped (a revisited state), not crashed or reached."""
    from learned.rewards import RewardConfig, build_grid_reward

    w = World(np.zeros((6, 6), dtype=bool), start=(0, 0), goal=(5, 5), name="open6")
    q_star = value_iteration(w, build_grid_reward(w, RewardConfig(model="cumulative", reading="literal")), 0.95)
    roll = greedy_policy_rollout(w, lambda f: q_star[f].argmax(-1))
    assert roll.outcomes == [Outcome.TRAPPED]
    last = roll.paths[0][-1]
    assert max(abs(last[0] - 5), abs(last[1] - 5)) <= 2          # it hovers near the goal
    q_pot = value_iteration(w, build_grid_reward(w, RewardConfig(model="cumulative", reading="potential")), 0.95)
    assert greedy_policy_rollout(w, lambda f: q_pot[f].argmax(-1)).outcomes == [Outcome.REACHED]


def test_agents_learn_the_optimal_route_on_a_small_open_world():
    """The regression the equivalence test could not see: on an open 6 × 6 world with the
    traditional reward, agents must learn to reach the goal greedily in 150 episodes, by routes at
    most twice value iteration's optimum (some within one move of it: the value gap between
    routes of k and k + 2 moves is only about 10% under γ = 0.95). With the old (0, 1) input and
    100-update target delay, 0 of 8 reached at 100 episodes. How many of 16 reach depends on the
    machine's float path (MKL picks its kernels by CPU, and learning amplifies the rounding):
    8 / 16 measured on an AVX2 machine, 5 of the first 8 with MKL_CBWR=COMPATIBLE; the bounds
    below sit well under both and well over the regression's 0."""
    from learned.rewards import RewardConfig, build_grid_reward

    w = World(np.zeros((6, 6), dtype=bool), start=(0, 0), goal=(5, 5), name="open6")
    rc = RewardConfig(model="traditional")
    res = BatchedDQNTrainer(w, DQNConfig(head="action-out", episodes=150), list(range(16)), reward_config=rc).run()
    best = optimal_steps(value_iteration(w, build_grid_reward(w, rc), 0.95), w)
    reached = [k for k, o in enumerate(res.rollout.outcomes) if o is Outcome.REACHED]
    assert len(reached) >= 4, res.outcome_counts()
    moves = np.array([len(res.rollout.paths[k]) - 1 for k in reached])
    assert (moves <= 2 * best).all() and moves.min() <= best + 1, (moves, best)
    assert res.success[:, -20:].mean() > 0.25


def test_agent_in_batch_equals_agent_alone():
    """Finished agents leave the batch at different times; no agent may notice."""
    w = small_world()
    cfg = tiny_config(episodes=10)
    batch = BatchedDQNTrainer(w, cfg, [7, 8, 9], reward=TableReward(w)).run()
    assert len(set(batch.steps.sum(1).tolist())) > 1      # they did finish at different steps
    for k, seed in enumerate([7, 8, 9]):
        alone = BatchedDQNTrainer(w, cfg, [seed], reward=TableReward(w)).run()
        np.testing.assert_array_equal(batch.steps[k], alone.steps[0])
        np.testing.assert_array_equal(batch.success[k], alone.success[0])
        for pb, pa in zip(batch.params, alone.params):
            np.testing.assert_allclose(pb[k].numpy(), pa[0].numpy(), rtol=1e-5, atol=1e-6)
    assert batch.outcome_counts() == {"reached": sum(o is Outcome.REACHED for o in batch.rollout.outcomes),
                                      "trapped": sum(o is Outcome.TRAPPED for o in batch.rollout.outcomes),
                                      "crashed": sum(o is Outcome.CRASHED for o in batch.rollout.outcomes)}


def _bits(t: torch.Tensor) -> np.ndarray:
    return t.contiguous().numpy().view(np.int32)


def test_hot_columns_of_rowcol_and_of_other_tables():
    """The one-hot row-and-column table is read as its ones' columns; no other table is."""
    from learned.dqn.nets import hot_columns
    from learned.gridenv import input_table

    cols = hot_columns(input_table((3, 4), "rowcol")).numpy()
    assert cols.tolist()[5] == [1, 4 + 1]          # cell 5 = row 1, column 1: column block, then row block
    assert hot_columns(input_table((3, 4), "position")) is None
    overlapping = np.zeros((2, 3), np.float32)
    overlapping[0, [0, 1]] = overlapping[1, [1, 2]] = 1.0   # column 1 holds a second one and a first one
    assert hot_columns(overlapping) is None
    assert hot_columns(np.array([[1, 0], [1, 1]], np.float32)) is None   # one one, then two


@pytest.mark.parametrize("shape", [(20, 20), (26, 26), (7, 13)])
def test_hot_first_layer_equals_the_matrix_product_bit_for_bit(shape):
    """The row lookup gives the dense product's exact bits, forward and for the weight gradient."""
    from learned.dqn.nets import HotInput, first_layer, first_layer_grad, hot_columns
    from learned.gridenv import input_table

    table = torch.from_numpy(input_table(shape, "rowcol"))
    cols = hot_columns(table.numpy())
    g = torch.Generator().manual_seed(3)
    m, k, d = 5, 37, table.shape[1]
    states = torch.randint(0, table.shape[0], (m, k), generator=g)
    w, b = torch.randn(m, d, 128, generator=g), torch.randn(m, 1, 128, generator=g)
    hot, dense = HotInput(cols[states], d), table[states]
    np.testing.assert_array_equal(_bits(first_layer(w, b, hot)), _bits(torch.baddbmm(b, dense, w)))
    grad = torch.randn(m, k, 128, generator=g)
    np.testing.assert_array_equal(_bits(first_layer_grad(hot, grad)), _bits(torch.bmm(dense.transpose(1, 2), grad)))


def test_one_forward_over_s_and_s2_gives_the_same_td_gradient():
    """Double DQN's forward pass over s and s' at once: the TD loss and gradients of two passes."""
    from learned.dqn.nets import forward, td_grads

    g = torch.Generator().manual_seed(5)
    params = [torch.randn(4, 6, 32, generator=g), torch.randn(4, 1, 32, generator=g),
              torch.randn(4, 32, 32, generator=g), torch.randn(4, 1, 32, generator=g),
              torch.randn(4, 32, 8, generator=g), torch.randn(4, 1, 8, generator=g)]
    x, x2 = torch.randn(4, 9, 6, generator=g), torch.randn(4, 9, 6, generator=g)
    actions, y = torch.randint(0, 8, (4, 9), generator=g), torch.randn(4, 9, generator=g)
    loss, grads = td_grads(params, "action-out", x, actions, y)
    loss2, grads2 = td_grads(params, "action-out", x, actions, y, fwd=forward(params, torch.cat([x, x2], 1)))
    np.testing.assert_array_equal(_bits(loss), _bits(loss2))
    for a, b in zip(grads, grads2):
        np.testing.assert_array_equal(_bits(a), _bits(b))


def test_trainer_with_the_row_lookup_equals_the_dense_input(monkeypatch):
    """A whole DDQN run on the one-hot input: same weights, returns and losses, bit for bit, as with
    the dense first layer (the stored runs' numbers do not depend on the fast path)."""
    import learned.dqn.nets as nets

    w = small_world()
    cfg = DQNConfig(algo="ddqn", head="action-out", inputs="rowcol", hidden=(16, 16), episodes=12, crash="refuse",
                    step_cap="HW", update_every=2, eval_every=4, keep="best", converge_on="greedy")
    fast = BatchedDQNTrainer(w, cfg, [3, 4, 5], reward=TableReward(w))
    assert fast.net_inputs.cols is not None
    res_fast = fast.run()
    monkeypatch.setattr(nets, "hot_columns", lambda table: None)
    dense = BatchedDQNTrainer(w, cfg, [3, 4, 5], reward=TableReward(w))
    assert dense.net_inputs.cols is None
    res_dense = dense.run()
    assert res_fast.losses.size > 0
    np.testing.assert_array_equal(res_fast.returns, res_dense.returns)
    np.testing.assert_array_equal(res_fast.losses, res_dense.losses)
    for a, b in zip(res_fast.params, res_dense.params):
        np.testing.assert_array_equal(_bits(a), _bits(b))
