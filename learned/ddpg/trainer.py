"""Train M independent (recurrent) actor-critic agents at once on one continuous world: DDPG, and
FRSVG (:mod:`learned.frsvg`) through the same loop, replay and update with its own :class:`Algorithm`.

Agents are split into groups of ``group_size`` (consecutive seeds); each group stacks its agents'
actor, critic, target networks, Adam state (elementwise) and replay rows, so its working set stays
in the cache (100 agents × LSTM 256 in one stack is slower per agent than groups of about 10,
docs/ddpg.md). One :class:`learned.batched_uav.BatchedUAVEnv` steps all M agents. Per agent: its own
weights (from its seed's INIT stream), noise (EXPLORE stream, Box–Muller), replay draws (SAMPLE
stream), σ schedule by its own finished-episode count. Nothing couples agents but float rounding
of the stacked kernels (docs/ddpg.md gives the measured size).

Per lockstep step, for every agent still training:

1. the actor's exploring action on its observation and recurrent state (:meth:`Algorithm.explore`;
   DDPG: μ(h_t) plus Gaussian noise σ·z in the normalised box, clipped to [-1, 1]²), mapped to [v, ϑ]
   (:func:`learned.ddpg.nets.to_env_action`); with ``warmup = uniform``, before learning starts, a
   uniform point of the box instead (SB3's warm-up);
2. the env step; the transition stored in the agent's sequence replay (with the recurrent states
   the agent entered o_t with, in window mode); the actor's state reset where the episode ended;
3. once ``learning_starts`` lockstep steps are done (every agent has stored at least as many
   transitions; counting steps, not an agent's slots, keeps the start the same for every batch), on every ``update_every``-th step (the same steps
   for every agent), one update of the agent's group on ``batch_size`` sequences
   (:func:`learned.ddpg.losses.actor_critic_losses` with the algorithm's policy and noise), one
   Adam step for actor and critic, and every
   ``target_every`` updates the soft target update with τ.

An agent that has finished its episodes leaves its group (its weights are recorded, its group's
stacked tensors rebuilt without it); the env keeps stepping it with v = 0, which nothing reads.
The curves' ``epsilon`` is the exploration scale of each episode's first step (DDPG: its σ).
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Callable, Sequence

import numpy as np
import torch

from worldgen.errors import ParameterError
from worldgen.planning import Outcome
from worldgen.world import World

from learned.batched_uav import BatchedUAVEnv
from learned.checkpoint import Checkpoint, Resumable
from learned.dqn.numerics import flush_denormals
from learned.gridenv import RolloutResult, reward_config_dict
from learned.lockstep import EpisodeCurves, LockstepTrainer, Progress, TrainResult, check_gamma
from learned.metrics import episodes_to_converge
from learned.rewards import RewardConfig
from learned.rng import EXPLORE, INIT, NOISE, SAMPLE, AgentStreams, stream_key
from learned.uavenv import UAVConfig

from .config import ActorCriticConfig, DDPGConfig
from .losses import Policy, actor_critic_losses, deterministic, penalised
from .nets import (ACTION_DIM, Net, NetShape, actor, actor_raw, critic_history, init_nets, select, soft_update,
                   to_env_action, zero_state)
from .replay import SequenceReplay


def uav_config(cfg: ActorCriticConfig, reward: RewardConfig) -> UAVConfig:
    """The continuous world's settings an actor-critic config trains in (its ``start`` included;
    the evaluation rollouts replace it by the world's start)."""
    return UAVConfig(step_cap=cfg.step_cap, crash=cfg.crash, map=cfg.map, start=cfg.start, inputs=cfg.inputs,
                     reward=reward)


def net_shape(cfg: ActorCriticConfig, obs_dim: int, actor_out: int = ACTION_DIM) -> NetShape:
    return NetShape(obs_dim, cfg.actor_hidden, cfg.lstm, cfg.critic_pre, cfg.critic_hidden, actor_out)


def init_seeds(seeds: Sequence[int]) -> tuple[list[int], list[int]]:
    """Torch seeds of each agent's actor and critic initialisation (two draws of its INIT stream)."""
    keys = stream_key(np.asarray(seeds, dtype=np.uint64), INIT)
    mask = (1 << 63) - 1
    return [int(k) & mask for k in keys], [int(stream_key(k, 1)) & mask for k in keys]


