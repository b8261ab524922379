"""The batched DDPG trainer against a plain per-agent reference (nn.LSTM / nn.Linear), its agents'
independence from their batch-mates, determinism, the replay's sequences and bad configs."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from continuous_agents import assert_cli_exits_2, assert_entry_stores_trainer_rollouts

from learned.ddpg import DDPGConfig, preset, train_ddpg
from learned.ddpg.losses import ddpg_losses, n_step_targets
from learned.ddpg.nets import NetShape, actor, init_nets
from learned.ddpg.reference import RefActor, RefCritic, ref_losses, ref_sample, stacked_grad, stacked_name
from learned.ddpg.replay import SequenceBatch, SequenceReplay
from learned.rewards import RewardConfig
from worldgen.errors import ParameterError

OPEN = "trap:size=12,traps=0,walls=0"
SHAPE = NetShape(obs_dim=7, actor_hidden=(5, 6), lstm=4, critic_pre=(5,), critic_hidden=(6,))
FF = NetShape(obs_dim=7, actor_hidden=(5, 6), lstm=0, critic_pre=(), critic_hidden=(6,))


def _batch(m, b, t, d, seed):
    g = torch.Generator().manual_seed(seed)
    obs = torch.rand(m, b, t + 1, d, generator=g)
    act = torch.rand(m, b, t, 2, generator=g) * 2 - 1
    rew = torch.randn(m, b, t, generator=g)
    term = (torch.rand(m, b, t, generator=g) < 0.2).float()
    train = (torch.rand(m, b, t, generator=g) < 0.8).float()
    return obs, act, rew, term, train


@pytest.mark.parametrize("shape,split,stored,lam", [(SHAPE, 0, False, 0.0), (SHAPE, 3, True, 0.0), (FF, 0, False, 0.0),
                                                    (SHAPE, 3, True, 0.3), (FF, 0, False, 0.3)])
def test_losses_and_gradients_match_plain_modules(shape, split, stored, lam):
    """Losses and every gradient equal the plain modules', without and with the μ penalty λ."""
    m, b, t = 3, 4, 7
    online = init_nets(shape, [1, 2, 3], [4, 5, 6])
    target = init_nets(shape, [7, 8, 9], [10, 11, 12])
    for p in list(online[0].values()) + list(online[1].values()):
        p.requires_grad_(True)
    obs, act, rew, term, train = _batch(m, b, t, shape.obs_dim, 0)
    states = (None, None)
    if stored:
        g = torch.Generator().manual_seed(1)
        states = tuple((torch.randn(m, b, shape.lstm, generator=g), torch.randn(m, b, shape.lstm, generator=g))
                       for _ in range(2))
    lc, la = ddpg_losses(*online, *target, shape, obs, act, rew, term, train, 0.95, states, split, lam)
    (lc.sum() + la.sum()).backward()
    for k in range(m):
        a, c = RefActor(online[0], shape, k), RefCritic(online[1], shape, k)
        at, ct = RefActor(target[0], shape, k), RefCritic(target[1], shape, k)
        sk = tuple(None if s is None else (s[0][k][None].contiguous(), s[1][k][None].contiguous()) for s in states)
        rc, ra = ref_losses(a, c, at, ct, obs[k], act[k], rew[k], term[k], train[k], 0.95, sk, split, lam)
        assert torch.allclose(lc[k], rc, rtol=1e-5, atol=1e-6) and torch.allclose(la[k], ra, rtol=1e-5, atol=1e-6)
        (rc + ra).backward()
        for ref, net in ((a, online[0]), (c, online[1])):
            for name, p in ref.named_parameters():
                if name == "lstm.bias_hh_l0":
                    continue
                got = net[stacked_name(name)].grad[k]
                want = stacked_grad(name, p.grad)
                assert torch.allclose(got, want, rtol=1e-4, atol=1e-6), (name, (got - want).abs().max())


