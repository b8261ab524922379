"""What the batched grid trainers share (:mod:`learned.dqn.trainer` and :mod:`learned.tabular`).

The shared episode settings (:class:`EpisodeSchedule`: γ, the ε schedule, episodes, step cap,
crash handling, start mode, greedy evaluation, convergence rule, which snapshot is kept), the
ε-greedy draw, the learning curves, the greedy evaluation during training and the trainer base
class (:class:`LockstepTrainer`: the M-agent env, the γ check, the progress snapshot). Both
trainers import this module; it imports neither.

Greedy evaluation during training (``eval_every = k > 0``): each time an agent finishes an
episode whose count n is a multiple of k, its greedy policy is rolled out from the world's start
(right after that step's update; all agents due at that step in one batched rollout) and the
``greedy`` curve gets 1.0 (reached) or 0.0 at episode n (NaN elsewhere). ``converge_on``:
``training`` (the ε-greedy training success, :func:`learned.metrics.episodes_to_converge`) or
``greedy`` (:func:`learned.metrics.greedy_episodes_to_converge`). ``keep``: ``final`` (the weights
after the last episode) or ``best``: SB3 EvalCallback's rule — a snapshot is kept at the first
evaluation and replaced only when a later evaluation scores strictly higher — with the score
1.0 reached / 0.0 not, so the kept snapshot is the first that reached the goal greedily, else the
first evaluated; an agent never evaluated keeps its final weights.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from worldgen.errors import ParameterError
from worldgen.planning import Outcome
from worldgen.world import World

from .batched_env import BatchStep, BatchedGridEnv
from .gridenv import RolloutResult, check_step_cap
from .metrics import episodes_to_converge, greedy_episodes_to_converge
from .modes import check_choice, check_crash, check_start


class EpisodeSchedule:
    """What every grid trainer's config shares (DQN, tabular Q-learning): the discount, the
    per-agent ε schedule (from ``eps_start`` down ``eps_step`` per finished episode to
    ``eps_min``), episodes, step cap, crash handling, start mode, greedy evaluation, convergence
    rule and kept snapshot. Subclasses are dataclasses with these fields."""

    gamma: float
    eps_start: float
    eps_step: float
    eps_min: float
    episodes: int
    step_cap: Any
    crash: str
    start: str
    eval_every: int
    converge_on: str
    keep: str
    converge_window: int
    converge_threshold: float

    def check_episode_settings(self) -> None:
        """Raise ParameterError naming the first bad shared setting."""
        if not 0.0 <= self.gamma <= 1.0:
            raise ParameterError(f"gamma must be in [0, 1], got {self.gamma!r}")
        check_step_cap(self.step_cap)
        if int(self.episodes) < 1:
            raise ParameterError(f"episodes must be a positive integer, got {self.episodes!r}")
        if not (0.0 <= self.eps_min <= self.eps_start <= 1.0) or self.eps_step < 0:
            raise ParameterError(f"need 0 <= eps_min <= eps_start <= 1 and eps_step >= 0, got "
                                 f"{self.eps_start}, {self.eps_step}, {self.eps_min}")
        check_crash(self.crash)
        check_start(self.start)
        if isinstance(self.eval_every, bool) or int(self.eval_every) != self.eval_every or self.eval_every < 0:
            raise ParameterError(f"eval_every must be a non-negative integer (0: no greedy evaluation), "
                                 f"got {self.eval_every!r}")
        check_choice("converge_on", self.converge_on, ("training", "greedy"))
        check_choice("keep", self.keep, ("final", "best"))
        for name, v in (("converge_on", "greedy"), ("keep", "best")):
            if getattr(self, name) == v and not self.eval_every:
                raise ParameterError(f"{name} = {v!r} needs the greedy evaluation during training (eval_every >= 1)")
        if int(self.converge_window) < 1 or not 0.0 < self.converge_threshold <= 1.0:
            raise ParameterError("converge_window must be >= 1 and converge_threshold in (0, 1]")

    def epsilon(self, episodes_done: Any) -> Any:
        """ε for an agent that has finished ``episodes_done`` episodes (scalar or array)."""
        e = self.eps_start - self.eps_step * np.asarray(episodes_done, dtype=np.float64)
        return np.maximum(self.eps_min, np.round(e, 12))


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
    config: Any                           # the trainer's config (an EpisodeSchedule dataclass)
    seeds: list[int]
    params: list                          # torch tensors; the tabular trainer's: [Q table (M, states, 8) float64]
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
    greedy: np.ndarray | None = None        # greedy-evaluation curve (NaN: not evaluated); None: off
    kept_episode: np.ndarray | None = None  # (M,) episode of the kept snapshot (keep = best)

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


def epsilon_greedy(explore: Any, eps: np.ndarray, greedy: np.ndarray) -> np.ndarray:
    """ε-greedy actions from two draws per agent of ``explore`` (a :class:`learned.rng.AgentStreams`):
    u0 < ε explores with action floor(8 u1), otherwise the agent's ``greedy`` action."""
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


