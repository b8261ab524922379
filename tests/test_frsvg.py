"""The batched FRSVG trainer against a plain per-agent RSVG(0) reference (nn.LSTM / nn.Linear and
the losses written out again), its stochastic head, its agents' independence from their
batch-mates, determinism, bad configs, the harness backend and the CLI."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from continuous_agents import assert_cli_exits_2, assert_entry_stores_trainer_rollouts

from learned.ddpg import DDPGConfig
from learned.ddpg import preset as ddpg_preset
from learned.ddpg.losses import ddpg_losses
from learned.ddpg.nets import NetShape, actor, actor_raw, init_nets
from learned.ddpg.reference import RefActor, RefCritic, stacked_grad, stacked_name
from learned.ddpg.trainer import gaussian
from learned.frsvg import FRSVGAlgorithm, FRSVGConfig, preset, train_frsvg
from learned.frsvg.losses import frsvg_losses
from learned.rewards import RewardConfig
from learned.rng import EXPLORE, AgentStreams
from worldgen.errors import ParameterError
from worldgen.registry import load_world

OPEN = "trap:size=12,traps=0,walls=0"
SHAPE = NetShape(obs_dim=7, actor_hidden=(5, 6), lstm=4, critic_pre=(5,), critic_hidden=(6,), actor_out=4)
FF = NetShape(obs_dim=7, actor_hidden=(5, 6), lstm=0, critic_pre=(), critic_hidden=(6,), actor_out=4)
#: Narrow σ bounds (a cap falling from e^0.3 to e^-0.1 over 5 episodes, a floor e^-0.2), so some of
#: the random nets' log σ outputs are clamped and some are not.
CFG = FRSVGConfig(gamma=0.9, log_std_init=0.1, log_std_min=-0.2, sigma_start=math.exp(0.3),
                  sigma_min=math.exp(-0.1), sigma_episodes=5)
#: The three agents' finished episodes: caps e^0.3, e^0.1, e^-0.1.
EPISODES = np.array([0, 2, 7])


def ref_policy(raw: torch.Tensor, nu: torch.Tensor, cfg: FRSVGConfig, episodes: int
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """a = tanh(μ + σ ν), σ = exp(clamp(raw log σ + init, min, ln cap)), cap linear in the episodes;
    and the per-step actor-loss penalty λ ½ mean μ² + α log π(a|h) (the Normal's log-density of the
    pre-squash sample minus Σ ln(1 − a² + 1e-6))."""
    frac = min(episodes / (cfg.sigma_episodes - 1), 1.0)
    cap = math.log(cfg.sigma_start + (cfg.sigma_min - cfg.sigma_start) * frac)
    mu = raw[..., :2]
    std = torch.exp(torch.clamp(raw[..., 2:] + cfg.log_std_init, cfg.log_std_min, cap))
    u = mu + std * nu
    a = torch.tanh(u)
    logp = torch.distributions.Normal(mu, std).log_prob(u).sum(-1) - torch.log(1 - a ** 2 + 1e-6).sum(-1)
    return a, cfg.mu_penalty * (mu[..., 0] ** 2 + mu[..., 1] ** 2) / 4 + cfg.entropy_coef * logp


def run(fn, obs, state, split):
    """``fn`` over the time axis (dim 1) of one agent's sequences, the state detached after ``split`` steps."""
    if split <= 0:
        return fn(obs, state)[0]
    first, s = fn(obs[:, :split], state)
    return torch.cat([first, fn(obs[:, split:], None if s is None else (s[0].detach(), s[1].detach()))[0]], 1)


def ref_losses(a, c, at, ct, cfg, episodes, obs, act, rew, term, train, nu_next, nu, states, split):
    """One agent's RSVG(0) critic and actor losses with plain modules (docs/frsvg.md)."""
    t = act.shape[1]
    sa, sc = states
    with torch.no_grad():
        a_next = ref_policy(run(at.raw, obs, sa, 0), nu_next, cfg, episodes)[0]
        y = rew + cfg.gamma * (1 - term) * ct.head(run(ct.history, obs, sc, 0)[:, 1:], a_next[:, 1:])
    z = run(c.history, obs[:, :t], sc, split)
    a_pi, penalty = ref_policy(run(a.raw, obs[:, :t], sa, split), nu, cfg, episodes)
    n = train.sum().clamp(min=1)
    lc = (train * (c.head(z, act) - y) ** 2).sum() / n
    for p in c.parameters():
        p.requires_grad_(False)
    la = (train * (penalty - c.head(z.detach(), a_pi))).sum() / n
    for p in c.parameters():
        p.requires_grad_(True)
    return lc, la