def test_feed_forward_target_actor_on_the_next_observations_only_gives_the_same_bits():
    """Feed-forward: μ' runs on o_1 … o_T only; the critic target is bit for bit the one from
    running μ' over o_0 … o_T and dropping step 0 (each row of a batched product is its own)."""
    from learned.ddpg.nets import critic_head

    m, b, t = 3, 50, 1
    online = init_nets(FF, [1, 2, 3], [4, 5, 6])
    target = init_nets(FF, [7, 8, 9], [10, 11, 12])
    obs, act, rew, term, train = _batch(m, b, t, FF.obs_dim, 4)
    lc, _ = ddpg_losses(*online, *target, FF, obs, act, rew, term, train, 0.95)
    with torch.no_grad():
        a_all = actor(target[0], FF, obs)[0]
        y = rew + 0.95 * (1.0 - term) * critic_head(target[1], FF, obs[:, :, 1:], a_all[:, :, 1:])
        q = critic_head(online[1], FF, obs[:, :, :t], act)
        want = (train * (q - y) ** 2).sum(dim=(1, 2)) / train.sum(dim=(1, 2)).clamp(min=1.0)
    assert lc.detach().numpy().tobytes() == want.numpy().tobytes()


def _n_step_loop(rew, term, train, q_next, gamma, n):
    """n-step targets written as a plain loop over every agent, sequence and trained step."""
    y = torch.zeros_like(rew)
    m, b, t = rew.shape
    for i, j, s in np.ndindex(m, b, t):
        if not train[i, j, s]:
            continue
        total, k = 0.0, s
        while True:
            total += gamma ** (k - s) * float(rew[i, j, k])
            if term[i, j, k]:
                break
            if k - s + 1 == n or k + 1 == t or not train[i, j, k + 1]:
                total += gamma ** (k - s + 1) * float(q_next[i, j, k])
                break
            k += 1
        y[i, j, s] = total
    return y


@pytest.mark.parametrize("n", [1, 2, 3, 5, 20])
def test_n_step_targets_match_a_plain_loop(n):
    """n-step returns cut at a terminal (no bootstrap), at the last trained step and at the window's end."""
    m, b, t = 2, 5, 9
    g = torch.Generator().manual_seed(n)
    rew, q_next = torch.randn(m, b, t, generator=g), torch.randn(m, b, t, generator=g)
    term = torch.zeros(m, b, t)
    train = torch.zeros(m, b, t)
    ends = [[9, 4, 6, 1, 9], [3, 9, 7, 5, 2]]          # trained steps are a prefix after the burn-in
    for i, j in np.ndindex(m, b):
        train[i, j, (i + j) % 3:ends[i][j]] = 1
        if j % 2 and ends[i][j] < t:
            term[i, j, ends[i][j] - 1] = 1            # the episode ended by a terminal there, else by the cap
    got = n_step_targets(rew, term, train, q_next, 0.9, n)
    want = _n_step_loop(rew, term, train, q_next, 0.9, n)
    assert torch.allclose(got * train, want, atol=1e-6) and torch.isfinite(got).all()
    if n == 1:
        assert torch.allclose(got * train, (rew + 0.9 * (1 - term) * q_next) * train, atol=1e-6)


