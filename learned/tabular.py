"""Batched tabular Q-learning: the DQN experiments' control without function approximation.

Why: on the trap worlds no DQN agent reaches the goal, and under the cumulative reward the
DQN agents never converge on an open world; the question is whether exploration or the network
fit is to blame. This trainer plays the same MDP (:class:`learned.batched_env.BatchedGridEnv`:
world, reward model, step cap, crash handling, entry RS reading's state ids) with the same
ε-greedy exploration, but keeps an exact table Q[s, a] instead of a network.

Per environment step and agent, in this order (the DQN trainer's order, :mod:`learned.dqn.trainer`):

1. two exploration draws u0, u1 from the agent's ``AgentStreams(seeds, EXPLORE)`` stream: with
   probability ε (u0 < ε, ε by the agent's finished episodes, :meth:`QLearningConfig.epsilon`)
   the action is floor(8 u1), else the greedy action argmax_a Q[s, a]. Ties (every action of an
   unvisited state while Q holds ``q_init``) are broken uniformly at random by default
   (``ties="random"``: eight draws per step from the agent's ``TIES`` stream, the largest draw
   among the tied actions wins), as tabular Q-learning is usually run; ``ties="first"`` takes
   the lowest action index (``np.argmax``), which makes an unvisited state's greedy move always
   action 0 — measured on an open 12 × 12 world, that alone keeps the traditional reward from
   ever finding the goal (docs/qlearning.md). Same seed, same exploration draws, same ε: a
   tabular and a DQN agent of one seed explore alike until their greedy actions differ;
2. the environment step;
3. one-step Watkins Q-learning on that transition (no replay, no target network):
   Q[s, a] += α (r + γ (1 − terminated) max_a' Q[s', a'] − Q[s, a]). Goal and crash ends (with
   ``crash="end"``) are terminal; a step-cap end is not (it still bootstraps), and the agent is
   reset to the start (or its next exploring start) as in the DQN trainer. Greedy evaluation
   during training and the kept snapshot: :mod:`learned.lockstep` (the evaluation comes after
   that step's update).

Agents share nothing but the world and reward table: the update is elementwise over agents
(fancy indexing on the (M, states, 8) float64 table, no per-agent loop), so an agent trained in
a batch equals it trained alone bit for bit. An agent that has finished ``config.episodes``
episodes keeps stepping with the others (its table frozen, nothing recorded), which costs little
here and keeps every array aligned; training ends when every agent has finished.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Callable, Literal, Sequence

import numpy as np
import torch

from worldgen.errors import ParameterError
from worldgen.world import World

from learned.dqn.config import DQNConfig
from learned.gridenv import GridDynamics, RolloutResult, greedy_rollout, reward_config_dict
from learned.lockstep import EpisodeCurves, EpisodeSchedule, LockstepTrainer, Progress, TrainResult, epsilon_greedy
from learned.modes import check_choice
from learned.rng import EXPLORE, TIES, AgentStreams

#: Bump whenever a change alters what tabular training produces for the same config and seed
#: (the evaluation store keys runs by it, so older stored runs are then not reused).
TABULAR_REVISION = 2


@dataclass(frozen=True)
class QLearningConfig(EpisodeSchedule):
    """Hyper-parameters of one tabular Q-learning agent. The exploration schedule, episodes, step
    cap, crash handling and convergence rule are :class:`learned.dqn.DQNConfig`'s (same defaults,
    same meaning); ``step_cap`` None is derived from the world (:meth:`resolved`)."""

    algo: Literal["qlearning"] = "qlearning"
    alpha: float = 0.1                   # learning rate of the one-step update, in (0, 1]
    gamma: float = DQNConfig.gamma
    q_init: float = 0.0                  # initial value of every Q[s, a]
    ties: Literal["random", "first"] = "random"   # how equal greedy values are broken (module docstring)
    eps_start: float = DQNConfig.eps_start
    eps_step: float = DQNConfig.eps_step
    eps_min: float = DQNConfig.eps_min
    episodes: int = DQNConfig.episodes
    step_cap: int | str | None = DQNConfig.step_cap
    crash: Literal["end", "refuse"] = DQNConfig.crash
    start: Literal["fixed", "random"] = DQNConfig.start
    eval_every: int = DQNConfig.eval_every
    converge_on: Literal["training", "greedy"] = DQNConfig.converge_on
    keep: Literal["final", "best"] = DQNConfig.keep
    converge_window: int = DQNConfig.converge_window
    converge_threshold: float = DQNConfig.converge_threshold

    def __post_init__(self) -> None:
        if self.algo != "qlearning":
            raise ParameterError(f"algo must be 'qlearning', got {self.algo!r}")
        if not 0.0 < self.alpha <= 1.0:
            raise ParameterError(f"alpha (learning rate) must be in (0, 1], got {self.alpha!r}")
        check_choice("ties", self.ties, ("random", "first"))
        if not np.isfinite(self.q_init):
            raise ParameterError(f"q_init must be finite, got {self.q_init!r}")
        self.check_episode_settings()

    def resolved(self, world: World) -> "QLearningConfig":
        """A copy with the step cap derived from the world when it is ``None``."""
        from learned.gridenv import resolve_step_cap

        return replace(self, step_cap=resolve_step_cap(world, self.step_cap))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "QLearningConfig":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ParameterError(f"unknown Q-learning config keys: {', '.join(sorted(unknown))}")
        return cls(**d)


def q_policy(q: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The greedy policy of stacked Q tables (M, states, 8): (M,) state ids -> (M,) actions,
    first maximum on ties."""
    rows = np.arange(q.shape[0])
    return lambda states: q[rows, np.asarray(states, dtype=np.int64)].argmax(-1)