def _batch(m, b, t, d, seed):
    g = torch.Generator().manual_seed(seed)
    obs = torch.rand(m, b, t + 1, d, generator=g)
    act = torch.rand(m, b, t, 2, generator=g) * 2 - 1
    rew = torch.randn(m, b, t, generator=g)
    term = (torch.rand(m, b, t, generator=g) < 0.2).float()
    train = (torch.rand(m, b, t, generator=g) < 0.8).float()
    nu_next = torch.randn(m, b, t + 1, 2, generator=g)
    nu = torch.randn(m, b, t, 2, generator=g)
    return obs, act, rew, term, train, nu_next, nu


def _nets(shape):
    online = init_nets(shape, [1, 2, 3], [4, 5, 6])
    target = init_nets(shape, [7, 8, 9], [10, 11, 12])
    for p in list(online[0].values()) + list(online[1].values()):
        p.requires_grad_(True)
    return online, target


#: The optional actor-loss terms (docs/frsvg.md): none (RSVG(0)), the μ penalty, the entropy bonus, both.
OPTIONS = [{}, {"mu_penalty": 0.3}, {"entropy_coef": 0.05}, {"mu_penalty": 0.3, "entropy_coef": 0.05}]


@pytest.mark.parametrize("options", OPTIONS)
@pytest.mark.parametrize("shape,split,stored", [(SHAPE, 0, False), (SHAPE, 3, True), (FF, 0, False)])
def test_losses_and_gradients_match_plain_reference(shape, split, stored, options):
    cfg = replace(CFG, **options)
    m, b, t = 3, 4, 7
    online, target = _nets(shape)
    obs, act, rew, term, train, nu_next, nu = _batch(m, b, t, shape.obs_dim, 0)
    states = (None, None)
    if stored:
        g = torch.Generator().manual_seed(1)
        states = tuple((torch.randn(m, b, shape.lstm, generator=g), torch.randn(m, b, shape.lstm, generator=g))
                       for _ in range(2))
    raw = actor_raw(online[0], shape, obs)[0][..., 2:] + cfg.log_std_init
    cap = torch.tensor([0.3, 0.1, -0.1]).reshape(3, 1, 1, 1)
    assert (raw < cfg.log_std_min).any() and (raw > cap).any()   # both sides of the clamp are exercised
    assert ((raw > cfg.log_std_min) & (raw < cap)).any()
    lc, la = frsvg_losses(*online, *target, shape, cfg, obs, act, rew, term, train, nu_next, nu, EPISODES, states,
                          split)
    (lc.sum() + la.sum()).backward()
    for k in range(m):
        a, c = RefActor(online[0], shape, k), RefCritic(online[1], shape, k)
        at, ct = RefActor(target[0], shape, k), RefCritic(target[1], shape, k)
        sk = tuple(None if s is None else (s[0][k][None].contiguous(), s[1][k][None].contiguous()) for s in states)
        rc, ra = ref_losses(a, c, at, ct, cfg, int(EPISODES[k]), obs[k], act[k], rew[k], term[k], train[k],
                            nu_next[k], nu[k], sk, split)
        assert torch.allclose(lc[k], rc, rtol=1e-5, atol=1e-6) and torch.allclose(la[k], ra, rtol=1e-5, atol=1e-6)
        (rc + ra).backward()
        for ref, net in ((a, online[0]), (c, online[1])):
            for name, p in ref.named_parameters():
                if name == "lstm.bias_hh_l0":
                    continue
                got, want = net[stacked_name(name)].grad[k], stacked_grad(name, p.grad)
                assert torch.allclose(got, want, rtol=1e-4, atol=1e-6), (name, (got - want).abs().max())
    assert online[0]["out.w"].grad[:, :, 2:].abs().max() > 0   # the policy gradient reaches σ's outputs
    if options:   # the option changes the actor loss, not the critic loss
        plain = frsvg_losses(*online, *target, shape, CFG, obs, act, rew, term, train, nu_next, nu, EPISODES, states,
                             split)
        assert torch.equal(plain[0], lc) and not torch.allclose(plain[1], la)


