"""The ``entry`` region-segmentation reading in the grid MDP: the entry-border rule (hand-checked),
the state ids and observations, single vs batched env, check_env, the trainer, save/load and the
planner, SB3, the CLI and the evaluation backend."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from learned.agent_io import load_agents, save_agents
from learned.agent_planner import GridAgentPlanner
from learned.batched_env import BatchedGridEnv
from learned.dqn import BatchedDQNTrainer, DQNConfig
from learned.gridenv import EntryTracking, GridNavEnv, grid_dynamics, observation_width, position_table
from learned.rewards import RewardConfig, build_grid_reward
from worldgen.planning import Budget
from worldgen.registry import load_world
from worldgen.segmentation import SegmentationParams, segment
from worldgen.world import World

from test_dqn import _one_thread  # noqa: F401  (autouse: one torch thread)

ENTRY = RewardConfig(rs="hard", rs_reading="entry", region=4, parts=1)


def wall_world() -> World:
    """7×7, regions of side 4 (stride 3, 2×2 regions), λ = 1: R0 rows/cols 0–3 (config A), R1 rows
    0–3 × cols 3–6 (config B), R2, R3 below. A wall on row 1, cols 3–6 cuts R1's top row off from
    the rest of R1; R1's left border (cells (0,3), (1,3), (2,3) in config B) still joins its bottom
    border through (2,3)."""
    occ = np.zeros((7, 7), dtype=bool)
    occ[1, 3:7] = True
    return World(occ, start=(0, 1), goal=(6, 6), name="entry7")


def test_entry_rule_hand_checked():
    w = wall_world()
    n, W = 49, 7
    dyn = grid_dynamics(w, reward_config=ENTRY)
    assert dyn.num_states == n * 5 and dyn.obs_dim == 3 and dyn.start_state == 1
    seg = segment(w.occ, SegmentationParams(4, 1))
    st = lambda r, c, j: r * W + c + n * (j + 1)  # noqa: E731

    def step(state: int, action: int) -> tuple[int, int, int]:
        tr = dyn.transition(np.array([state]), np.array([action]))
        return int(tr.next_state[0]), int(tr.prev_entry[0]), int(tr.entry[0])

    # moves: 0 N, 1 S, 2 W, 3 E. East along row 0 from the start: inside R0 no entry yet;
    # (0, 3) belongs to R1 and is its top-left corner, which config B gives to the left side (k = 3).
    assert step(st(0, 1, -1), 3) == (st(0, 2, -1), -1, -1)
    assert step(st(0, 2, -1), 3) == (st(0, 3, 3), -1, int(seg.node_of[1, 3]))
    assert int(seg.node_of[1, 3]) == int(seg.node_of[0, 1]) == 7   # one node: R0's right = R1's left part
    assert step(st(0, 3, 3), 3) == (st(0, 4, 3), 7, 7)               # inside R1 the entry stays
    assert step(st(0, 3, 3), 1) == (st(0, 3, 3), 7, 7)               # crash into (1, 3): nothing changes
    assert step(st(2, 2, 1), 5) == (st(2, 2, 1), 7, 7)               # nor a crash into another region
    # back west into R0: (0, 2) is on R0's top side (config A keeps the start corner) -> k = 0, node 0
    assert step(st(0, 3, 3), 2) == (st(0, 2, 0), 7, int(seg.node_of[0, 0]))
    # from (2, 3) (R1) west to (2, 2), inside R0: the landing cell is not on R0's perimeter, the cell
    # it came from is on R0's right side (k = 1) -> the same node 7
    assert step(st(2, 3, -1), 2) == (st(2, 2, 1), -1, 7)
    # from (2, 2) south-east to (3, 3): R3's top-left corner, config A -> top side (k = 0)
    assert step(st(2, 2, 1), 7)[0] == st(3, 3, 0)

    # The reward: at (0, 4) the Markov multiplier is 0 (its component, R1's top row, does not touch
    # the bottom border where the line to the goal leaves R1), but entered through the left border,
    # which reaches the bottom one through (2, 3), C(R1, left, bottom) = 1: hard RS pays R there.
    gr = build_grid_reward(w, ENTRY)
    assert gr.multiplier[0, 4] == 0 and gr.base[0, 4] > 0
    rewards = {}
    for reading in ("markov", "entry"):
        env = GridNavEnv(w, reward_config=RewardConfig(rs="hard", rs_reading=reading, region=4, parts=1))
        obs, info = env.reset()
        got = [env.step(a) for a in (3, 3, 3)]
        rewards[reading] = [g[1] for g in got]
        if reading == "entry":
            np.testing.assert_allclose(obs, [2 * 1.5 / 7 - 1, 2 * 0.5 / 7 - 1, -1.0], rtol=1e-6)
            assert [g[0][2] for g in got] == pytest.approx([-1.0, 0.75, 0.75])   # 2 (3 + 0.5) / 4 - 1
            assert [g[4]["state"] for g in got] == [st(0, 2, -1), st(0, 3, 3), st(0, 4, 3)]
    assert rewards["markov"][2] == 0.0
    assert rewards["entry"][2] == pytest.approx(gr.base[0, 4])
    assert rewards["markov"][:2] == pytest.approx(rewards["entry"][:2])


@pytest.mark.parametrize("shape,region,parts", [((7, 7), 4, 1), ((20, 20), 6, 2), ((26, 26), 6, 2),
                                                ((11, 17), 3, 2), ((24, 13), 5, 3), ((9, 30), 8, 7)])
def test_every_region_change_enters_through_a_border_holding_the_landing_or_left_cell(shape, region, parts):
    occ = np.zeros(shape, dtype=bool)
    seg = segment(occ, SegmentationParams(region, parts))
    tracking = EntryTracking.from_segmentation(seg)
    h, w = shape
    owner = seg.owner_map()
    for reg in seg.regions:                                   # border_index against the region's own parts
        ks = np.full((reg.rows[1] - reg.rows[0], reg.cols[1] - reg.cols[0]), -1)
        for bp in reg.borders:
            ks[bp.cells[:, 0] - reg.rows[0], bp.cells[:, 1] - reg.cols[0]] = bp.index
        rr, cc = np.mgrid[reg.rows[0]:reg.rows[1], reg.cols[0]:reg.cols[1]]
        np.testing.assert_array_equal(seg.border_index(reg.id, rr, cc), ks)
        assert (seg.border_index(reg.id, np.array([reg.rows[0] - 1, reg.rows[1]]), reg.cols[0]) == -1).all()
    cells_of = {}
    changes = 0
    for r in range(h):
        for c in range(w):
            assert owner[r, c] == seg.region_of((r, c))
            for a, (dr, dc) in enumerate([(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)]):
                nr, nc = r + dr, c + dc
                j = int(tracking.moves[r * w + c, a])
                if not (0 <= nr < h and 0 <= nc < w) or owner[nr, nc] == owner[r, c]:
                    assert j == -1
                    continue
                changes += 1
                node = int(tracking.node[nr * w + nc + h * w * (j + 1)])
                assert node == seg.node_of[owner[nr, nc], j]
                if node not in cells_of:
                    cells_of[node] = {tuple(x) for x in seg.node_cells(node).tolist()}
                on_landing = (nr, nc) in cells_of[node]
                assert on_landing or (r, c) in cells_of[node]
                # the landing cell's own border when it has one in the new region
                assert on_landing or seg.border_index(owner[nr, nc], nr, nc) < 0
    assert changes > 0


def test_markov_state_is_the_cell():
    w = wall_world()
    for rc in (RewardConfig(), RewardConfig(rs="hard"), {"rs": "none", "rs_reading": "entry"}):
        dyn = grid_dynamics(w, reward_config=rc)
        assert dyn.entry is None and dyn.num_states == 49 and observation_width(rc) == 2
        np.testing.assert_array_equal(dyn.observations(), position_table(w.shape))
        if isinstance(rc, RewardConfig):
            assert GridNavEnv(w, reward_config=rc).observation_space.shape == (2,)
    assert observation_width(ENTRY) == 3 and observation_width({"rs": "soft", "rs_reading": "entry"}) == 3


def test_observation_table_indexed_by_state_id():
    w = wall_world()
    dyn = grid_dynamics(w, reward_config=ENTRY)
    obs = dyn.observations()
    assert obs.shape == (49 * 5, 3) and obs.dtype == np.float32
    assert (obs >= -1).all() and (obs < 1).all()
    pos = position_table(w.shape)
    for j in range(-1, 4):
        block = obs[49 * (j + 1): 49 * (j + 2)]
        np.testing.assert_array_equal(block[:, :2], pos)
        assert (block[:, 2] == (-1.0 if j < 0 else 2 * (j + 0.5) / 4 - 1)).all()


@pytest.mark.parametrize("rc", [ENTRY, RewardConfig(rs="soft", reading="potential", rs_reading="entry")])
def test_check_env_with_entry(rc):
    env = GridNavEnv(wall_world(), reward_config=rc)
    assert env.observation_space.shape == (3,)
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize("crash", ["end", "refuse"])
def test_batched_env_matches_single_env_under_entry(crash):
    w = load_world("fig13")
    rc = RewardConfig(rs="hard", reading="potential", rs_reading="entry")
    m = 6
    benv = BatchedGridEnv(w, m, reward_config=rc, step_cap=60, crash=crash)
    envs = [GridNavEnv(w, reward_config=rc, step_cap=60, crash=crash) for _ in range(m)]
    for e in envs:
        e.reset()
    benv.reset()
    obs_table = benv.dynamics.observations()
    rng = np.random.default_rng(5)
    n = benv.dynamics.num_cells
    seen_entries = set()
    for _ in range(400):
        a = rng.integers(0, 8, size=m)
        st = benv.step(a)
        for k, e in enumerate(envs):
            obs, r, term, trunc, info = e.step(int(a[k]))
            assert st.reward[k] == pytest.approx(r, abs=1e-12)
            assert st.terminated[k] == term and st.truncated[k] == trunc
            assert int(st.next_state[k]) == info["state"] and int(st.next_flat[k]) == int(st.next_state[k]) % n
            np.testing.assert_array_equal(obs_table[st.next_state[k]], obs)
            seen_entries.add(int(st.next_state[k]) // n - 1)
            if term or trunc:
                e.reset()
        assert st.state.tolist() == [e._state for e in envs]
    assert len(seen_entries) > 3                            # the random walks did cross regions


def small_entry_world() -> tuple[World, RewardConfig]:
    occ = np.zeros((7, 7), dtype=bool)
    occ[1:5, 3] = True
    return World(occ, start=(0, 0), goal=(6, 6), name="wall7"), RewardConfig(rs="soft", rs_reading="entry",
                                                                                 region=3, parts=2)


@pytest.mark.parametrize("head", ["action-in", "action-out"])
def test_trainer_under_entry_saves_loads_and_plans_the_same_path(head, tmp_path):
    w, rc = small_entry_world()
    cfg = DQNConfig(head=head, hidden=(16, 16), episodes=6, step_cap=30, batch_size=8, capacity=400, target_update=5)
    tr = BatchedDQNTrainer(w, cfg, [1, 2, 3], reward_config=rc)
    assert tr.obs.shape == (49 * 9, 3) and tr.replay.state_dtype == np.uint16 and tr.target_q.shape == (3, 49 * 9, 8)
    stored = []                                             # largest stored state id, during training
    res = tr.run(lambda p: stored.append(int(tr.replay.s[:, : tr.replay.size].max(initial=0))), progress_every=1)
    assert res.params[0].shape[1] == (5 if head == "action-in" else 3)
    assert max(stored) >= 49                                # transitions with an entry border were stored
    assert res.reward_config["rs_reading"] == "entry"
    bundle = load_agents(save_agents(tmp_path / "agents.pt", res))
    assert bundle.reward_config == res.reward_config and bundle.params[0].shape == res.params[0].shape
    for k in range(3):
        out = GridAgentPlanner(bundle, k).plan(w, Budget(), seed=0)
        assert out.outcome is res.rollout.outcomes[k]
        assert out.cells == [tuple(map(int, c)) for c in res.rollout.paths[k]]


def test_agent_file_with_wrong_observation_width_is_rejected(tmp_path):
    from worldgen.errors import FileFormatError

    w, rc = small_entry_world()
    cfg = DQNConfig(hidden=(8,), episodes=1, step_cap=5, batch_size=4, capacity=50)
    res = BatchedDQNTrainer(w, cfg, [4], reward_config=rc).run()
    path = save_agents(tmp_path / "agents.pt", res)
    d = torch.load(path, weights_only=True)
    d["reward_config"]["rs_reading"] = "markov"           # claims 2-wide observations, weights are 3-wide
    torch.save(d, tmp_path / "markov.pt")
    with pytest.raises(FileFormatError, match="2-wide"):
        load_agents(tmp_path / "markov.pt")


def test_sb3_trains_on_the_three_wide_observation():
    pytest.importorskip("stable_baselines3")
    from learned.sb3_reference import train_sb3_agents

    w, rc = small_entry_world()
    cfg = DQNConfig(head="action-out", hidden=(16,), episodes=3, step_cap=20, batch_size=8, capacity=200)
    res = train_sb3_agents(w, cfg, [0], reward_config=rc, jobs=1)
    assert res.params[0].shape == (1, 3, 16) and res.reward_config["rs_reading"] == "entry"
    assert len(res.rollout.outcomes) == 1


def test_cli_train_with_entry_reading(tmp_path, capsys):
    from evaluation.cli.main import main

    out = tmp_path / "run"
    code = main(["train", "fig13", "--rs", "hard", "--rs-reading", "entry", "--agents", "2", "--episodes", "2",
                 "--step-cap", "15", "--batch-size", "8", "-o", str(out), "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    assert s["reward"]["rs_reading"] == "entry" and s["agents"] == 2
    bundle = load_agents(out / "agents.pt")
    assert bundle.params[0].shape[1] == 5                   # action-in: x, y, j, dx, dy
    plans = [GridAgentPlanner(bundle, k).plan(load_world("fig13"), Budget(steps=15)) for k in range(2)]
    assert [p.outcome.value for p in plans] == list(np.load(out / "curves.npz")["outcome"])


def test_evaluation_backend_passes_the_entry_reading_through():
    from evaluation.learned_backends import DQNBackend

    w, _ = small_entry_world()
    backend = DQNBackend("dqn")
    config = {"rs": "soft", "rs_reading": "entry", "region": 3, "parts": 2, "episodes": 2, "hidden": "8x8",
              "step_cap": 10, "batch_size": 4, "capacity": 100}
    assert backend.resolved(config)["reward"]["rs_reading"] == "entry"
    runs = backend.train(w, config, (1, 2), Budget())
    assert len(runs) == 2 and all(r.result.cells[0] == w.start for r in runs)