def test_n_step_losses_on_replayed_windows_match_the_loop():
    """Through the losses: the critic loss with n = 3 on the replay's own windows equals the loop's targets'."""
    shape = SHAPE
    online = init_nets(shape, [1], [2])
    target = init_nets(shape, [3], [4])
    r = SequenceReplay(1, 1000, shape.obs_dim, shape.lstm, initial=8)
    g = np.random.default_rng(0)
    for step in range(40):
        done = np.array([step % 7 == 6 or step % 11 == 10])
        r.add(g.random((1, shape.obs_dim), dtype=np.float32), g.uniform(-1, 1, (1, 2)), g.normal(size=1),
              done & (step % 2 == 0), done, g.random((1, shape.obs_dim), dtype=np.float32),
              g.normal(size=(1, 4, shape.lstm)).astype(np.float32))
    bt = r.sample(g.random((1, 6)), "window", 5, burn_in=2)
    obs, act, rew, term, train = (torch.from_numpy(np.asarray(x, dtype=np.float32)) for x in
                                  (bt.obs, bt.act, bt.rew, bt.term, bt.train))
    st = torch.from_numpy(bt.state)
    states = ((st[:, :, 0].contiguous(), st[:, :, 1].contiguous()), (st[:, :, 2].contiguous(), st[:, :, 3].contiguous()))
    lc, _ = ddpg_losses(*online, *target, shape, obs, act, rew, term, train, 0.9, states, 2, 0.0, 3)
    with torch.no_grad():
        from learned.ddpg.losses import deterministic, unroll
        from learned.ddpg.nets import critic_head, critic_history
        a_next = unroll(lambda o, s, n: deterministic(target[0], shape, o, s, n), obs, states[0], 0)
        z_t = unroll(lambda o, s, n: critic_history(target[1], shape, o, s), obs, states[1], 0)
        q_next = critic_head(target[1], shape, z_t[:, :, 1:], a_next[:, :, 1:])
        z = unroll(lambda o, s, n: critic_history(online[1], shape, o, s), obs[:, :, :-1], states[1], 2)
        q = critic_head(online[1], shape, z, act)
    y = _n_step_loop(rew, term, train, q_next, 0.9, 3)
    assert train.sum() > 0 and torch.allclose(lc[0], ((q - y) ** 2 * train).sum() / train.sum(), rtol=1e-5)


def test_lstm_backward_passes_gradcheck():
    from learned.ddpg.nets import _SequenceLSTM

    g = torch.Generator().manual_seed(3)
    args = [torch.randn(*s, generator=g, dtype=torch.float64, requires_grad=True)
            for s in ((2, 3, 4, 20), (2, 3, 5), (2, 3, 5), (2, 5, 20))]
    assert torch.autograd.gradcheck(_SequenceLSTM.apply, args)


def test_actor_output_matches_plain_modules_step_by_step():
    a, _ = init_nets(SHAPE, [3, 4], [5, 6])
    obs = torch.rand(2, 1, 9, SHAPE.obs_dim, generator=torch.Generator().manual_seed(2))
    full, _ = actor(a, SHAPE, obs)
    state, steps = None, []
    for t in range(9):  # the acting path: one step at a time with the carried state
        out, state = actor(a, SHAPE, obs[:, :, t:t + 1], state)
        steps.append(out)
    assert torch.allclose(torch.cat(steps, 2), full, atol=1e-6)
    for k in range(2):
        ref, _ = RefActor(a, SHAPE, k)(obs[k])
        assert torch.allclose(full[k], ref, atol=1e-6)


def test_init_follows_pytorch_default_bounds():
    a, c = init_nets(SHAPE, [1], [2])
    assert a["fc0.w"].abs().max() <= 1 / np.sqrt(7) and a["fc0.w"].abs().max() > 0.5 / np.sqrt(7)
    assert a["lstm.w_hh"].abs().max() <= 1 / np.sqrt(4) and a["lstm.b"].abs().max() <= 2 / np.sqrt(4)
    assert not torch.equal(init_nets(SHAPE, [1], [2])[0]["fc0.w"], init_nets(SHAPE, [3], [2])[0]["fc0.w"])


def test_replay_sequences_stay_in_their_episode():
    r = SequenceReplay(2, 1000, 1, initial=4)
    # agent 0: episodes of 3 and 2 steps; agent 1: one of 5 steps (truncated)
    ends = [[0, 0, 1, 0, 1], [0, 0, 0, 0, 1]]
    for t in range(5):
        obs = np.array([[10 * t], [100 + t]], np.float32)
        done = np.array([ends[0][t], ends[1][t]], bool)
        r.add(obs, np.zeros((2, 2)), np.array([t, t]), np.array([done[0], False]), done, obs + 0.5)
    assert list(r.size) == [7, 6]
    b = r.sample(np.full((2, 1), 0.99), "episode", 10)   # the last slot: agent 0's second episode
    assert b.mask[0, 0].tolist()[:3] == [True, True, False] and b.obs[0, 0, :3, 0].tolist() == [30, 40, 40.5]
    assert b.mask[1, 0].sum() == 5 and b.obs[1, 0, 5, 0] == 104.5 and b.term[1, 0].sum() == 0
    b = r.sample(np.full((2, 1), 0.3), "window", 2, burn_in=1)   # agent 0's slot 2: its first episode's last step
    assert b.obs[0, 0, 0, 0] == 20 and b.mask[0, 0].tolist() == [True, False, False]
    assert b.train[0, 0].tolist() == [False, False, False]   # a stored state, not fresh: burn-in is not trained


