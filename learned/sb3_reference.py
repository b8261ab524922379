"""Stable-Baselines3 DQN on :class:`learned.gridenv.GridNavEnv`: the reference implementation.

Set up as close to trapbench's trainer as SB3 allows: 2-in/8-out MLP (2 × 128 ReLU), Adam at the
same learning rate, mini-batch 2N, γ, replay capacity N × 100000, learning starts after one
mini-batch, one gradient step every ``update_every`` environment steps, hard target copy every
``target_update`` steps, no gradient clipping, and ε decreased per finished episode (a small
subclass; SB3's own schedule is per step). The env takes the same step cap, crash handling and
exploring starts (``start = random``: agent seed s starts episode n where trapbench's agent of
seed s does) as trapbench's trainers, and a potential-reading reward must share the agent's γ.
Greedy evaluation during training (``eval_every``, ``keep``, ``converge_on``) follows
:mod:`learned.lockstep` with one difference SB3's loop imposes: the rollout after an episode
comes before that step's gradient update (SB3 calls back between collecting and training). Differences SB3 does not let us remove: its TD loss is the Huber
(smooth L1) loss rather than the squared error of eq. (4), the first ``learning_starts`` actions
are uniformly random, and its exploration draws come from the global numpy RNG seeded by the
agent's seed. Each agent is one SB3 model; :func:`train_sb3_agents` runs them in parallel
processes (one per core), which is how the benchmark compares throughput.

The trained Q network is converted to trapbench's stacked weight format, so SB3 agents are
evaluated, saved and planned with exactly like trapbench agents. Under the entry RS reading the
env's observation is ``[x, y, j]`` and SB3's network has 3 inputs, like trapbench's action-out head.
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import torch

from worldgen.errors import ParameterError
from worldgen.world import World

from .dqn.config import DQNConfig
from .metrics import episodes_to_converge, greedy_episodes_to_converge
from .dqn.nets import Params
from .dqn.trainer import evaluate_greedy
from .gridenv import GridNavEnv, grid_dynamics, reward_config_dict
from .lockstep import GreedyEvaluation, TrainResult, check_gamma


@dataclass
class Sb3AgentRun:
    """One SB3 agent: its weights in trapbench's (unstacked) format and its learning curve."""

    params: Params
    returns: np.ndarray
    success: np.ndarray
    crashed: np.ndarray
    steps: np.ndarray
    epsilon: np.ndarray
    agent_steps: int
    wall_s: float
    greedy: np.ndarray | None = None     # greedy-evaluation curve (NaN: not evaluated)
    kept_episode: int = 0                # episode of the kept weights


def _qnet_params(model: Any) -> Params:
    """The SB3 Q network's Linear layers as [W (in, out), b (1, out), ...]."""
    out: Params = []
    for layer in model.q_net.q_net:
        if isinstance(layer, torch.nn.Linear):
            out.append(layer.weight.detach().t().contiguous().clone())
            out.append(layer.bias.detach().reshape(1, -1).clone())
    return out