def test_mu_penalty_is_half_the_mean_square_of_the_pre_squash_mean():
    """The μ penalty adds λ ½ (μ_v² + μ_ϑ²) / 2, averaged over the trained steps, to RSVG(0)'s actor loss."""
    online, target = _nets(SHAPE)
    obs, act, rew, term, train, nu_next, nu = _batch(3, 4, 6, SHAPE.obs_dim, 5)
    lam = 0.5
    base = frsvg_losses(*online, *target, SHAPE, CFG, obs, act, rew, term, train, 0 * nu_next, 0 * nu, EPISODES)[1]
    got = frsvg_losses(*online, *target, SHAPE, replace(CFG, mu_penalty=lam), obs, act, rew, term, train,
                       0 * nu_next, 0 * nu, EPISODES)[1]
    mu = actor_raw(online[0], SHAPE, obs[:, :, :6])[0][..., :2]
    want = base + lam * 0.5 * ((train * (mu ** 2).mean(-1)).sum(dim=(1, 2)) / train.sum(dim=(1, 2)))
    assert torch.allclose(got, want, rtol=1e-5, atol=1e-6)


def test_zero_noise_is_ddpg_on_the_mean_action():
    """With ν = ν' = 0 the stochastic policy is tanh(μ): FRSVG's losses are DDPG's on the same nets."""
    online, target = _nets(SHAPE)
    obs, act, rew, term, train, nu_next, nu = _batch(3, 4, 6, SHAPE.obs_dim, 5)
    got = frsvg_losses(*online, *target, SHAPE, CFG, obs, act, rew, term, train, 0 * nu_next, 0 * nu, EPISODES)
    want = ddpg_losses(*online, *target, SHAPE, obs, act, rew, term, train, CFG.gamma)
    assert all(torch.allclose(x, y, atol=1e-6) for x, y in zip(got, want))
    noisy = frsvg_losses(*online, *target, SHAPE, CFG, obs, act, rew, term, train, nu_next, nu, EPISODES)
    assert not torch.allclose(noisy[1], want[1])


def test_mean_action_and_exploring_sample():
    a, _ = init_nets(SHAPE, [3, 4], [5, 6])
    obs = torch.rand(2, 1, 1, SHAPE.obs_dim, generator=torch.Generator().manual_seed(2))
    raw = actor_raw(a, SHAPE, obs)[0][:, 0, 0]
    assert torch.allclose(actor(a, SHAPE, obs)[0][:, 0, 0], torch.tanh(raw[:, :2]))
    cfg = preset("cpu-v1", explore_noise="inside")   # Table 5's σ schedule as the cap
    algo = FRSVGAlgorithm(cfg.resolved(load_world(OPEN)))
    done = np.array([0, 150])                        # caps 1.0 and 1 − 0.95 · 150 / 299
    scale = algo.scale(raw, done)
    cap = np.array([1.0, 1.0 - 0.95 * 150 / 299])[:, None]
    sigma = np.minimum(np.exp(np.maximum(raw[:, 2:].detach().numpy().astype(np.float64), cfg.log_std_min)), cap)
    np.testing.assert_allclose(scale, sigma.mean(1), rtol=1e-6)
    assert np.all(sigma[0] > 0.5) and np.all(sigma <= cap + 1e-7)   # σ ≈ exp(0) = 1 at initialisation, capped
    got = algo.explore(raw, done, AgentStreams(np.array([7, 8]), EXPLORE))
    nu = gaussian(AgentStreams(np.array([7, 8]), EXPLORE))
    want = np.tanh(raw[:, :2].detach().numpy().astype(np.float64) + sigma * nu)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert np.all(np.abs(got) < 1)
    after = FRSVGAlgorithm(replace(cfg, explore_noise="after").resolved(load_world(OPEN)))
    got = after.explore(raw, done, AgentStreams(np.array([7, 8]), EXPLORE))
    want = np.clip(np.tanh(raw[:, :2].detach().numpy().astype(np.float64)) + sigma * nu, -1, 1)
    np.testing.assert_allclose(got, want, rtol=1e-6)
    np.testing.assert_allclose(after.scale(raw, done), scale)   # the same σ(h), only where the noise goes differs