class GreedyEvaluation:
    """The greedy curve and the best-snapshot bookkeeping of a run (module docstring)."""

    def __init__(self, agents: int, episodes: int, every: int) -> None:
        self.every = int(every)
        self.curve = np.full((agents, episodes), np.nan)
        self.best = np.full(agents, -np.inf)
        self.best_episode = np.full(agents, -1, dtype=np.int64)

    def due(self, fin: np.ndarray, done_eps: np.ndarray) -> np.ndarray:
        """Rows that just finished an episode whose count is a multiple of ``every``."""
        if not self.every:
            return np.zeros_like(fin)
        return fin & (done_eps % self.every == 0)

    def record(self, agents: np.ndarray, episodes: np.ndarray, rollout: RolloutResult) -> np.ndarray:
        """Store the rollouts of ``agents`` (global rows) after ``episodes`` (1-based counts);
        returns where each improved on its best so far (strictly: SB3's rule)."""
        score = np.array([o == Outcome.REACHED for o in rollout.outcomes], dtype=np.float64)
        self.curve[agents, episodes - 1] = score
        better = score > self.best[agents]
        self.best[agents[better]] = score[better]
        self.best_episode[agents[better]] = episodes[better]
        return better


class LockstepTrainer:
    """The batched grid trainers' base: one seed per agent, the config resolved on the world, the
    M-agent env (exploring starts from each agent's seed), the γ check and the progress snapshot."""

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
                                  step_cap=self.cfg.step_cap, crash=self.cfg.crash, start=self.cfg.start,
                                  seeds=self.seeds)
        check_gamma(getattr(self.env.reward, "cfg", None), self.cfg.gamma)
        self.evaluation = GreedyEvaluation(self.m, self.cfg.episodes, self.cfg.eval_every)

    def _snapshot(self, env_steps: int, agent_steps: int, done_eps: np.ndarray, success: np.ndarray,
                  t0: float) -> Progress:
        w = self.cfg.converge_window
        vals = [success[k, max(0, n - w):n].mean() for k, n in enumerate(done_eps) if n > 0]
        return Progress(env_steps, agent_steps, done_eps.copy(), float(np.mean(vals)) if vals else 0.0,
                        time.perf_counter() - t0, self.cfg.episodes)

    def _converged(self, success: np.ndarray) -> np.ndarray:
        """Episodes to converge under the config's ``converge_on`` rule."""
        if self.cfg.converge_on == "greedy":
            return greedy_episodes_to_converge(self.evaluation.curve)
        return episodes_to_converge(success, self.cfg.converge_window, self.cfg.converge_threshold)

    def _greedy_fields(self) -> dict[str, Any]:
        """The TrainResult fields of the greedy evaluation (None when it is off)."""
        if not self.cfg.eval_every:
            return {}
        kept = np.full(len(self.seeds), self.cfg.episodes, dtype=np.int64)
        if self.cfg.keep == "best":
            be = self.evaluation.best_episode
            kept = np.where(be > 0, be, kept)
        return {"greedy": self.evaluation.curve, "kept_episode": kept}


def check_gamma(reward_cfg: Any, gamma: float) -> None:
    """Refuse a potential-reading reward whose shaping γ is not the agent's discount (the shaping
    is policy-invariant only with one γ)."""
    if reward_cfg is None or getattr(reward_cfg, "reading", "literal") != "potential":
        return
    if float(reward_cfg.gamma) != float(gamma):
        raise ParameterError(f"the potential reading shapes with γ = {reward_cfg.gamma} but the agent discounts with "
                             f"γ = {gamma}; give one gamma for both")
