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
from learned.dqn.rng import EXPLORE, SAMPLE, AgentStreams, init_seed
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
    k = pos.shape[0]
    x = torch.cat([pos[:, None, :].expand(k, 8, 2), torch.from_numpy(MOVE_DXDY).expand(k, 8, 2)], -1)
    return net(x.reshape(k * 8, 4)).reshape(k, 8)


def reference_train(world: World, cfg: DQNConfig, seed: int, reward) -> tuple[list[float], RefQ]:
    """Straightforward single-agent DQN / Double DQN following the documented order and draws."""
    env = GridNavEnv(world, reward=reward, step_cap=cfg.step_cap, crash=cfg.crash)
    W = world.shape[1]
    explore = AgentStreams(np.array([seed]), EXPLORE)
    sample = AgentStreams(np.array([seed]), SAMPLE)
    online = RefQ(layer_sizes(cfg.head, cfg.hidden), seed)
    target = copy.deepcopy(online)
    opt = torch.optim.Adam(online.parameters(), lr=cfg.lr, betas=cfg.adam_betas, eps=cfg.adam_eps)
    buf: list[tuple] = []
    pos_next = 0
    losses: list[float] = []
    updates = 0
    flat_of = lambda cell: cell[0] * W + cell[1]  # noqa: E731
    from learned.gridenv import position_table
    pos = torch.from_numpy(position_table(world.shape))
    for ep in range(cfg.episodes):
        eps = float(cfg.epsilon(ep))
        obs, info = env.reset()
        s = flat_of(info["cell"])
        while True:
            u = explore.uniform(2)[0]
            if u[0] < eps:
                a = int(math.floor(u[1] * 8))
            else:
                with torch.no_grad():
                    a = int(ref_q_all(online, cfg.head, torch.from_numpy(obs)[None])[0].argmax())
            obs, r, term, trunc, info = env.step(a)
            s2 = flat_of(info["cell"])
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


@pytest.mark.parametrize("algo,head,crash", [("dqn", "action-in", "end"), ("ddqn", "action-in", "refuse"),
                                             ("dqn", "action-out", "refuse"), ("ddqn", "action-out", "end")])
def test_batched_matches_plain_single_agent(algo, head, crash):
    w = small_world()
    cfg = tiny_config(algo=algo, head=head, crash=crash, episodes=20, hidden=(16, 16))
    seed = 12345
    res = BatchedDQNTrainer(w, cfg, [seed], reward=TableReward(w)).run()
    ref_losses, ref_net = reference_train(w, res.config, seed, TableReward(w))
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


def test_save_load_round_trip_plans_same_path(tmp_path):
    w = small_world()
    res = BatchedDQNTrainer(w, tiny_config(episodes=5), [5, 6], reward=TableReward(w)).run()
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


def _open_world() -> World:
    occ = np.zeros((6, 6), dtype=bool)
    occ[1:5, 3] = True
    return World(occ, start=(2, 0), goal=(3, 5), name="open6")


@pytest.mark.slow
def test_sb3_and_trapbench_reach_comparable_success():
    from learned.rewards import RewardConfig
    from learned.sb3_reference import train_sb3_agents

    w = _open_world()
    cfg = DQNConfig(head="action-out", episodes=120)
    rc = RewardConfig(model="cumulative", reading="potential")
    ours = BatchedDQNTrainer(w, cfg, list(range(8)), reward_config=rc).run()
    sb3 = train_sb3_agents(w, cfg, list(range(4)), reward_config=rc, jobs=1)
    ours_rate = ours.success[:, -20:].mean()
    sb3_rate = sb3.success[:, -20:].mean()
    assert ours_rate > 0.5 and sb3_rate > 0.5
    assert abs(ours_rate - sb3_rate) < 0.3
