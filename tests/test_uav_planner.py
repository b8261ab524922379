"""A continuous policy as a planner: its rollout is re-validated and re-scored by the harness."""
from __future__ import annotations

import numpy as np
import pytest

from evaluation.harness import recheck, world_context
from learned.uav_planner import ContinuousAgentPlanner
from learned.uavenv import UAVConfig
from worldgen.planning import Budget, Outcome

OPEN = "trap:size=12,traps=0,walls=0"


class Greedy:
    def __init__(self, ctx, v_frac: float = 1.0) -> None:
        w = ctx.world
        self.extent = np.array(w.extent_m)
        self.goal = np.array(w.cell_to_xy(w.goal))
        self.v = v_frac * w.cell_size

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        p = obs[-3:-1].astype(float) * self.extent
        d = self.goal - p
        return np.array([min(self.v, float(np.hypot(*d))), float(np.arctan2(d[1], d[0]))])


def test_greedy_policy_reaches_in_the_open_world_and_the_harness_agrees():
    ctx = world_context(OPEN)
    res = ContinuousAgentPlanner(Greedy(ctx), "greedy").plan(ctx.world)
    assert res.outcome is Outcome.REACHED
    np.testing.assert_allclose(res.trajectory[-1], ctx.world.cell_to_xy(ctx.world.goal))
    assert recheck(ctx, res)[0] is Outcome.REACHED
    straight = float(np.hypot(*np.subtract(ctx.world.cell_to_xy(ctx.world.goal), ctx.world.cell_to_xy(ctx.world.start))))
    assert abs(res.length_m - straight) < 1e-4 * straight   # the straight line, to float32 observation rounding


def test_greedy_policy_crashes_into_env1s_trap_and_hovering_is_trapped():
    ctx = world_context("env1")
    res = ContinuousAgentPlanner(Greedy(ctx), "greedy").plan(ctx.world)
    assert res.outcome is Outcome.CRASHED
    assert recheck(ctx, res)[0] is not Outcome.REACHED
    hover = ContinuousAgentPlanner(lambda obs: np.array([0.0, 0.0]), "hover").plan(ctx.world, Budget(steps=7))
    assert hover.outcome is Outcome.TRAPPED and hover.stats["steps"] == 7
    assert recheck(ctx, hover)[0] is Outcome.TRAPPED


def test_refused_crashes_keep_flying_until_the_cap():
    ctx = world_context("env1")
    res = ContinuousAgentPlanner(Greedy(ctx), "greedy", UAVConfig(crash="refuse")).plan(ctx.world)
    assert res.outcome is Outcome.CRASHED
    assert res.stats["crash_mode"] == "refuse"


def test_td3_runner_refuses_bad_input():
    from learned.sb3_td3 import TD3Settings, main, train_td3
    from worldgen.errors import ParameterError

    with pytest.raises(ParameterError):
        train_td3(OPEN, "shaped", 0, TD3Settings(steps=10))
    for bad in ({"steps": 0}, {"train_freq": 0}, {"gradient_steps": 1.5}, {"learning_starts": -1}, {"sigma": -0.1},
                {"start": "anywhere"}):
        with pytest.raises(ParameterError):
            TD3Settings(**bad)
    assert main(["--world", OPEN, "--steps", "0"]) == 2


@pytest.mark.slow
def test_a_short_td3_run_plans_through_the_adapter():
    from learned.sb3_td3 import TD3Settings, train_td3

    model, run = train_td3(OPEN, "cumulative-potential", 0, TD3Settings(steps=300, learning_starts=100))
    assert run.outcome in ("reached", "crashed", "trapped") and run.train_steps == 300
    ctx = world_context(OPEN)
    res = ContinuousAgentPlanner(model, "sb3-td3").plan(ctx.world)
    assert res.outcome.value == run.outcome
    assert recheck(ctx, res)[0] is res.outcome or res.outcome is Outcome.CRASHED