def test_update_noise_does_not_depend_on_the_trimmed_length():
    algo = FRSVGAlgorithm(preset("cpu"))
    long = algo.noise(AgentStreams(np.array([1, 2]), 6), 3, 10, 10)
    short = algo.noise(AgentStreams(np.array([1, 2]), 6), 3, 10, 4)
    assert short[0].shape == (2, 3, 5, 2) and short[1].shape == (2, 3, 4, 2)
    assert torch.equal(short[0], long[0][:, :, :5]) and torch.equal(short[1], long[1][:, :, :4])
    assert not torch.equal(long[0][:, :, :10], long[1])   # ν' and ν are fresh, different draws
    z = long[0].numpy().ravel()
    assert abs(z.mean()) < 0.25 and abs(z.std() - 1) < 0.25
    ablation = FRSVGAlgorithm(preset("cpu", target_noise=False)).noise(AgentStreams(np.array([1, 2]), 6), 3, 10, 10)
    assert not ablation[0].any() and torch.equal(ablation[1], long[1])   # ν' = 0, ν unchanged


@pytest.mark.parametrize("bptt", ["episode", "window"])
def test_agent_independent_of_batch_mates(bptt):
    cfg = preset("cpu-recurrent", episodes=5, learning_starts=40, update_every=2, group_size=3, bptt=bptt)
    rc = RewardConfig(model="cumulative", reading="potential")
    alone = train_frsvg(OPEN, cfg, [11], rc)
    mates = train_frsvg(OPEN, cfg, [5, 11, 7], rc)
    diff = max(float((alone.params[k][0] - mates.params[k][1]).abs().max()) for k in alone.params)
    assert diff <= 1e-5, diff
    assert np.array_equal(alone.success[0], mates.success[1]) and np.array_equal(alone.steps[0], mates.steps[1])
    assert mates.params["out.w"][0].ne(mates.params["out.w"][1]).any()


def test_same_seed_same_result_and_sigma_curve():
    cfg = preset("cpu-v1", episodes=4, learning_starts=40, group_size=2)
    a = train_frsvg(OPEN, cfg, [1, 2, 3])
    b = train_frsvg(OPEN, cfg, [1, 2, 3])
    assert all(torch.equal(a.params[k], b.params[k]) for k in a.params)
    assert np.array_equal(a.returns, b.returns) and np.array_equal(a.epsilon, b.epsilon)
    assert a.losses.shape[0] > 0 and np.isfinite(a.losses[~np.isnan(a.losses)]).all()
    assert a.params["out.w"].shape == (3, 64, 4)
    cap = a.config.sigma(np.arange(4))
    assert np.all((a.epsilon >= 0.05 - 1e-6) & (a.epsilon <= cap + 1e-6)) and np.all(a.epsilon[:, 0] > 0.5)


def test_feed_forward_trains_and_evaluates():
    res = train_frsvg(OPEN, preset("cpu", episodes=3, learning_starts=20, lstm=0), [4, 5])
    assert res.success.shape == (2, 3) and len(res.rollout.outcomes) == 2 and "lstm.w_ih" not in res.params


def test_presets_read_fast_as_windows_from_the_stored_state():
    paper, rec, cpu = preset("paper"), preset("cpu-recurrent"), preset("cpu")
    assert paper.bptt == rec.bptt == "window" and paper.update_every == 1 and rec.update_every == 4
    assert paper.lstm == 256 and paper.tau == 0.001 and rec.lstm == 64 and rec.window == 8
    assert cpu.lstm == 0 and cpu.update_every == 1 and cpu.sigma_start == cpu.sigma_min == 0.1   # feed-forward
    assert math.isclose(math.exp(paper.log_std_min), 0.05) and paper.log_std_init == 0.0
    # the paper preset is RSVG(0) as read; the cpu preset takes the two options it learns with (docs/frsvg.md)
    assert (paper.explore_noise, paper.entropy_coef, paper.mu_penalty) == ("inside", 0.0, 0.0)
    assert (cpu.explore_noise, cpu.entropy_coef, cpu.mu_penalty) == ("after", 0.0, 1e-3)
    assert (rec.explore_noise, rec.entropy_coef) == ("after", 0.0)
    assert (preset("cpu-v1").explore_noise, preset("cpu-v1").entropy_coef) == ("after", 0.01)


