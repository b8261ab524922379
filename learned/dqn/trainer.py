"""Train M independent DQN / Double DQN agents at once on one grid world.

Per agent: its own weights, target network, Adam state (elementwise over the stacked tensors),
replay memory (a row of :class:`StackedReplay`), ε schedule (by its own finished-episode count) and
random streams (:class:`AgentStreams`, keyed by the agent's seed). The M agents share only the
world, the reward table and the tensor operations. When an agent finishes ``config.episodes``
episodes its weights are taken as its result (after that step's update); until it is dropped
from the stacked tensors (finished agents leave in groups of at least M/8) nothing it does is
recorded or kept, and it cannot influence the others. Training ends when every agent has finished.

Per environment step and agent, in this order (Algorithm 2; a plain single-agent implementation in
tests/test_dqn.py follows the same order and random draws and matches update for update):

1. two exploration draws u0, u1: with probability ε (u0 < ε) the action is floor(8 u1), else
   argmax_a Q(s, a) (first maximum);
2. the environment step, the transition (s, a, r, s', terminal) stored;
3. once ``learning_starts`` transitions are stored, one gradient update on B = batch_size
   transitions drawn uniformly (B sampling draws): loss = mean over the batch of the squared TD
   error (eq. 4; or Huber, ``config.loss``), optionally each agent's gradient clipped to
   ``config.max_grad_norm``, target r + γ (1 − terminal) max_a' Q⁻(s', a') (DQN) or
   Q⁻(s', argmax_a' Q(s', a')) (Double DQN); Adam step; every ``target_update`` updates the
   target network is set to the online one.

Crashed, goal and step-cap ends reset the agent to the start; only goal and crash ends are
terminal (a step-cap end still bootstraps).

States are the env's state ids (:class:`learned.gridenv.GridDynamics`: the flat cell, or cell and
entry border under the entry RS reading); replay, the target Q table and the observation table
(``[x, y]`` or ``[x, y, j]``, the network input) are indexed by them.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np
import torch

from worldgen.errors import ParameterError
from worldgen.planning import Outcome
from worldgen.world import World

from learned.batched_env import BatchStep, BatchedGridEnv
from learned.gridenv import GridDynamics, RolloutResult, greedy_rollout, reward_config_dict

from .config import DQNConfig
from .metrics import episodes_to_converge
from .numerics import flush_denormals
from .nets import Params, head_input, init_agent_params, layer_sizes, make_optimizer, q_all, stack_params, td_grads
from .replay import StackedReplay
from .rng import EXPLORE, SAMPLE, AgentStreams, init_seed

if TYPE_CHECKING:
    from learned.tabular import QLearningConfig


#: Largest per-run table of target Q values (M × states × 8 float32) kept instead of target passes.
TARGET_TABLE_BYTES = 256 * 2**20


@dataclass
class Progress:
    """Snapshot passed to the progress callback."""

    env_steps: int                  # lockstep steps so far
    agent_steps: int                # transitions of agents still training
    episodes_done: np.ndarray       # (M,) finished episodes per agent
    recent_success: float           # mean success over the agents' last few episodes
    elapsed_s: float
    total_episodes: int


@dataclass
class TrainResult:
    """Everything a training run produced (curves are agents × episodes)."""

    world: World
    config: DQNConfig | QLearningConfig   # the tabular trainer (learned.tabular) returns one too
    seeds: list[int]
    params: Params                        # the tabular trainer's: [Q table (M, states, 8) float64]
    returns: np.ndarray
    success: np.ndarray
    crashed: np.ndarray
    steps: np.ndarray
    epsilon: np.ndarray
    losses: np.ndarray              # (updates, M) mean squared TD error per update (NaN: frozen agent)
    episodes_to_converge: np.ndarray
    rollout: RolloutResult
    agent_steps: int
    env_steps: int
    wall_s: float
    reward_config: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def agents(self) -> int:
        return len(self.seeds)

    @property
    def agent_steps_per_s(self) -> float:
        return self.agent_steps / self.wall_s if self.wall_s > 0 else float("nan")

    def outcome_counts(self) -> dict[str, int]:
        out = {o.value: 0 for o in (Outcome.REACHED, Outcome.TRAPPED, Outcome.CRASHED)}
        for o in self.rollout.outcomes:
            out[o.value] += 1
        return out


def greedy_policy(params: Params, head: str, obs_table: torch.Tensor) -> Callable[[np.ndarray], np.ndarray]:
    """The stacked agents' greedy policy on state ids: (M,) states -> (M,) actions (``obs_table``
    is the observation of each state id, :meth:`GridDynamics.observations`)."""

    def act(states: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            q = q_all(params, head, obs_table[torch.from_numpy(np.asarray(states, dtype=np.int64))][:, None, :])
        return q[:, 0, :].argmax(-1).numpy()

    return act


def evaluate_greedy(params: Params, head: str, max_steps: int, dynamics: GridDynamics) -> RolloutResult:
    """Greedy rollouts of the stacked agents (outcome reached / trapped / crashed) in the MDP they
    were trained on (:func:`learned.gridenv.grid_dynamics`: the entry RS reading changes the state)."""
    obs = torch.from_numpy(dynamics.observations())
    return greedy_rollout(dynamics, greedy_policy(params, head, obs), params[0].shape[0], max_steps)


def clip_per_agent(params: Params, max_norm: float) -> None:
    """Scale each agent's gradient (row k of every stacked tensor) to norm at most ``max_norm``.

    The norm is over that agent's own parameters only, so clipping couples no agents."""
    sq = sum(p.grad.pow(2).flatten(1).sum(1) for p in params)
    scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
    for p in params:
        p.grad.mul_(scale.view(-1, *([1] * (p.dim() - 1))))