@pytest.mark.parametrize("mode,length,burn_in", [("window", 1, 0), ("window", 3, 2), ("episode", 9, 0)])
def test_replay_sample_matches_fancy_indexing(mode, length, burn_in):
    rng = np.random.default_rng(3)
    m, d, h = 3, 4, 2
    r = SequenceReplay(m, 40, d, state_width=h, initial=4)   # grows, then wraps its ring
    for step in range(70):
        done = rng.random(m) < 0.15
        r.add(rng.random((m, d), dtype=np.float32), rng.random((m, 2)) * 2 - 1, rng.standard_normal(m),
              done & (rng.random(m) < 0.5), done, rng.random((m, d), dtype=np.float32),
              rng.random((m, 4, h), dtype=np.float32))
        if step in (20, 69):
            u = rng.random((m, 6))
            got = r.sample(u, mode, length, burn_in)
            want = ref_sample(r, u, mode, length, burn_in)
            for name in (f.name for f in dataclasses.fields(SequenceBatch)):
                g, w = getattr(got, name), getattr(want, name)
                if w is None:
                    assert g is None, name
                else:
                    assert g.shape == w.shape and g.dtype == w.dtype and np.array_equal(g, w), name
    assert r.allocated == 40 and int(r.pos.max()) > 40


@pytest.mark.parametrize("name", ["cpu", "cpu-recurrent"])
def test_agent_independent_of_batch_mates(name):
    cfg = preset(name, episodes=6, learning_starts=40, update_every=2, group_size=3)
    rc = RewardConfig(model="cumulative", reading="potential")
    alone = train_ddpg(OPEN, cfg, [11], rc)
    mates = train_ddpg(OPEN, cfg, [5, 11, 7], rc)
    diff = max(float((alone.params[k][0] - mates.params[k][1]).abs().max()) for k in alone.params)
    assert diff <= 1e-5, diff
    critic, critics = alone.extra["critic"], mates.extra["critic"]   # the result keeps each agent's own critic
    assert max(float((critic[k][0] - critics[k][1]).abs().max()) for k in critic) <= 1e-5
    assert critics["out.w"][0].ne(critics["out.w"][1]).any()
    assert np.array_equal(alone.success[0], mates.success[1]) and np.array_equal(alone.steps[0], mates.steps[1])
    assert mates.params["out.w"][0].ne(mates.params["out.w"][1]).any()


def test_same_seed_same_result_window_mode():
    cfg = preset("cpu-recurrent", episodes=4, learning_starts=40, bptt="window", window=4, burn_in=2, group_size=2)
    a = train_ddpg(OPEN, cfg, [1, 2, 3])
    b = train_ddpg(OPEN, cfg, [1, 2, 3])
    assert all(torch.equal(a.params[k], b.params[k]) for k in a.params)
    assert np.array_equal(a.returns, b.returns) and np.isfinite(a.losses[~np.isnan(a.losses)]).all()
    assert a.losses.shape[0] > 0 and [o.value for o in a.rollout.outcomes] == [o.value for o in b.rollout.outcomes]


def test_feed_forward_trains_and_evaluates():
    res = train_ddpg(OPEN, preset("cpu-v1", episodes=3, learning_starts=20, lstm=0), [4, 5])
    assert res.success.shape == (2, 3) and len(res.rollout.outcomes) == 2 and "lstm.w_ih" not in res.params
    assert np.nanmin(res.epsilon) >= 0.05 and res.epsilon[0, 0] == 1.0   # Table 5's σ 1.0 → 0.05
    res = train_ddpg(OPEN, preset("cpu", episodes=3, learning_starts=20), [4, 5])
    assert "lstm.w_ih" not in res.params and np.allclose(res.epsilon, 0.1)   # cpu: σ 0.1 throughout