def evaluate_q_greedy(q: np.ndarray, max_steps: int, dynamics: GridDynamics) -> RolloutResult:
    """Greedy rollouts of the agents' Q tables in the MDP they were trained on."""
    return greedy_rollout(dynamics, q_policy(q), q.shape[0], max_steps)


class BatchedQLearningTrainer(LockstepTrainer):
    """M tabular Q-learning agents, one per seed, in lockstep; see the module docstring."""

    def __init__(self, world: World, config: QLearningConfig, seeds: Sequence[int], reward: Any = None,
                 reward_config: Any = None) -> None:
        super().__init__(world, config, seeds, reward, reward_config)
        self.q = np.full((self.m, self.env.dynamics.num_states, 8), float(self.cfg.q_init))
        self.visits = np.zeros(self.q.shape, dtype=np.int64)   # updates of each (agent, state, action)
        seeds_arr = np.array(self.seeds, dtype=np.uint64)
        self.explore = AgentStreams(seeds_arr, EXPLORE)
        self.tie_stream = AgentStreams(seeds_arr, TIES) if self.cfg.ties == "random" else None
        self.done_eps = np.zeros(self.m, dtype=np.int64)

    def _greedy(self, qs: np.ndarray) -> np.ndarray:
        """Greedy actions of (M, 8) Q rows under the config's tie rule."""
        if self.tie_stream is None:
            return qs.argmax(-1)
        u = self.tie_stream.uniform(8)
        return np.where(qs == qs.max(-1, keepdims=True), u, -1.0).argmax(-1)

    def run(self, progress: Callable[[Progress], None] | None = None, progress_every: int = 200) -> TrainResult:
        """Train until every agent has finished its episodes (once per trainer)."""
        if self.done_eps.any():
            raise ParameterError("this trainer has finished training; make a new one")
        cfg, M, E = self.cfg, self.m, self.cfg.episodes
        rows = np.arange(M)
        curves = EpisodeCurves(M, E)
        ep_crash = np.zeros(M, dtype=bool)
        td_sq: list[np.ndarray] = []
        de, q, state = self.done_eps, self.q, self.env.reset()
        best = q.copy() if cfg.keep == "best" else None
        agent_steps = env_steps = 0
        t0 = time.perf_counter()
        while (de < E).any():
            active = de < E
            eps = cfg.epsilon(de)
            act = epsilon_greedy(self.explore, eps, self._greedy(q[rows, state]))
            st = self.env.step(act)
            s, s2 = st.prev_state, st.next_state
            target = st.reward + cfg.gamma * np.where(st.terminated, 0.0, q[rows, s2].max(-1))
            td = np.where(active, target - q[rows, s, act], 0.0)
            q[rows, s, act] += cfg.alpha * td
            self.visits[rows, s, act] += active
            td_sq.append(np.where(active, td * td, np.nan).astype(np.float32))
            ep_crash |= st.crashed
            env_steps += 1
            agent_steps += int(active.sum())
            fin = st.done & active
            if fin.any():
                curves.record(st, fin, rows[fin], de[fin], ep_crash, eps)
                de[fin] += 1
            ep_crash[st.done] = False
            due = self.evaluation.due(fin, de)
            if due.any():
                loc = np.flatnonzero(due)
                roll = evaluate_q_greedy(q[loc], cfg.step_cap, self.env.dynamics)
                better = self.evaluation.record(loc, de[loc], roll)
                if best is not None:
                    best[loc[better]] = q[loc[better]]
            state = st.state
            if progress is not None and env_steps % progress_every == 0:
                progress(self._snapshot(env_steps, agent_steps, de, curves.success, t0))
        wall = time.perf_counter() - t0
        if progress is not None:
            progress(self._snapshot(env_steps, agent_steps, de, curves.success, t0))
        kept = q.copy()
        if best is not None:
            have = self.evaluation.best_episode > 0
            kept[have] = best[have]
        rollout = evaluate_q_greedy(kept, cfg.step_cap, self.env.dynamics)
        rc_dict = reward_config_dict(self.reward_config, self.env.reward)
        losses = np.array(td_sq, dtype=np.float32).reshape(-1, M)
        return TrainResult(self.world, cfg, self.seeds, [torch.from_numpy(kept)], curves.returns, curves.success,
                           curves.crashed, curves.steps, curves.epsilon, losses, self._converged(curves.success),
                           rollout, agent_steps, env_steps, wall, rc_dict,
                           {"implementation": "trapbench-tabular", "visits": self.visits.copy()},
                           **self._greedy_fields())


def train_qlearning(world: World, config: QLearningConfig, seeds: Sequence[int], reward: Any = None,
                    reward_config: Any = None, progress: Callable[[Progress], None] | None = None) -> TrainResult:
    """Train one tabular agent per seed with :class:`BatchedQLearningTrainer`."""
    return BatchedQLearningTrainer(world, config, seeds, reward=reward, reward_config=reward_config).run(progress)