def epsilon_greedy(explore: AgentStreams, eps: np.ndarray, greedy: np.ndarray) -> np.ndarray:
    """ε-greedy actions from two draws per agent (step 1 of the module docstring): u0 < ε explores
    with action floor(8 u1), otherwise the agent's ``greedy`` action."""
    u = explore.uniform(2)
    return np.where(u[:, 0] < eps, np.floor(u[:, 1] * 8).astype(np.int64), greedy)


class EpisodeCurves:
    """A batched run's learning curves, agents × episodes: return, success, crash, steps, ε."""

    def __init__(self, agents: int, episodes: int) -> None:
        self.returns = np.zeros((agents, episodes))
        self.success = np.zeros((agents, episodes), dtype=bool)
        self.crashed = np.zeros((agents, episodes), dtype=bool)
        self.steps = np.zeros((agents, episodes), dtype=np.int64)
        self.epsilon = np.zeros((agents, episodes))

    def record(self, st: BatchStep, fin: np.ndarray, agents: np.ndarray, episode: np.ndarray,
               crashed: np.ndarray, eps: np.ndarray) -> None:
        """Store the episodes that ended in ``st`` where ``fin`` (the env's rows) as episode
        ``episode`` of ``agents`` (their global rows); ``crashed``/``eps`` are per env row."""
        self.returns[agents, episode] = st.episode_return[fin]
        self.success[agents, episode] = st.reached[fin]
        self.crashed[agents, episode] = crashed[fin]
        self.steps[agents, episode] = st.episode_steps[fin]
        self.epsilon[agents, episode] = eps[fin]