@pytest.mark.parametrize("kw", [{"lstm": -1}, {"bptt": "truncated"}, {"tau": 0.0}, {"tau": 2.0}, {"gamma": 1.5},
                                {"lr_actor": 0}, {"actor_hidden": ()}, {"batch_size": 0}, {"group_size": 0},
                                {"sigma_min": 2.0}, {"crash": "bounce"}, {"map": "seen"}, {"target_every": 0},
                                {"window": 0}, {"burn_in": -1}, {"critic_pre": (), "lstm": 8},
                                {"warmup": "random"}, {"start": "anywhere"}, {"mu_penalty": -1e-3},
                                {"mu_penalty": float("nan")}, {"mu_penalty": True},
                                {"n_step": 0}, {"n_step": 3, "lstm": 0}])
def test_bad_config_is_parameter_error(kw):
    with pytest.raises(ParameterError):
        DDPGConfig(**kw)


def test_the_recurrent_cpu_preset_trains_whole_episodes():
    """Measured (docs/ddpg.md, "Episode or window BPTT"): RDPG's whole-episode BPTT learned the open
    world better than R2D2 windows at the same exploration, so cpu-recurrent takes it; FRSVG keeps windows
    (its "fast" reading)."""
    from learned.frsvg.config import preset as frsvg_preset

    assert preset("cpu-recurrent").bptt == "episode" and preset("cpu-recurrent").lstm == 64
    assert frsvg_preset("cpu-recurrent").bptt == "window" and preset("cpu-v1").bptt == "window"


def test_bad_preset_and_gamma_mismatch():
    with pytest.raises(ParameterError):
        preset("gpu")
    with pytest.raises(ParameterError):
        train_ddpg(OPEN, preset("cpu", episodes=1, gamma=0.9), [1], RewardConfig(reading="potential", gamma=0.95))


EXP = """
name = "ddpg"
worlds = ["trap:size=12,traps=0,walls=0"]
[[agent]]
algo = "ddpg"
label = "DDPG-RS-SD"
agents = 2
config = { reward = "cumulative", reading = "potential", rs = "soft", episodes = 3, learning_starts = 20, lstm = 8 }
"""


def test_backend_runs_an_experiment_entry_like_any_planner(tmp_path):
    direct = train_ddpg(OPEN, preset("cpu", episodes=3, learning_starts=20, lstm=8), [0, 1],
                        RewardConfig(model="cumulative", reading="potential", rs="soft"))
    exp = assert_entry_stores_trainer_rollouts(tmp_path, EXP, "ddpg", direct, OPEN)
    assert exp.cells()[0].entry.config()["resolved"]["preset"] == "cpu"