def train_sb3_agent(world: World, config: DQNConfig, seed: int, reward: Any = None,
                    reward_config: Any = None, threads: int | None = 1) -> Sb3AgentRun:
    """Train one SB3 DQN agent for ``config.episodes`` episodes (``config.algo`` must be 'dqn')."""
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    cfg = config.resolved(world)
    if cfg.algo != "dqn":
        raise ParameterError("the SB3 reference implements DQN only (its DQN has no Double-DQN option)")
    if cfg.head != "action-out":
        raise ParameterError("the SB3 reference supports only the 2-in/8-out Q head (action-out)")
    if threads:
        torch.set_num_threads(int(threads))
    env = GridNavEnv(world, reward_config=reward_config, reward=reward, step_cap=cfg.step_cap, crash=cfg.crash,
                     start=cfg.start, start_seed=int(seed), inputs=cfg.inputs)
    check_gamma(getattr(env.reward, "cfg", None), cfg.gamma)
    evaluation = GreedyEvaluation(1, cfg.episodes, cfg.eval_every)
    kept: dict[str, Any] = {}
    E = cfg.episodes
    rec = {k: np.zeros(E, dtype=t) for k, t in
           (("returns", np.float64), ("success", bool), ("crashed", bool), ("steps", np.int64), ("epsilon", np.float64))}

    class _EpisodeEpsDQN(DQN):
        episodes_done = 0

        def _on_step(self) -> None:
            super()._on_step()
            self.exploration_rate = float(cfg.epsilon(self.episodes_done))

    class _Recorder(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.ret = 0.0
            self.crash = False
            self.agent_steps = 0

        def _on_step(self) -> bool:
            model: _EpisodeEpsDQN = self.model  # type: ignore[assignment]
            info = self.locals["infos"][0]
            self.ret += float(self.locals["rewards"][0])
            self.crash |= bool(info.get("crashed", False))
            self.agent_steps += 1
            if self.locals["dones"][0]:
                j = model.episodes_done
                rec["returns"][j] = self.ret
                rec["success"][j] = bool(info.get("reached", False))
                rec["crashed"][j] = self.crash
                rec["steps"][j] = int(info.get("steps", 0))
                rec["epsilon"][j] = model.exploration_rate
                model.episodes_done += 1
                self.ret, self.crash = 0.0, False
                if evaluation.due(np.array([True]), np.array([model.episodes_done]))[0]:
                    weights = _qnet_params(model)
                    roll = evaluate_greedy([p[None] for p in weights], "action-out", cfg.step_cap, env.dynamics, cfg.inputs)
                    if evaluation.record(np.array([0]), np.array([model.episodes_done]), roll)[0]:
                        kept["params"] = weights
                if model.episodes_done >= E:
                    return False
            return True

    model = _EpisodeEpsDQN(
        "MlpPolicy", env, learning_rate=cfg.lr, buffer_size=cfg.capacity, learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size, gamma=cfg.gamma, train_freq=(int(cfg.update_every), "step"), gradient_steps=1,
        target_update_interval=cfg.target_update, exploration_fraction=1.0,
        exploration_initial_eps=cfg.eps_start, exploration_final_eps=cfg.eps_min,
        max_grad_norm=float("inf"), policy_kwargs={"net_arch": list(cfg.hidden)}, seed=int(seed) % (2**32),
        verbose=0, device="cpu")
    model.exploration_rate = cfg.eps_start
    recorder = _Recorder()
    t0 = time.perf_counter()
    model.learn(total_timesteps=E * cfg.step_cap + 1, callback=recorder)
    wall = time.perf_counter() - t0
    params, kept_ep = _qnet_params(model), E
    if cfg.keep == "best" and "params" in kept:
        params, kept_ep = kept["params"], int(evaluation.best_episode[0])
    return Sb3AgentRun(params, rec["returns"], rec["success"], rec["crashed"], rec["steps"], rec["epsilon"],
                       recorder.agent_steps, wall, evaluation.curve[0] if cfg.eval_every else None, kept_ep)


def _worker(args: tuple) -> Sb3AgentRun:
    world, config, seed, reward_config = args
    return train_sb3_agent(world, config, seed, reward_config=reward_config, threads=1)


def train_sb3_agents(world: World, config: DQNConfig, seeds: Sequence[int], reward: Any = None,
                     reward_config: Any = None, jobs: int | None = None) -> TrainResult:
    """Train one SB3 agent per seed, ``jobs`` processes at once (default: one per core).

    With ``jobs == 1`` agents train in this process (and ``reward`` may be any object); with more
    the reward is rebuilt in each worker from ``reward_config`` (``reward`` must then be None).
    """
    cfg = config.resolved(world)
    jobs = jobs or os.cpu_count() or 1
    t0 = time.perf_counter()
    if jobs == 1:
        runs = [train_sb3_agent(world, cfg, s, reward=reward, reward_config=reward_config) for s in seeds]
    else:
        if reward is not None:
            raise ParameterError("parallel SB3 training rebuilds the reward from reward_config; pass reward=None")
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            runs = list(pool.map(_worker, [(world, cfg, s, reward_config) for s in seeds]))
    wall = time.perf_counter() - t0
    params = [torch.stack([r.params[i] for r in runs]) for i in range(len(runs[0].params))]
    success = np.stack([r.success for r in runs])
    dynamics = grid_dynamics(world, reward, reward_config)
    greedy = None if not cfg.eval_every else np.stack([r.greedy for r in runs])
    if cfg.converge_on == "greedy":
        conv = greedy_episodes_to_converge(greedy)
    else:
        conv = episodes_to_converge(success, cfg.converge_window, cfg.converge_threshold)
    return TrainResult(
        world, cfg, [int(s) for s in seeds], params, np.stack([r.returns for r in runs]), success,
        np.stack([r.crashed for r in runs]), np.stack([r.steps for r in runs]), np.stack([r.epsilon for r in runs]),
        np.zeros((0, len(runs)), np.float32), conv,
        evaluate_greedy(params, cfg.head, cfg.step_cap, dynamics, cfg.inputs), sum(r.agent_steps for r in runs), 0, wall,
        reward_config_dict(reward_config, reward), extra={"implementation": "stable-baselines3", "jobs": jobs,
                                         "run_wall_s": [r.wall_s for r in runs], "run_agent_steps": [r.agent_steps for r in runs]},
        greedy=greedy, kept_episode=None if greedy is None else np.array([r.kept_episode for r in runs]))