class LockstepTrainer:
    """What the batched grid trainers share (this one and :mod:`learned.tabular`'s): one seed per
    agent, the config resolved on the world, the M-agent env, and the progress snapshot."""

    def __init__(self, world: World, config: Any, seeds: Sequence[int], reward: Any = None,
                 reward_config: Any = None) -> None:
        if len(seeds) < 1:
            raise ParameterError("need at least one agent seed")
        self.world = world
        self.cfg = config.resolved(world)
        self.seeds = [int(s) for s in seeds]
        self.m = len(self.seeds)          # agents in the batch
        self.reward_config = reward_config
        self.env = BatchedGridEnv(world, self.m, reward=reward, reward_config=reward_config,
                                  step_cap=self.cfg.step_cap, crash=self.cfg.crash)

    def _snapshot(self, env_steps: int, agent_steps: int, done_eps: np.ndarray, success: np.ndarray,
                  t0: float) -> Progress:
        w = self.cfg.converge_window
        vals = [success[k, max(0, n - w):n].mean() for k, n in enumerate(done_eps) if n > 0]
        return Progress(env_steps, agent_steps, done_eps.copy(), float(np.mean(vals)) if vals else 0.0,
                        time.perf_counter() - t0, self.cfg.episodes)


class BatchedDQNTrainer(LockstepTrainer):
    """M agents, one per seed; see the module docstring for the exact update."""

    def __init__(self, world: World, config: DQNConfig, seeds: Sequence[int], reward: Any = None,
                 reward_config: Any = None) -> None:
        super().__init__(world, config, seeds, reward, reward_config)
        self.m_total = self.m             # self.m: agents still in the batch
        self.alive = np.arange(self.m)    # their indices among all agents
        dyn = self.env.dynamics
        sizes = layer_sizes(self.cfg.head, self.cfg.hidden, dyn.obs_dim)
        self.online = stack_params([init_agent_params(init_seed(s), sizes) for s in self.seeds])
        for p in self.online:
            p.requires_grad_(True)
        self.target = [p.detach().clone() for p in self.online]
        self.opt = make_optimizer(self.online, self.cfg.lr, self.cfg.adam_betas, self.cfg.adam_eps)
        self.replay = StackedReplay(self.m, self.cfg.capacity, dyn.num_states)
        seeds_arr = np.array(self.seeds, dtype=np.uint64)
        self.explore = AgentStreams(seeds_arr, EXPLORE)
        self.sample = AgentStreams(seeds_arr, SAMPLE)
        self.obs = torch.from_numpy(dyn.observations())
        self.updates = 0
        # The target network is constant between copies, so its Q values at every state are
        # computed once per copy and looked up (when the table is small), instead of a forward
        # pass over every mini-batch. Under the entry reading most of the H·W·(4λ + 1) state ids
        # are never visited (a quarter of them after 30 episodes of 100 agents on fig13), so
        # there a row is computed when a mini-batch first needs it after a copy (``_fresh``).
        self.use_table = self.m * dyn.num_states * 8 * 4 <= TARGET_TABLE_BYTES
        self.target_q: torch.Tensor | None = None
        self._fresh: np.ndarray | None = None
        if self.use_table and dyn.entry is not None:
            self.target_q = torch.zeros(self.m, dyn.num_states, 8)
            self._fresh = np.zeros(dyn.num_states, dtype=bool)
        self._refresh_target()

    def _refresh_target(self) -> None:
        with torch.no_grad():
            for t, p in zip(self.target, self.online):
                t.copy_(p)
            if self._fresh is not None:
                self._fresh[:] = False
            elif self.use_table:
                self.target_q = q_all(self.target, self.cfg.head, self.obs.expand(self.m, -1, -1))

    def _target_values(self, s2: np.ndarray, obs_s2: torch.Tensor) -> torch.Tensor:
        """Q⁻(s', ·) for the mini-batch: (M, B, 8)."""
        if self.target_q is not None:
            idx = s2.astype(np.int64)
            if self._fresh is not None:
                need = np.unique(idx[~self._fresh[idx]])
                if need.size:
                    rows = torch.from_numpy(need)
                    self.target_q[:, rows] = q_all(self.target, self.cfg.head, self.obs[rows].expand(self.m, -1, -1))
                    self._fresh[need] = True
            t = torch.from_numpy(idx)
            return self.target_q.gather(1, t[:, :, None].expand(-1, -1, 8))
        return q_all(self.target, self.cfg.head, obs_s2)

    def _update(self) -> np.ndarray:
        cfg = self.cfg
        idx = np.floor(self.sample.uniform(cfg.batch_size) * self.replay.size).astype(np.int64)
        s, a, r, s2, term = self.replay.gather(idx)
        obs_s = self.obs[torch.from_numpy(s.astype(np.int64))]
        obs_s2 = self.obs[torch.from_numpy(s2.astype(np.int64))]
        a_t = torch.from_numpy(a.astype(np.int64))
        with torch.no_grad():
            q2_target = self._target_values(s2, obs_s2)
            if cfg.algo == "ddqn":
                a2 = q_all(self.online, cfg.head, obs_s2).argmax(-1, keepdim=True)
                v2 = q2_target.gather(2, a2)[:, :, 0]
            else:
                v2 = q2_target.max(-1).values
            y = torch.from_numpy(r) + cfg.gamma * (1.0 - torch.from_numpy(term.astype(np.float32))) * v2
            per_agent, grads = td_grads(self.online, cfg.head, head_input(cfg.head, obs_s, a_t), a_t, y, cfg.loss)
        for p, g in zip(self.online, grads):
            p.grad = g
        if cfg.max_grad_norm is not None:
            clip_per_agent(self.online, cfg.max_grad_norm)
        self.opt.step()
        self.updates += 1
        if self.updates % cfg.target_update == 0:
            self._refresh_target()
        return per_agent.numpy()

    def _drop(self, keep: np.ndarray) -> None:
        """Remove the agents where ``keep`` is False from every stacked tensor and array.

        Their results are already recorded; the others' weights, Adam moments, target networks,
        replay rows, random streams and env states are carried over unchanged (agents are
        independent), so dropping only saves compute."""
        k = torch.from_numpy(np.flatnonzero(keep))
        with torch.no_grad():
            new_online = [p[k].detach().clone().requires_grad_(True) for p in self.online]
            new_opt = make_optimizer(new_online, self.cfg.lr, self.cfg.adam_betas, self.cfg.adam_eps)
            for old, new in zip(self.online, new_online):
                st = self.opt.state.get(old)
                if st:
                    new_opt.state[new] = {"step": st["step"].clone(), "exp_avg": st["exp_avg"][k].clone(),
                                          "exp_avg_sq": st["exp_avg_sq"][k].clone()}
            self.target = [t[k].clone() for t in self.target]
            if self.target_q is not None:
                self.target_q = self.target_q[k].clone()
        self.online, self.opt = new_online, new_opt
        self.replay.select(keep)
        self.explore.select(keep)
        self.sample.select(keep)
        self.env.select(keep)
        self.alive = self.alive[keep]
        self.m = int(keep.sum())

    def run(self, progress: Callable[[Progress], None] | None = None, progress_every: int = 200,
            max_env_steps: int | None = None) -> TrainResult:
        """Train until every agent has finished its episodes (or ``max_env_steps`` lockstep steps,
        after which unfinished agents keep their current weights and unplayed episodes stay 0).

        Agents that have finished are dropped from the batch (see :meth:`_drop`), so one trainer
        runs once to completion; a run stopped by ``max_env_steps`` may be continued by calling
        ``run`` again (its episodes are then counted afresh). Denormals are flushed to zero
        meanwhile (:mod:`learned.dqn.numerics`: same bits, much faster Adam)."""
        with flush_denormals():
            return self._train(progress, progress_every, max_env_steps)

    def _train(self, progress: Callable[[Progress], None] | None, progress_every: int,
               max_env_steps: int | None) -> TrainResult:
        if self.m < self.m_total:
            raise ParameterError("this trainer has finished training (its agents left the batch); make a new one")
        cfg, M, E = self.cfg, self.m_total, self.cfg.episodes
        curves = EpisodeCurves(M, E)
        ep_crash = np.zeros(M, dtype=bool)   # local rows (first self.m entries used)
        done_eps = np.zeros(M, dtype=np.int64)  # local rows
        done_global = np.zeros(M, dtype=np.int64)
        losses: list[np.ndarray] = []
        final = [torch.zeros_like(p, requires_grad=False) for p in self.online]
        state = self.env.reset()
        agent_steps = env_steps = 0
        t0 = time.perf_counter()
        while self.m > 0 and (max_env_steps is None or env_steps < max_env_steps):
            m = self.m
            gid = self.alive
            de = done_eps[:m]
            active = de < E
            eps = cfg.epsilon(de)
            with torch.no_grad():
                q = q_all(self.online, cfg.head, self.obs[torch.from_numpy(state)][:, None, :])
            act = epsilon_greedy(self.explore, eps, q[:, 0, :].argmax(-1).numpy())
            st = self.env.step(act)
            self.replay.add(st.prev_state, act, st.reward, st.next_state, st.terminated)
            ec = ep_crash[:m]
            ec |= st.crashed
            env_steps += 1
            agent_steps += int(active.sum())
            fin = st.done & active
            if fin.any():
                k = gid[fin]
                curves.record(st, fin, k, de[fin], ec, eps)
                de[fin] += 1
                done_global[k] += 1
                ec[fin] = False
            state = st.state
            if self.replay.size >= cfg.learning_starts:
                full = np.full(M, np.nan, dtype=np.float32)
                full[gid] = self._update()
                full[gid[~active]] = np.nan
                losses.append(full)
            just = fin & (de == E)
            if just.any():
                loc = torch.from_numpy(np.flatnonzero(just))
                glob = torch.from_numpy(gid[just])
                with torch.no_grad():
                    for f, p in zip(final, self.online):
                        f[glob] = p[loc]
                keep = de < E
                # Drop finished agents in groups (each drop copies the stacked state once).
                if not keep.any() or (~keep).sum() >= max(1, m // 8):
                    self._drop(keep)
                    state = state[keep]
                    done_eps[: self.m] = de[keep]
                    ep_crash[: self.m] = ec[keep]
            if progress is not None and env_steps % progress_every == 0:
                progress(self._snapshot(env_steps, agent_steps, done_global, curves.success, t0))
        wall = time.perf_counter() - t0
        if progress is not None:
            progress(self._snapshot(env_steps, agent_steps, done_global, curves.success, t0))
        with torch.no_grad():
            rest = done_global[self.alive] < E
            loc = torch.from_numpy(np.flatnonzero(rest))
            glob = torch.from_numpy(self.alive[rest])
            for f, p in zip(final, self.online):
                f[glob] = p[loc].detach()
        params = final
        rollout = evaluate_greedy(params, cfg.head, cfg.step_cap, self.env.dynamics)
        conv = episodes_to_converge(curves.success, cfg.converge_window, cfg.converge_threshold)
        rc_dict = reward_config_dict(self.reward_config, self.env.reward)
        return TrainResult(self.world, cfg, self.seeds, params, curves.returns, curves.success, curves.crashed,
                           curves.steps, curves.epsilon, np.array(losses, dtype=np.float32).reshape(-1, M), conv,
                           rollout, agent_steps, env_steps, wall, rc_dict)


def train_agents(world: World, config: DQNConfig, seeds: Sequence[int], reward: Any = None,
                 reward_config: Any = None, progress: Callable[[Progress], None] | None = None) -> TrainResult:
    """Train one agent per seed with the batched trainer (see :class:`BatchedDQNTrainer`)."""
    return BatchedDQNTrainer(world, config, seeds, reward=reward, reward_config=reward_config).run(progress)


def agent_seeds(seed: int, agents: int) -> list[int]:
    """Seeds of ``agents`` agents of a run with master seed ``seed`` (prefix-stable in ``agents``)."""
    if agents < 1:
        raise ParameterError(f"number of agents must be at least 1, got {agents}")
    return [int(x) for x in np.random.SeedSequence(int(seed)).generate_state(agents, dtype=np.uint32)]
