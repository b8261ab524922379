"""M independent copies of the grid MDP stepped at once in numpy.

Same dynamics, rewards, episode ends and step cap as :class:`learned.gridenv.GridNavEnv` (the
tests check it transition for transition). All agents share one read-only world and reward table;
each has its own state (its cell, plus the entry border under the entry RS reading: a state id
of :class:`learned.gridenv.GridDynamics`), step counter and episode counter. An agent whose
episode ends is reset to the start inside the same :meth:`BatchedGridEnv.step` call, so agents
whose episodes end at different times keep stepping in lockstep. With the fixed start the
environment is deterministic; with exploring starts (``start="random"``) agent k's n-th episode
starts where :class:`learned.gridenv.ExploringStarts` draws it from ``seeds[k]`` (as the single
env with ``start_seed=seeds[k]`` does); the agents' other randomness lives in their own streams
(:mod:`learned.rng`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from worldgen.errors import ParameterError
from worldgen.world import World

from .gridenv import CrashMode, ExploringStarts, StartMode, env_setup, transition_reward


@dataclass
class BatchStep:
    """One lockstep transition of every agent.

    ``next_state`` is the state id each transition led to (for replay; before any reset),
    ``state`` the state id each agent is in now (the start for agents just reset);
    ``prev_flat``/``next_flat`` are the cells of ``prev_state``/``next_state`` (state ids are the
    cells under the Markov reading). ``terminated`` (goal or crash-ends) is what stops
    bootstrapping; ``done`` = terminated or truncated.
    """

    prev_state: np.ndarray
    next_state: np.ndarray
    prev_flat: np.ndarray
    next_flat: np.ndarray
    reward: np.ndarray
    crashed: np.ndarray
    reached: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    done: np.ndarray
    state: np.ndarray
    episode_return: np.ndarray  # return of the episode that just ended (valid where done)
    episode_steps: np.ndarray   # its length (valid where done)


class BatchedGridEnv:
    """``agents`` independent grid-MDP episodes on one world (see the module docstring)."""

    def __init__(self, world: World, agents: int, reward: Any = None, reward_config: Any = None,
                 step_cap: Any = None, crash: CrashMode = "end", start: StartMode = "fixed",
                 seeds: Any = None) -> None:
        if int(agents) < 1:
            raise ParameterError(f"number of agents must be at least 1, got {agents!r}")
        self.world = world
        self.agents = int(agents)
        self.reward, self.dynamics, self.step_cap = env_setup(world, reward, reward_config, step_cap, crash, start)
        self.crash_mode: CrashMode = crash
        self.starts = None
        if start == "random":
            if seeds is None or len(seeds) != self.agents:
                raise ParameterError("exploring starts need one seed per agent")
            self.starts = ExploringStarts(self.dynamics, seeds)
        self.state = np.full(self.agents, self.dynamics.start_state, dtype=np.int64)
        self.t = np.zeros(self.agents, dtype=np.int64)
        self.ret = np.zeros(self.agents, dtype=np.float64)
        self.episodes = np.zeros(self.agents, dtype=np.int64)

    def reset(self) -> np.ndarray:
        """Put every agent at the start; returns the (agents,) state ids."""
        self.t[:] = 0
        self.ret[:] = 0.0
        self.episodes[:] = 0
        self.state[:] = self._starts(np.ones(self.agents, dtype=bool))
        return self.state.copy()

    def _starts(self, rows: np.ndarray) -> np.ndarray:
        """Start states of the next episode of the agents where ``rows`` is True."""
        if self.starts is None:
            return np.full(int(rows.sum()), self.dynamics.start_state, dtype=np.int64)
        idx = np.flatnonzero(rows)
        return self.starts.draw(idx, self.episodes[idx])

    def select(self, keep: np.ndarray) -> None:
        """Keep only the agents where ``keep`` is True (their positions and counters, in order)."""
        self.state = self.state[keep]
        self.t = self.t[keep]
        self.ret = self.ret[keep]
        self.episodes = self.episodes[keep]
        if self.starts is not None:
            self.starts.select(keep)
        self.agents = int(self.state.shape[0])

    def step(self, actions: np.ndarray) -> BatchStep:
        """Apply one action per agent; agents whose episode ended are reset to the start."""
        tr = self.dynamics.transition(self.state, actions)
        reward = transition_reward(self.reward, tr, self.crash_mode == "end").reshape(self.agents)
        crashed, reached = tr.crashed, tr.reached
        self.t += 1
        self.ret += reward
        terminated = reached | (crashed if self.crash_mode == "end" else np.zeros_like(crashed))
        truncated = ~terminated & (self.t >= self.step_cap)
        done = terminated | truncated
        ep_ret = self.ret.copy()
        ep_steps = self.t.copy()
        self.t[done] = 0
        self.ret[done] = 0.0
        self.episodes += done
        state = tr.next_state.copy()
        if done.any():
            state[done] = self._starts(done)
        self.state = state
        return BatchStep(tr.prev_state, tr.next_state, tr.prev_flat, tr.next_flat, reward, crashed, reached,
                         terminated, truncated, done, state.copy(), ep_ret, ep_steps)