def gaussian(streams: AgentStreams) -> np.ndarray:
    """(M, 2) standard normal draws, Box–Muller on two uniforms of each agent's stream."""
    u = streams.uniform(2)
    r = np.sqrt(-2.0 * np.log1p(-u[:, 0]))
    return np.stack([r * np.cos(2 * np.pi * u[:, 1]), r * np.sin(2 * np.pi * u[:, 1])], axis=1)


def normals(streams: AgentStreams, shape: tuple[int, ...]) -> torch.Tensor:
    """(M, *shape) float32 standard normal draws from each agent's stream (Box–Muller on pairs of
    uniforms; the shape's element count must be even)."""
    n = int(np.prod(shape))
    u = streams.uniform(n)
    r = np.sqrt(-2.0 * np.log1p(-u[:, : n // 2]))
    ang = 2 * np.pi * u[:, n // 2:]
    z = np.concatenate([r * np.cos(ang), r * np.sin(ang)], axis=1)
    return torch.from_numpy(z.astype(np.float32).reshape((-1,) + tuple(shape)))


class Algorithm:
    """What one actor-critic algorithm of the shared trainer decides: the actor's output width, the
    exploring action, the policy the losses use and that policy's noise. This one is DDPG:
    μ(h) plus the decaying Gaussian σ of :meth:`DDPGConfig.sigma`, no noise in the update."""

    name = "ddpg"
    config_class: type[ActorCriticConfig] = DDPGConfig
    actor_out = ACTION_DIM

    def __init__(self, cfg: Any) -> None:
        self.cfg = cfg

    def scale(self, raw: torch.Tensor, episodes_done: np.ndarray) -> np.ndarray:
        """The exploration scale (G,) of a step from the actor's raw outputs (G, actor_out) and the
        agents' finished episodes (DDPG: σ of its schedule)."""
        return self.cfg.sigma(episodes_done)

    def explore(self, raw: torch.Tensor, episodes_done: np.ndarray, streams: AgentStreams) -> np.ndarray:
        """Exploring actions (G, 2) in [-1, 1]² (float32) from the raw outputs."""
        mu = torch.tanh(raw[:, :ACTION_DIM]).numpy().astype(np.float64)
        noisy = mu + self.cfg.sigma(episodes_done)[:, None] * gaussian(streams)
        return np.clip(noisy, -1.0, 1.0).astype(np.float32)

    def policy(self, episodes_done: np.ndarray) -> Policy:
        """The policy the losses use for agents with ``episodes_done`` finished episodes (DDPG: μ(h),
        with the μ penalty when ``mu_penalty`` is set)."""
        return penalised(self.cfg.mu_penalty) if self.cfg.mu_penalty else deterministic

    def noise(self, streams: AgentStreams, batch: int, steps: int, t: int
              ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """The target's and the online policy's noise of an update on ``batch`` sequences of ``t``
        trained steps out of at most ``steps`` (DDPG: none)."""
        return None, None


def make_optimizer(actor_net: Net, critic_net: Net, cfg: ActorCriticConfig) -> torch.optim.Optimizer:
    """Adam over the stacked tensors (elementwise: each agent's step depends on its own moments)."""
    return torch.optim.Adam([{"params": list(actor_net.values()), "lr": cfg.lr_actor},
                             {"params": list(critic_net.values()), "lr": cfg.lr_critic}], fused=True)


class AgentGroup:
    """A stack of agents trained together: networks, targets, Adam, replay, streams, acting state."""

    def __init__(self, algo: Algorithm, shape: NetShape, seeds: Sequence[int], ids: np.ndarray) -> None:
        self.algo, self.cfg, self.shape = algo, algo.cfg, shape
        cfg = self.cfg
        self.ids = np.asarray(ids)
        a_seeds, c_seeds = init_seeds(seeds)
        self.actor, self.critic = init_nets(shape, a_seeds, c_seeds)
        for p in list(self.actor.values()) + list(self.critic.values()):
            p.requires_grad_(True)
        self.actor_t = {k: v.detach().clone() for k, v in self.actor.items()}
        self.critic_t = {k: v.detach().clone() for k, v in self.critic.items()}
        self.opt = make_optimizer(self.actor, self.critic, cfg)
        window = cfg.recurrent and cfg.bptt == "window"
        self.replay = SequenceReplay(len(seeds), cfg.capacity, shape.obs_dim, cfg.lstm if window else 0)
        s = np.asarray(seeds, dtype=np.uint64)
        self.explore, self.sample, self.noise = AgentStreams(s, EXPLORE), AgentStreams(s, SAMPLE), AgentStreams(s, NOISE)
        self.updates = 0
        m = len(seeds)
        self.a_state = zero_state(m, 1, cfg.lstm) if cfg.recurrent else None
        self.c_state = zero_state(m, 1, cfg.lstm) if window else None

    @property
    def size(self) -> int:
        return len(self.ids)

    def act(self, obs: np.ndarray, episodes_done: np.ndarray, uniform: bool = False
            ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Exploring normalised actions (G, 2) on observations (G, d) (``uniform``: uniform in the box
        instead, from the same stream), the states entered with (G, 4, H) in window mode (else
        None) and the exploration scale (G,). Advances the acting states."""
        o = torch.from_numpy(obs)[:, None, None, :]
        stored = None
        with torch.no_grad():
            if self.c_state is not None:
                stored = torch.cat([x[:, 0, None] for x in (*self.a_state, *self.c_state)], dim=1).numpy()
                _, self.c_state = critic_history(self.critic, self.shape, o, self.c_state)
            raw, self.a_state = actor_raw(self.actor, self.shape, o, self.a_state)
        scale = self.algo.scale(raw[:, 0, 0], episodes_done)
        if uniform:
            return (2.0 * self.explore.uniform(2) - 1.0).astype(np.float32), stored, scale
        return self.algo.explore(raw[:, 0, 0], episodes_done, self.explore), stored, scale

    def reset_states(self, done: np.ndarray) -> None:
        """Zero the acting states of the rows where an episode ended."""
        if self.a_state is None or not done.any():
            return
        keep = torch.from_numpy(~done).to(torch.float32)[:, None, None]
        self.a_state = tuple(x * keep for x in self.a_state)
        if self.c_state is not None:
            self.c_state = tuple(x * keep for x in self.c_state)

    def update(self) -> tuple[np.ndarray, np.ndarray]:
        """One gradient update of every agent of the group; returns (critic loss, actor loss) per agent."""
        cfg = self.cfg
        mode = cfg.bptt if cfg.recurrent else "window"
        length = cfg.step_cap if mode == "episode" else (cfg.window if cfg.recurrent else 1)
        burn = cfg.burn_in if (cfg.recurrent and mode == "window") else 0
        b = self.replay.sample(self.sample.uniform(cfg.batch_size), mode, length, burn)
        states: tuple[Any, Any] = (None, None)
        if b.state is not None:
            st = torch.from_numpy(b.state)
            states = ((st[:, :, 0].contiguous(), st[:, :, 1].contiguous()),
                      (st[:, :, 2].contiguous(), st[:, :, 3].contiguous()))
        noise = self.algo.noise(self.noise, cfg.batch_size, length + burn, b.act.shape[2])
        lc, la = actor_critic_losses(self.actor, self.critic, self.actor_t, self.critic_t, self.shape,
                                     torch.from_numpy(b.obs), torch.from_numpy(b.act), torch.from_numpy(b.rew),
                                     torch.from_numpy(b.term), torch.from_numpy(b.train.astype(np.float32)),
                                     cfg.gamma, states, burn, self.algo.policy(self.replay.episode), noise,
                                     cfg.n_step)
        self.opt.zero_grad(set_to_none=True)
        (lc.sum() + la.sum()).backward()
        self.opt.step()
        self.updates += 1
        if self.updates % cfg.target_every == 0:
            soft_update(self.actor_t, self.actor, cfg.tau)
            soft_update(self.critic_t, self.critic, cfg.tau)
        return lc.detach().numpy(), la.detach().numpy()

    def drop(self, keep: np.ndarray) -> None:
        """Keep only the rows where ``keep`` (the others' results are recorded); everything else carried over."""
        k = torch.from_numpy(np.flatnonzero(keep))
        new_a, new_c = select(self.actor, k), select(self.critic, k)
        for p in list(new_a.values()) + list(new_c.values()):
            p.requires_grad_(True)
        new_opt = make_optimizer(new_a, new_c, self.cfg)
        for old, new in zip(list(self.actor.values()) + list(self.critic.values()),
                            list(new_a.values()) + list(new_c.values())):
            st = self.opt.state.get(old)
            if st:
                new_opt.state[new] = {"step": st["step"].clone(), "exp_avg": st["exp_avg"][k].clone(),
                                      "exp_avg_sq": st["exp_avg_sq"][k].clone()}
        self.actor, self.critic, self.opt = new_a, new_c, new_opt
        self.actor_t, self.critic_t = select(self.actor_t, k), select(self.critic_t, k)
        self.replay.select(keep)
        for streams in (self.explore, self.sample, self.noise):
            streams.select(keep)
        if self.a_state is not None:
            self.a_state = tuple(x[k] for x in self.a_state)
        if self.c_state is not None:
            self.c_state = tuple(x[k] for x in self.c_state)
        self.ids = self.ids[keep]


class BatchedActorCriticTrainer(Resumable):
    """M agents of one actor-critic algorithm (``algorithm``), one per seed, in groups (module docstring)."""

    algorithm: type[Algorithm] = Algorithm

    def __init__(self, world: World | str, config: ActorCriticConfig, seeds: Sequence[int],
                 reward_config: RewardConfig | None = None) -> None:
        if len(seeds) < 1:
            raise ParameterError("need at least one agent seed")
        want = self.algorithm.config_class
        if not isinstance(config, want):
            raise ParameterError(f"config must be a {want.__name__}, got {type(config).__name__}")
        self.reward_config = reward_config or RewardConfig(gamma=config.gamma)
        check_gamma(self.reward_config, config.gamma)
        self.seeds = [int(s) for s in seeds]
        self.m = len(self.seeds)
        self.env = BatchedUAVEnv(world, self.m, uav_config(config, self.reward_config), seeds=self.seeds)
        self.world = self.env.world
        self.cfg = replace(config.resolved(self.world), step_cap=self.env.core.step_cap)
        self.algo = self.algorithm(self.cfg)
        self.shape = net_shape(self.cfg, self.env.obs_dim, self.algo.actor_out)
        g = self.cfg.group_size
        self.groups = [AgentGroup(self.algo, self.shape, self.seeds[i:i + g], np.arange(i, min(i + g, self.m)))
                       for i in range(0, self.m, g)]
        self.final_actor: dict[str, torch.Tensor] = {}
        self.final_critic: dict[str, torch.Tensor] = {}

    def _record_final(self, group: AgentGroup, rows: np.ndarray) -> None:
        """Copy the actors and critics of ``group``'s local ``rows`` into the result (global rows)."""
        loc, glob = torch.from_numpy(rows), torch.from_numpy(group.ids[rows])
        for final, net in ((self.final_actor, group.actor), (self.final_critic, group.critic)):
            if not final:
                final.update({k: torch.zeros((self.m,) + v.shape[1:]) for k, v in net.items()})
            with torch.no_grad():
                for k, v in net.items():
                    final[k][glob] = v[loc]

    def run(self, progress: Callable[[Progress], None] | None = None, progress_every: int = 200,
            max_env_steps: int | None = None, checkpoint: Checkpoint | None = None) -> TrainResult:
        """Train until every agent has finished its episodes (or ``max_env_steps`` lockstep steps).
        With a ``checkpoint`` the trainer saves itself there now and then; a trainer loaded from one
        continues where it was saved (:mod:`learned.checkpoint`, same bits)."""
        with flush_denormals():
            return self._train(progress, progress_every, max_env_steps, checkpoint)

    def _fresh_loop(self) -> dict[str, Any]:
        """The training loop's state before the first step (global rows)."""
        M, E = self.m, self.cfg.episodes
        return {"curves": EpisodeCurves(M, E), "done_eps": np.zeros(M, dtype=np.int64), "ep_crash": np.zeros(M, dtype=bool),
                "ep_scale": np.zeros(M),      # exploration scale of each episode's first step
                "fresh": np.ones(M, dtype=bool),   # the next step is an episode's first
                "losses": [], "obs": self.env.reset(), "env_steps": 0, "agent_steps": 0, "elapsed": 0.0}

    def _train(self, progress: Callable[[Progress], None] | None, progress_every: int,
               max_env_steps: int | None, checkpoint: Checkpoint | None = None) -> TrainResult:
        loop = self._resumed()
        if loop is None:
            if self.final_actor:
                raise ParameterError("this trainer has finished training; make a new one")
            loop = self._fresh_loop()
        cfg, M, E = self.cfg, self.m, self.cfg.episodes
        curves, done_eps, ep_crash, ep_scale = loop["curves"], loop["done_eps"], loop["ep_crash"], loop["ep_scale"]
        fresh, obs = loop["fresh"], loop["obs"]
        losses: list[np.ndarray] = loop["losses"]
        env_steps, agent_steps = loop["env_steps"], loop["agent_steps"]
        t0 = time.perf_counter() - loop["elapsed"]
        v_max = self.env.v_max
        while self.groups and (max_env_steps is None or env_steps < max_env_steps):
            actions = np.zeros((M, 2))
            norm: list[tuple[np.ndarray, np.ndarray | None]] = []
            uniform = cfg.warmup == "uniform" and env_steps < cfg.learning_starts
            for g in self.groups:
                a, stored, scale = g.act(obs[g.ids], done_eps[g.ids], uniform)
                norm.append((a, stored))
                actions[g.ids] = to_env_action(a, v_max)
                new = fresh[g.ids]
                ep_scale[g.ids[new]] = scale[new]
            st = self.env.step(actions)
            fresh = st.done.copy()
            env_steps += 1
            active = np.zeros(M, dtype=bool)
            for g in self.groups:
                active[g.ids] = True
            agent_steps += int(active.sum())
            ep_crash |= st.crashed
            fin = st.done & active
            if fin.any():
                k = np.flatnonzero(fin)
                curves.record(st, fin, k, done_eps[fin], ep_crash, ep_scale)
                done_eps[fin] += 1
            ep_crash[st.done] = False
            learn = (env_steps - 1) % cfg.update_every == 0
            row = np.full((2, M), np.nan, dtype=np.float32)
            for g, (a, stored) in zip(self.groups, norm):
                ids = g.ids
                g.replay.add(obs[ids], a, st.reward[ids], st.terminated[ids], st.done[ids], st.next_obs[ids], stored)
                g.reset_states(st.done[ids])
                if learn and env_steps >= cfg.learning_starts:
                    row[0, ids], row[1, ids] = g.update()
            if learn and not np.isnan(row).all():
                losses.append(row)
            obs = st.obs
            for g in list(self.groups):
                just = done_eps[g.ids] >= E
                if just.any():
                    self._record_final(g, np.flatnonzero(just))
                    if just.all():
                        self.groups.remove(g)
                    else:
                        g.drop(~just)
            if progress is not None and env_steps % progress_every == 0:
                progress(self._snapshot(env_steps, agent_steps, done_eps, curves.success, t0))
            if checkpoint is not None and self.groups and checkpoint.due():
                self._save(checkpoint, {**loop, "fresh": fresh, "obs": obs, "env_steps": env_steps,
                                        "agent_steps": agent_steps, "elapsed": time.perf_counter() - t0})
        wall = time.perf_counter() - t0
        for g in self.groups:  # stopped by max_env_steps: the current weights
            self._record_final(g, np.arange(g.size))
        if progress is not None:
            progress(self._snapshot(env_steps, agent_steps, done_eps, curves.success, t0))
        rollout = evaluate_greedy(self.final_actor, self.shape, self.world, uav_config(cfg, self.reward_config))
        loss_arr = np.array(losses, dtype=np.float32).reshape(-1, 2, M)
        return TrainResult(self.world, cfg, self.seeds, self.final_actor, curves.returns, curves.success,
                           curves.crashed, curves.steps, curves.epsilon, loss_arr[:, 0],
                           episodes_to_converge(curves.success, cfg.converge_window, cfg.converge_threshold),
                           rollout, agent_steps, env_steps, wall, reward_config_dict(self.reward_config),
                           extra={"actor_loss": loss_arr[:, 1], "shape": self.shape, "critic": self.final_critic})

    #: The progress snapshot of the grid trainers (reads ``cfg.converge_window`` and ``cfg.episodes``).
    _snapshot = LockstepTrainer._snapshot


class BatchedDDPGTrainer(BatchedActorCriticTrainer):
    """M (recurrent) DDPG agents (:class:`Algorithm`)."""

    algorithm = Algorithm


class DDPGPolicy:
    """One trained agent's deterministic actor (FRSVG's: its mean action tanh(μ)) as an ``obs -> [v, ϑ]`` callable with a recurrent
    state; :meth:`reset` starts a new episode (:class:`learned.uav_planner.ContinuousAgentPlanner` calls it)."""

    def __init__(self, net: Net, shape: NetShape, v_max: float) -> None:
        self.net = {k: v.detach() for k, v in net.items()}
        self.shape, self.v_max = shape, float(v_max)
        self.reset()

    def reset(self) -> None:
        self.state = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, 1, 1, -1)
        with torch.no_grad():
            mu, self.state = actor(self.net, self.shape, o, self.state)
        return to_env_action(mu[0, 0, 0].numpy(), self.v_max)


def agent_policy(params: Net, shape: NetShape, k: int, v_max: float) -> DDPGPolicy:
    """Agent ``k``'s policy out of stacked actor parameters."""
    return DDPGPolicy({n: v[k:k + 1] for n, v in params.items()}, shape, v_max)


def evaluate_greedy(params: Net, shape: NetShape, world: World, config: UAVConfig) -> RolloutResult:
    """Deterministic rollouts of the stacked actors from the world's start (whatever ``config.start``
    trained with), all at once: ``reached``, ``crashed`` (the first crash) or ``trapped`` (neither
    within the step cap); paths are the positions in metres (start included; a crash's last
    position is where the UAV stood)."""
    m = next(iter(params.values())).shape[0]
    env = BatchedUAVEnv(world, m, replace(config, start="fixed"))
    obs = env.reset()
    state = zero_state(m, 1, shape.lstm) if shape.lstm else None
    paths = [[env.core.pos[k].copy()] for k in range(m)]
    outcome: list[Outcome | None] = [None] * m
    with torch.no_grad():
        while any(o is None for o in outcome):
            mu, state = actor(params, shape, torch.from_numpy(obs)[:, None, None, :], state)
            st = env.step(to_env_action(mu[:, 0, 0].numpy(), env.v_max))
            for k in np.flatnonzero([o is None for o in outcome]):
                if st.crashed[k]:
                    outcome[k] = Outcome.CRASHED
                    continue
                paths[k].append(st.position[k].copy())
                if st.reached[k]:
                    outcome[k] = Outcome.REACHED
                elif st.done[k]:
                    outcome[k] = Outcome.TRAPPED
            obs = st.obs
    return RolloutResult([o for o in outcome if o is not None], [np.asarray(p) for p in paths])


def train_resumable(trainer_class: type[BatchedActorCriticTrainer], world: World | str, config: ActorCriticConfig,
                    seeds: Sequence[int], reward_config: RewardConfig | None = None,
                    progress: Callable[[Progress], None] | None = None,
                    checkpoint: Checkpoint | None = None) -> TrainResult:
    """Train one agent per seed with ``trainer_class``; with a ``checkpoint``, resume the trainer
    saved there (if any) and save it there while training."""
    def make() -> BatchedActorCriticTrainer:
        return trainer_class(world, config, seeds, reward_config)

    trainer = make() if checkpoint is None else checkpoint.resume_or(trainer_class, make)
    return trainer.run(progress, checkpoint=checkpoint)


def train_ddpg(world: World | str, config: DDPGConfig, seeds: Sequence[int], reward_config: RewardConfig | None = None,
               progress: Callable[[Progress], None] | None = None, checkpoint: Checkpoint | None = None) -> TrainResult:
    """Train one agent per seed with the batched trainer (see :class:`BatchedDDPGTrainer`)."""
    return train_resumable(BatchedDDPGTrainer, world, config, seeds, reward_config, progress, checkpoint)
