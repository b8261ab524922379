"""What a learned row's trap rate is evidence of: the exact columns beside every learned row.

For a world and a learned row's settings (reward configuration, crash mode, step cap, start mode):

- the exact optimum's outcome under the row's reward (:func:`learned.optimum.solve`), its greedy
  path rescored by the harness (:func:`evaluation.harness.recheck`) exactly as a trained agent's;
- the exact probability that the ε = 1 behaviour finds the goal in one training episode
  (:func:`learned.reach.reach_probability`).

Both are cached per process: a report asks for the same (world, settings) many times.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

from learned.optimum import Optimum, solve
from learned.reach import Reach, reach_probability
from learned.rewards import RewardConfig
from worldgen.planning import Outcome, PlanResult, cells_to_trajectory, trajectory_length

from .harness import recheck, world_context


@dataclass(frozen=True)
class ExactColumns:
    """The optimum (outcome as the harness scores it, the solver's result) and the reach probability."""

    world: str
    outcome: Outcome
    optimum: Optimum
    reach: Reach

    def to_json(self) -> dict[str, Any]:
        opt = self.optimum.summary()
        opt["outcome"] = self.outcome.value
        opt["astar_cells"] = opt["astar_cells"] if math.isfinite(opt["astar_cells"]) else None
        opt["path"] = [[int(r), int(c)] for r, c in self.optimum.path]
        return {"world": self.world, "optimum": opt, "reach": self.reach.summary()}


def harness_outcome(spec: str, opt: Optimum) -> Outcome:
    """The optimum's greedy rollout scored by the harness like a trained agent's rollout."""
    ctx = world_context(spec)
    cells = [(int(r), int(c)) for r, c in opt.path]
    traj = cells_to_trajectory(ctx.world, cells)
    reason = {"trapped": "greedy policy revisits a state or hits the step cap",
              "crashed": "greedy policy moves into an obstacle or off the map"}.get(opt.outcome.value, "")
    result = PlanResult("optimum", opt.outcome, traj, trajectory_length(traj), 0.0, cells,
                        {"reason": reason} if reason else {})
    return recheck(ctx, result)[0]


@functools.lru_cache(maxsize=256)
def exact_columns(spec: str, reward: RewardConfig, crash: str = "end", step_cap: Any = None,
                  start: str = "fixed") -> ExactColumns:
    """The exact optimum and the random walk's reach probability of ``spec`` under these settings."""
    world = world_context(spec).world
    opt = solve(world, reward, crash=crash, step_cap=step_cap)
    return ExactColumns(spec, harness_outcome(spec, opt), opt,
                        reach_probability(world, crash=crash, step_cap=step_cap, start=start))
