"""Sampling-based planners (OMPL) as :class:`worldgen.planning.Planner` objects.

RRT, RRT*, RRTConnect, PRM, PRM*, BIT* and InformedRRT* through :mod:`baselines.ompl_adapter` (the
only module importing OMPL), in the continuous world with the UAV as a disc. Lengths given to a
planner (``radius``, ``range``) are in cells, so defaults suit every map scale; results are metres.

Outcome: ``reached`` for an exact OMPL solution that passes the shared validator; ``failed`` for
no exact solution within the budget (OMPL's status, e.g. ``timeout`` or ``approximate_solution``,
is kept in ``stats["ompl_status"]``) or for a goal the grid says is unreachable (for a disc of
positive radius a goal cut off on the grid is cut off in the continuous world too, so the budget
is not spent searching for it). A start or goal where the disc collides raises
:class:`~worldgen.errors.WorldError`.

Budget: ``time_s`` (default 1 s when neither limit is given) and/or ``steps`` = a cap on
collision checks (state validity plus motion checks), which makes a seeded run repeatable
whatever the machine's speed (PRM and PRM* included: the adapter grows their roadmap from one
thread, see :mod:`baselines.ompl_adapter`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from worldgen.continuous import DEFAULT_RADIUS_CELLS, checked_result, continuous_world, start_point
from worldgen.grid import is_reachable
from worldgen.planning import Budget, Outcome, PlanResult
from worldgen.world import World

from . import ompl_adapter

__all__ = ["OmplPlanner", "SAMPLING_PLANNERS", "DEFAULT_TIME_S"]

#: Default time budget (s) when a Budget gives neither time nor steps.
DEFAULT_TIME_S = 1.0
#: planner name -> one-line summary
SAMPLING_PLANNERS: dict[str, str] = {
    "rrt": "OMPL RRT (rapidly-exploring random tree), first solution",
    "rrtstar": "OMPL RRT* (asymptotically optimal RRT), uses the whole time budget",
    "rrtconnect": "OMPL RRTConnect (bidirectional RRT), first solution",
    "prm": "OMPL PRM (probabilistic roadmap), first solution",
    "prmstar": "OMPL PRM* (asymptotically optimal roadmap), uses the whole time budget",
    "bitstar": "OMPL BIT* (batch informed trees), uses the whole time budget",
    "informedrrtstar": "OMPL Informed RRT*, uses the whole time budget",
}


@dataclass
class OmplPlanner:
    """One OMPL planner with its settings.

    ``radius`` disc radius (cells), ``range`` maximum motion length (cells; 0 = OMPL's default of
    a fifth of the space's extent), ``goal_bias`` (RRT family), ``simplify`` run OMPL's path
    simplifier on a solution, ``checker`` 'raster' (distance transform + exact band) or 'fcl',
    ``stop_on_first`` stop an optimal planner at its first solution (None: only non-optimal ones).
    """

    key: str
    radius: float = DEFAULT_RADIUS_CELLS
    range: float = 0.0
    goal_bias: float = 0.05
    simplify: bool = True
    checker: str = "raster"
    stop_on_first: bool | None = None
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.key

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        t0 = time.perf_counter()
        cw = continuous_world(world, self.radius)
        cw.check_start_goal()
        setup_s = time.perf_counter() - t0
        if cw.radius > 0 and not is_reachable(world):
            return checked_result(cw, self.name, start_point(world), time.perf_counter() - t0,
                                  {"reason": "goal unreachable from start", "ompl_status": "not_run"},
                                  self.params, outcome=Outcome.FAILED)
        time_s = budget.time_s if (budget.time_s is not None or budget.steps is not None) else DEFAULT_TIME_S
        settings: dict[str, float | int] = {"range": self.range * world.cell_size, "goal_bias": self.goal_bias}
        if self.stop_on_first is not None:
            settings["stop_on_first"] = int(self.stop_on_first)
        run = ompl_adapter.solve(cw, self.key, seed=seed, time_s=time_s, max_checks=budget.steps,
                                 settings=settings, simplify=self.simplify, checker=self.checker)
        elapsed = time.perf_counter() - t0
        stats = dict(run.stats)
        stats["setup_time_s"] = setup_s
        if not run.exact:
            stats.setdefault("reason", f"no exact solution within the budget (OMPL: {run.status})")
            return checked_result(cw, self.name, run.path, elapsed, stats, self.params, outcome=Outcome.FAILED)
        return checked_result(cw, self.name, run.path, elapsed, stats, self.params)

