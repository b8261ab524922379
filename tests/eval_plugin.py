"""Test plugin for the evaluation tests: small worlds, toy planners and a toy learned backend.

Experiments load it with ``plugins = ["eval_plugin"]`` (the tests put this folder on PYTHONPATH
for subprocesses). Everything is deterministic given the seed.
"""
from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from evaluation.harness import AgentRun, register_backend, register_planner
from worldgen.errors import ParameterError
from worldgen.planning import Budget, Outcome, PlanResult, cells_to_trajectory, trajectory_length
from worldgen.registry import register_world
from worldgen.world import World


def open_world() -> World:
    """10×10 without obstacles, start top-left, goal bottom-right."""
    return World(np.zeros((10, 10), dtype=bool), (0, 0), (9, 9), name="evaltest-open")


def wall_world() -> World:
    """10×10 with a wall across column 5 except the bottom row."""
    occ = np.zeros((10, 10), dtype=bool)
    occ[:9, 5] = True
    return World(occ, (0, 0), (0, 9), name="evaltest-wall")


register_world("evaltest-open", open_world, "test: 10x10 open")
register_world("evaltest-wall", wall_world, "test: 10x10 with a wall")


class Line:
    """Straight line from start to goal, claimed reached (it crashes through any wall in between)."""

    name = "evaltest-line"

    def __init__(self, params: dict[str, Any]) -> None:
        self.sleep = float(params.pop("sleep", 0.0))
        if params:
            raise ParameterError(f"evaltest-line: unknown parameter(s) {', '.join(sorted(params))}")

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        t0 = time.perf_counter()
        if self.sleep:
            time.sleep(self.sleep)
        traj = np.array([world.cell_to_xy(world.start), world.cell_to_xy(world.goal)])
        return PlanResult(self.name, Outcome.REACHED, traj, trajectory_length(traj), time.perf_counter() - t0)


class Walk:
    """A seeded random walk of at most ``budget.steps`` grid moves; reached if it hits the goal, else trapped."""

    name = "evaltest-walk"

    def __init__(self, params: dict[str, Any]) -> None:
        if params:
            raise ParameterError("evaltest-walk takes no parameters")

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        rng = np.random.default_rng(seed)
        cells = [world.start]
        r, c = world.start
        h, w = world.shape
        for _ in range(budget.steps or 200):
            dr, dc = [(-1, 0), (1, 0), (0, -1), (0, 1)][int(rng.integers(4))]
            if 0 <= r + dr < h and 0 <= c + dc < w and not world.occ[r + dr, c + dc]:
                r, c = r + dr, c + dc
                cells.append((r, c))
            if (r, c) == world.goal:
                break
        traj = cells_to_trajectory(world, cells)
        out = Outcome.REACHED if (r, c) == world.goal else Outcome.TRAPPED
        return PlanResult(self.name, out, traj, trajectory_length(traj), 0.001, cells,
                          {"steps": len(cells) - 1})


class Boom:
    """Raises on one seed (``bad_seed``), works like Line on the others."""

    name = "evaltest-boom"

    def __init__(self, params: dict[str, Any]) -> None:
        self.bad = int(params.pop("bad_seed", 1))

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        if seed == self.bad:
            raise RuntimeError(f"boom on seed {seed}")
        return Line({}).plan(world, budget, seed)


class Die:
    """Kills its own worker process (as a crash in native code would) on seed 0."""

    name = "evaltest-die"

    def __init__(self, params: dict[str, Any]) -> None:
        pass

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        if seed == 0:
            os._exit(3)
        return Line({}).plan(world, budget, seed)


register_planner("evaltest-line", Line)
register_planner("evaltest-walk", Walk)
register_planner("evaltest-boom", Boom)
register_planner("evaltest-die", Die)


class ToyBackend:
    """A 'trainer' whose agents converge after a seed-dependent number of episodes.

    Config: ``reward`` ("traditional" or "cumulative": cumulative converges in about half the
    episodes), ``reading`` (accepted and ignored, as the real backends' reward reading),
    ``episodes`` (int).
    """

    def check(self, config: dict[str, Any]) -> None:
        unknown = set(config) - {"reward", "reading", "episodes"}
        if unknown:
            raise ParameterError(f"toy agent: unknown config key(s) {', '.join(sorted(unknown))}")
        if config.get("reward", "traditional") not in ("traditional", "cumulative"):
            raise ParameterError(f"toy agent: reward must be traditional or cumulative, got {config['reward']!r}")

    def train(self, world: World, config: dict[str, Any], seeds: tuple[int, ...], budget: Budget) -> list[AgentRun]:
        self.check(config)
        episodes = int(config.get("episodes", 40))
        fast = config.get("reward", "traditional") == "cumulative"
        out = []
        for s in seeds:
            rng = np.random.default_rng(s)
            conv = int(rng.integers(10, 30)) // (2 if fast else 1)
            success = (np.arange(episodes) >= conv).astype(float)
            ret = success * 10 + rng.normal(0, 1, episodes)
            trapped = s % 4 == 3
            res = Walk({}).plan(world, Budget(steps=5 if trapped else 10_000), s)
            out.append(AgentRun(seed=s, result=res, train_episodes=episodes, env_steps=episodes * 20,
                                train_wall_s=0.01, episodes_to_converge=None if trapped else conv,
                                curve={"return": ret, "success": success, "steps": np.full(episodes, 20),
                                       "epsilon": np.linspace(0.9, 0.1, episodes)}))
        return out


register_backend("evaltest-toy", ToyBackend)
