"""A trained grid agent behind the common :class:`worldgen.planning.Planner` interface.

"Hot start" (paper §III-A): the agent already has a network for the world and plans by rolling
out its greedy policy from the start — outcome ``reached``, ``crashed`` (an illegal move) or
``trapped`` (a revisited state, or the step cap); ``time_s`` is the wall time of that rollout.
Under the entry RS reading (from the bundle's reward config) the rollout tracks the entry border
on the planning world's segmentation, computed before the clock starts (world analysis).
"""
from __future__ import annotations

import time
from pathlib import Path

import torch

from worldgen.errors import ParameterError, WorldError
from worldgen.grid import path_length
from worldgen.planning import Budget, Outcome, PlanResult, cells_to_trajectory
from worldgen.world import World

from .agent_io import AgentBundle, load_agents
from .dqn.trainer import greedy_policy
from .gridenv import grid_dynamics, greedy_rollout


class GridAgentPlanner:
    """Agent ``index`` of a bundle as a planner (name: the algorithm, e.g. ``dqn`` or ``sb3-dqn``)."""

    def __init__(self, bundle: AgentBundle, index: int = 0) -> None:
        if not 0 <= int(index) < bundle.agents:
            raise ParameterError(f"agent index {index} out of range (the bundle has {bundle.agents} agents)")
        self.bundle = bundle
        self.index = int(index)
        self.params = [p[self.index:self.index + 1].detach() for p in bundle.params]
        algo = bundle.config.algo
        self.name = f"sb3-{algo}" if bundle.implementation == "stable-baselines3" else algo

    @classmethod
    def from_file(cls, path: str | Path, index: int = 0) -> "GridAgentPlanner":
        return cls(load_agents(path), index)

    def plan(self, world: World, budget: Budget = Budget(), seed: int = 0) -> PlanResult:
        """Greedy rollout on ``world`` (its shape must be the training world's); ``seed`` is unused
        (the greedy policy is deterministic)."""
        b = self.bundle
        if tuple(world.shape) != tuple(b.world_shape):
            raise WorldError(f"agent trained on a {b.world_shape[0]}x{b.world_shape[1]} world ({b.world_name!r}) "
                             f"cannot plan on the {world.shape[0]}x{world.shape[1]} world {world.name!r}")
        cap = budget.steps if budget.steps is not None else (b.config.step_cap or 2 * sum(world.shape))
        dynamics = grid_dynamics(world, reward_config=b.reward_config)
        t0 = time.perf_counter()
        policy = greedy_policy(self.params, b.config.head, torch.from_numpy(dynamics.observations(b.config.inputs)))
        roll = greedy_rollout(dynamics, policy, 1, int(cap))
        elapsed = time.perf_counter() - t0
        outcome = roll.outcomes[0]
        if budget.time_s is not None and elapsed > budget.time_s:
            outcome = Outcome.FAILED
        cells = [(int(r), int(c)) for r, c in roll.paths[0]]
        return PlanResult(
            planner=self.name, outcome=outcome, trajectory=cells_to_trajectory(world, cells),
            length_m=path_length(cells) * world.cell_size, time_s=elapsed, cells=cells,
            stats={"agent_index": self.index, "seed": b.seeds[self.index], "trained_on": b.world_name,
                   "same_world": world.content_hash() == b.world_hash, "steps": len(cells) - 1},
            params={"head": b.config.head, "algo": b.config.algo, "implementation": b.implementation})


def planners_from_file(path: str | Path) -> list[GridAgentPlanner]:
    """Every agent of a saved run as a planner."""
    bundle = load_agents(path)
    return [GridAgentPlanner(bundle, i) for i in range(bundle.agents)]
