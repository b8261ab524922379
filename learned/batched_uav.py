"""M independent UAVs in the continuous world stepped in one call (the form the trainers use).

Every agent runs its own episode of :class:`learned.uavenv.UAVNavEnv`'s dynamics through the same
vectorised :class:`learned.uavenv.UAVCore` (rays of all agents in one numba call, motion checks in
one numba call, rewards and observed-map updates vectorised): no per-agent Python loop. An agent
whose episode ends is put back at the start inside the same :meth:`BatchedUAVEnv.step`, so agents
whose episodes end at different times keep stepping in lockstep; the step returns the observation
that ended the episode (for the replay buffer) and the one after the reset (for acting). Results
equal M single envs driven by the same actions (tested). ``seeds`` (one per agent) seed
:meth:`sample_actions`, each agent's own action stream, and under ``start = "random"`` each
agent's exploring starts (its ``START`` stream; episode n of an agent starts on draw n, counted
from :meth:`BatchedUAVEnv.reset`); with fixed starts the environment is deterministic.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from worldgen.world import World

from .uavenv import UAVConfig, UAVCore


@dataclass
class UAVBatchStep:
    """One lockstep transition of every agent (arrays over agents).

    ``next_obs`` is the observation the action led to (before any reset), ``obs`` the one each
    agent acts on now (the start's for agents just reset). ``terminated`` (goal or an ending
    crash) stops bootstrapping; ``done`` = terminated or truncated; ``episode_return`` and
    ``episode_steps`` are those of the episode that just ended (valid where ``done``).
    """

    next_obs: np.ndarray
    obs: np.ndarray
    reward: np.ndarray
    crashed: np.ndarray
    reached: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    done: np.ndarray
    position: np.ndarray
    episode_return: np.ndarray
    episode_steps: np.ndarray


class BatchedUAVEnv:
    """``agents`` independent continuous-world episodes on one world (module docstring)."""

    def __init__(self, world: World | str, agents: int, config: UAVConfig = UAVConfig(),
                 seeds: Sequence[int] | None = None) -> None:
        self.core = UAVCore(world, agents, config, seeds)  # checks one seed per agent
        self.world = self.core.world
        self.agents = self.core.agents
        self.seeds = [int(s) for s in (range(self.agents) if seeds is None else seeds)]
        self._rng = [np.random.default_rng(s) for s in self.seeds]
        self.ret = np.zeros(self.agents)
        self.episodes = np.zeros(self.agents, dtype=np.int64)

    @property
    def obs_dim(self) -> int:
        return self.core.obs_dim

    @property
    def v_max(self) -> float:
        return self.core.v_max

    def reset(self) -> np.ndarray:
        """Every agent at the start of its episode 0; returns the (agents, 40) observations."""
        self.core.seed_starts(self.seeds)
        self.core.reset(np.ones(self.agents, dtype=bool))
        self.ret[:] = 0.0
        self.episodes[:] = 0
        return self.core.observations()

    def sample_actions(self) -> np.ndarray:
        """One uniform action per agent from its own seeded stream, (agents, 2) [v, heading]."""
        u = np.stack([g.random(2) for g in self._rng])
        return np.column_stack([u[:, 0] * self.core.v_max, (2.0 * u[:, 1] - 1.0) * np.pi])

    def step(self, actions: np.ndarray) -> UAVBatchStep:
        """Apply one action per agent (rows [v, heading]); agents whose episode ended restart."""
        out = self.core.step(actions)
        next_obs = self.core.observations()
        position = self.core.pos.copy()
        self.ret += out["reward"]
        done = out["terminated"] | out["truncated"]
        ep_ret = self.ret.copy()
        ep_steps = self.core.t.copy()
        if done.any():
            self.core.reset(done)
            self.ret[done] = 0.0
            self.episodes += done
            if self.core.random_start:
                obs = self.core.observations()
            else:
                obs = next_obs.copy()
                obs[done] = self.core.start_observation  # what observations() gives right after a reset
        else:
            obs = next_obs
        return UAVBatchStep(next_obs, obs, out["reward"], out["crashed"], out["reached"], out["terminated"],
                            out["truncated"], done, position, ep_ret, ep_steps)