def test_cli_train_ddpg_end_to_end(tmp_path, capsys):
    import json

    from evaluation.cli.main import main

    out = tmp_path / "run"
    code = main(["train", OPEN, "--agent", "ddpg", "--reward", "cumulative", "--rs", "soft", "--agents", "2",
                 "--episodes", "3", "--preset", "cpu", "--batch-size", "4", "-o", str(out), "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    assert s["agents"] == 2 and s["reached"] + s["trapped"] + s["crashed"] == 2
    assert s["config"]["lstm"] == 0 and s["config"]["batch_size"] == 4 and s["reward"]["rs"] == "soft"
    saved = torch.load(out / "actors.pt", weights_only=True)
    assert saved["params"]["out.w"].shape == (2, 64, 2) and np.load(out / "curves.npz")["epsilon"].shape == (2, 3)


@pytest.mark.parametrize("argv", [
    ["--agent", "ddpg", "--head", "action-out"], ["--agent", "ddpg", "--step-cap", "HW"],
    ["--agent", "ddpg", "--settings", "competent"], ["--preset", "cpu"], ["--agent", "ddpg", "--preset", "gpu"],
    ["--agent", "ddpg", "--bptt", "none"], ["--agent", "ddpg", "--batch-size", "0"],
    ["--agent", "ddpg", "--start", "sideways"], ["--agent", "frsvg", "--start", "anywhere"],
])
def test_cli_ddpg_bad_input_exits_2(argv, capsys):
    assert_cli_exits_2([OPEN, *argv], capsys)


def test_random_starts_train_from_drawn_cells_and_evaluate_from_the_world_start():
    res = train_ddpg(OPEN, preset("cpu", episodes=4, learning_starts=20, lstm=8, start="random"), [3, 4])
    start = np.asarray(res.world.cell_to_xy(res.world.start))
    assert res.config.start == "random"
    assert all(np.array_equal(p[0], start) for p in res.rollout.paths)
    fixed = train_ddpg(OPEN, preset("cpu", episodes=4, learning_starts=20, lstm=8, start="fixed"), [3, 4])
    assert not np.array_equal(res.steps, fixed.steps)     # other starts, other episodes


def test_start_key_of_an_experiment_entry_and_the_cli(capsys):
    import json

    from evaluation.cli.main import main
    from evaluation.learned_backends import DDPGBackend

    be = DDPGBackend("ddpg")
    assert be.split({"start": "random"})[0].start == "random"
    assert "start" not in be.resolved({"preset": "cpu-v1"})["ddpg"]     # at its old value: run keys stay valid
    assert be.resolved({"preset": "cpu-v1", "start": "random"})["ddpg"]["start"] == "random"
    assert be.resolved({})["ddpg"]["start"] == "random"                   # the cpu preset's exploring starts
    assert main(["train", OPEN, "--agent", "ddpg", "--preset", "cpu-v1", "--start", "random", "--agents", "1",
                 "--episodes", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["config"]["start"] == "random"
    assert main(["train", OPEN, "--agent", "ddpg", "--start", "fixed", "--agents", "1", "--episodes", "2",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["config"]["start"] == "fixed"


def test_rowcol_inputs_add_a_one_hot_column_and_row_and_reach_the_planner(tmp_path):
    """``inputs = rowcol``: the paper's 40 inputs unchanged, then a one-hot of the cell's column
    (x) and row (y); the trained actors' first layer reads 40 + W + H inputs, and the harness's
    rollout through the planner (its own env, built from the run's config) is the trainer's."""
    from learned.uavenv import UAVConfig, UAVCore
    from worldgen.registry import load_world

    world = load_world("env1")
    plain, rc = UAVCore(world, 2, UAVConfig()), UAVCore(world, 2, UAVConfig(inputs="rowcol"))
    rc.pos[1] = [7.9, 20.2]                                  # column 7, row 20 (x = column, y = row)
    o, p = rc.observations(), plain.observations()
    assert o.shape == (2, 40 + 26 + 26) and np.array_equal(o[0, :40], p[0])
    assert o[0, 40:].nonzero()[0].tolist() == [2, 26 + 12]   # the start (12, 2): column 2, row 12
    assert o[1, 40:].nonzero()[0].tolist() == [7, 26 + 20] and o[:, 40:].sum() == 4
    direct = train_ddpg(OPEN, preset("cpu", episodes=3, learning_starts=20, inputs="rowcol"), [0, 1])
    assert direct.params["fc0.w"].shape == (2, 40 + 12 + 12, 64)
    assert_entry_stores_trainer_rollouts(tmp_path, EXP.replace('lstm = 8 }', 'lstm = 0, inputs = "rowcol" }'),
                                         "ddpg", train_ddpg(OPEN, preset("cpu", episodes=3, learning_starts=20,
                                                                         lstm=0, inputs="rowcol"), [0, 1],
                                                            RewardConfig(model="cumulative", reading="potential",
                                                                         rs="soft")), OPEN)
    with pytest.raises(ParameterError):
        DDPGConfig(inputs="onehot")
