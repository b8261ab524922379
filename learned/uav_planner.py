"""A trained continuous agent behind the common :class:`worldgen.planning.Planner` interface.

The continuous counterpart of :mod:`learned.agent_planner`: "hot start" (paper §III-A), the agent
plans by rolling out its deterministic policy from the start in :class:`learned.uavenv.UAVNavEnv`
on the planning world. The rollout's positions are the trajectory, scored by the harness like
every planner's:

* ``reached``: the trajectory gets the goal centre appended (the rollout stops on the goal disc's
  rim) and goes through :func:`worldgen.continuous.checked_result`, the exact disc-segment
  validation every planner's path passes; if any segment (the last one included) collides, the
  outcome becomes ``crashed`` with the reason in ``stats["invalid_reason"]``.
* ``crashed``: the env refused or ended on a crash; the trajectory ends where the UAV stood.
* ``trapped``: neither within the step cap (``Budget.steps``, else the env's ``2 (H + W)``).
* ``failed``: the rollout took longer than ``Budget.time_s``.

``policy`` is any callable mapping one 40-float observation to an action ``[v, ϑ]`` (a callable
with a ``reset()`` method, such as a recurrent :class:`learned.ddpg.DDPGPolicy`, is reset at the
start of every rollout), or an object with SB3's ``predict(obs, deterministic=True)`` (e.g. a
:mod:`learned.sb3_td3` model).
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from worldgen.continuous import checked_result
from worldgen.planning import Budget, Outcome, PlanResult
from worldgen.world import World

from .uavenv import UAVConfig, UAVNavEnv


def _as_callable(policy: Any) -> Callable[[np.ndarray], np.ndarray]:
    if hasattr(policy, "predict"):
        return lambda obs: policy.predict(obs, deterministic=True)[0]
    if callable(policy):
        return policy
    from worldgen.errors import ParameterError

    raise ParameterError(f"policy must be callable or have predict(obs, deterministic=True), got {type(policy).__name__}")


class ContinuousAgentPlanner:
    """A deterministic continuous policy as a planner named ``name`` (module docstring)."""

    def __init__(self, policy: Any, name: str = "uav-agent", config: UAVConfig = UAVConfig()) -> None:
        self.act = _as_callable(policy)
        self.name = str(name)
        self.config = config

    def plan(self, world: World, budget: Budget = Budget(), seed: int = 0) -> PlanResult:
        """Roll out the policy on ``world``; ``seed`` is unused (the policy and world are deterministic)."""
        cfg = replace(self.config, start="fixed")  # a planner plans from the world's start
        if budget.steps is not None:
            cfg = replace(cfg, step_cap=int(budget.steps))
        env = UAVNavEnv(world, config=cfg)
        t0 = time.perf_counter()
        if hasattr(self.act, "reset"):  # a recurrent policy starts each rollout from its initial state
            self.act.reset()
        obs, info = env.reset()
        traj = [info["position"]]
        outcome = Outcome.TRAPPED
        while True:
            obs, _, term, trunc, info = env.step(self.act(obs))
            if info["crashed"]:
                outcome = Outcome.CRASHED
                break
            traj.append(info["position"])
            if info["reached"]:
                outcome = Outcome.REACHED
                traj.append(env.core.goal_xy.copy())
                break
            if term or trunc:
                break
        elapsed = time.perf_counter() - t0
        if budget.time_s is not None and elapsed > budget.time_s:
            outcome = Outcome.FAILED
        stats = {"steps": int(info["steps"]), "crash_mode": cfg.crash, "step_cap": env.core.step_cap}
        params = {"v_max_cells": cfg.v_max, "dt_s": cfg.dt, "sensor_range_cells": cfg.sensor_range,
                  "goal_radius_cells": cfg.goal_radius, "map": cfg.map}
        return checked_result(env.core.cw, self.name, np.asarray(traj), elapsed, stats, params, outcome=outcome)