@pytest.mark.parametrize("kw", [{"log_std_min": 0.0}, {"log_std_init": float("inf")}, {"sigma_min": 0.0},
                                {"log_std_min": float("nan")}, {"log_std_init": True}, {"lstm": -1},
                                {"bptt": "truncated"}, {"tau": 0.0}, {"sigma_min": 2.0}, {"target_noise": 1},
                                {"mu_penalty": -1e-3}, {"mu_penalty": float("nan")}, {"mu_penalty": True},
                                {"entropy_coef": -0.1}, {"entropy_coef": float("inf")}, {"explore_noise": "before"}])
def test_bad_config_is_parameter_error(kw):
    with pytest.raises(ParameterError):
        FRSVGConfig(**kw)


def test_bad_preset_and_wrong_config_class():
    with pytest.raises(ParameterError):
        preset("gpu")
    with pytest.raises(TypeError):
        FRSVGConfig(log_std_max=0.5)   # the cap is the σ schedule, not a fixed bound
    with pytest.raises(ParameterError, match="FRSVGConfig"):
        train_frsvg(OPEN, ddpg_preset("cpu", episodes=1), [1])
    assert not isinstance(preset("cpu"), DDPGConfig)


EXP = """
name = "frsvg"
worlds = ["trap:size=12,traps=0,walls=0"]
[[agent]]
algo = "frsvg"
label = "FRSVG-RS"
agents = 2
config = { reward = "cumulative", reading = "potential", rs = "hard", episodes = 3, learning_starts = 20, lstm = 8 }
"""


def test_backend_runs_an_experiment_entry_like_any_planner(tmp_path):
    direct = train_frsvg(OPEN, preset("cpu", episodes=3, learning_starts=20, lstm=8), [0, 1],
                         RewardConfig(model="cumulative", reading="potential", rs="hard"))
    exp = assert_entry_stores_trainer_rollouts(tmp_path, EXP, "frsvg", direct, OPEN)
    resolved = exp.cells()[0].entry.config()["resolved"]
    assert resolved["preset"] == "cpu" and resolved["frsvg"]["log_std_init"] == 0.0 and "frsvg_revision" in resolved


def test_backend_refuses_ddpg_keys_and_unknown_presets():
    from evaluation.learned_backends import FRSVGBackend

    with pytest.raises(ParameterError, match="eps_start"):
        FRSVGBackend("frsvg").split({"eps_start": 0.5})
    with pytest.raises(ParameterError, match="FRSVG preset"):
        FRSVGBackend("frsvg").split({"preset": "gpu"})
    agent, rew = FRSVGBackend("frsvg").split({"preset": "paper", "reward": "traditional", "actor_hidden": "32x32"})
    assert agent.actor_hidden == (32, 32) and agent.lstm == 256 and rew.model == "traditional"


def test_cli_train_frsvg_end_to_end(tmp_path, capsys):
    import json

    from evaluation.cli.main import main

    out = tmp_path / "run"
    code = main(["train", OPEN, "--agent", "frsvg", "--reward", "cumulative", "--rs", "soft", "--agents", "2",
                 "--episodes", "3", "--preset", "cpu", "--batch-size", "4", "-o", str(out), "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    assert s["agent"] == "frsvg" and s["agents"] == 2 and s["reached"] + s["trapped"] + s["crashed"] == 2
    assert s["config"]["bptt"] == "window" and s["config"]["log_std_min"] == pytest.approx(math.log(0.05))
    assert s["reward"]["rs"] == "soft" and s["config"]["batch_size"] == 4
    saved = torch.load(out / "actors.pt", weights_only=True)
    assert saved["format"] == "trapbench-frsvg-actors" and saved["params"]["out.w"].shape == (2, 64, 4)
    eps = np.load(out / "curves.npz")["epsilon"]
    assert eps.shape == (2, 3) and np.all((eps >= 0.05 - 1e-6) & (eps <= 1.0 + 1e-6))


@pytest.mark.parametrize("argv", [
    ["--agent", "frsvg", "--head", "action-out"], ["--agent", "frsvg", "--step-cap", "HW"],
    ["--agent", "frsvg", "--settings", "competent"], ["--agent", "frsvg", "--preset", "gpu"],
    ["--agent", "frsvg", "--bptt", "none"], ["--agent", "frsvg", "--batch-size", "0"],
    ["--agent", "frsvg", "--eps-start", "0.5"], ["--agent", "frsvg", "--rs-reading", "entry", "--rs", "hard"],
])
def test_cli_frsvg_bad_input_exits_2(argv, capsys):
    assert_cli_exits_2([OPEN, *argv], capsys)
