"""OMPL planners through the adapter: valid paths (densely re-checked), status, determinism, failures."""
from __future__ import annotations

import numpy as np
import ompl.base as ob
import pytest

from baselines import ompl_adapter
from baselines.sampling import SAMPLING_PLANNERS, OmplPlanner
from reference_geometry import dense_path_ok
from worldgen.continuous import ContinuousWorld
from worldgen.errors import ParameterError, UnknownNameError, WorldError
from worldgen.planning import Budget, Outcome
from worldgen.world import World


def corridor_world(cell: float = 2.0) -> World:
    """Two staggered walls: the path has to weave through one-cell gaps."""
    occ = np.zeros((16, 16), dtype=bool)
    occ[:13, 5] = True
    occ[3:, 10] = True
    return World(occ, (1, 1), (14, 14), cell_size=cell, name="corridor")


def test_bindings_provide_the_planners_we_name() -> None:
    for key in SAMPLING_PLANNERS:
        assert ompl_adapter.available(key), key
    assert not ompl_adapter.available("fmtstarstar")


@pytest.mark.parametrize("key", list(SAMPLING_PLANNERS))
def test_every_planner_returns_a_densely_valid_path(key: str) -> None:
    world = corridor_world()
    res = OmplPlanner(key).plan(world, Budget(time_s=0.15), seed=3)
    assert res.outcome is Outcome.REACHED, res.stats
    assert res.stats["ompl_status"] == "exact_solution"
    traj = res.trajectory
    assert np.allclose(traj[0], world.cell_to_xy(world.start)) and np.allclose(traj[-1], world.cell_to_xy(world.goal))
    assert dense_path_ok(world, traj, 0.25 * world.cell_size)
    assert res.length_m == pytest.approx(float(np.linalg.norm(np.diff(traj, axis=0), axis=1).sum()))
    assert res.stats["length_after_simplify_m"] <= res.stats["length_before_simplify_m"] + 1e-9
    assert res.stats["validity_checks"] + res.stats["motion_checks"] > 0


def test_fcl_checker_plans_valid_paths_too() -> None:
    world = corridor_world(cell=1.0)
    res = OmplPlanner("rrtconnect", checker="fcl", radius=0.4).plan(world, Budget(time_s=0.5), seed=1)
    assert res.outcome is Outcome.REACHED
    assert dense_path_ok(world, res.trajectory, 0.4)


@pytest.mark.parametrize("key", ["rrt", "rrtconnect", "rrtstar", "prm", "prmstar"])
def test_a_step_budget_makes_runs_repeatable(key: str) -> None:
    world = corridor_world()
    p = OmplPlanner(key, simplify=False)
    a = p.plan(world, Budget(steps=3000), seed=11)
    b = p.plan(world, Budget(steps=3000), seed=11)
    c = p.plan(world, Budget(steps=3000), seed=12)
    assert a.outcome == b.outcome
    assert np.array_equal(a.trajectory, b.trajectory)
    assert a.stats["validity_checks"] == b.stats["validity_checks"]
    assert not np.array_equal(a.trajectory, c.trajectory)


def test_unreachable_goal_is_failed_not_an_exception() -> None:
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 5] = True
    world = World(occ, (0, 0), (9, 9))
    res = OmplPlanner("rrtconnect").plan(world, Budget(time_s=0.2), seed=0)
    assert res.outcome is Outcome.FAILED and "unreachable" in res.stats["reason"]
    assert len(res.trajectory) == 1


def test_timeout_is_failed_with_ompl_status() -> None:
    world = corridor_world()
    res = OmplPlanner("rrt", goal_bias=0.0, range=0.05).plan(world, Budget(steps=50), seed=0)
    assert res.outcome is Outcome.FAILED
    assert res.stats["ompl_status"] in ("timeout", "approximate_solution")


def test_prm_out_of_checks_is_a_timeout() -> None:
    world = corridor_world()
    res = OmplPlanner("prm").plan(world, Budget(steps=30), seed=0)
    assert res.outcome is Outcome.FAILED and res.stats["ompl_status"] == "timeout"
    assert res.stats["validity_checks"] + res.stats["motion_checks"] < 30 + 30


def test_roadmap_query_returns_the_shortest_route() -> None:
    """Hand-made roadmap: start (0,0), goal (10,0) via (5,5) (14.1 m) or via (5,-1) (10.2 m)."""
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(-10.0)
    bounds.setHigh(10.0)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    pd = ob.PlannerData(si)
    ids, states = [], []  # the roadmap holds pointers: keep the states alive
    for k, (x, y) in enumerate([(0.0, 0.0), (10.0, 0.0), (5.0, 5.0), (5.0, -1.0)]):
        states.append(space.allocState())
        states[-1][0], states[-1][1] = x, y
        add = pd.addStartVertex if k == 0 else pd.addGoalVertex if k == 1 else pd.addVertex
        ids.append(add(ob.PlannerDataVertex(states[-1])))
    for a, b in [(0, 2), (2, 1)]:
        pd.addEdge(ids[a], ids[b])
        pd.addEdge(ids[b], ids[a])
    route = lambda: [(s[0], s[1]) for s in ompl_adapter._shortest_roadmap_path(pd)]  # noqa: E731
    assert route() == [(0.0, 0.0), (5.0, 5.0), (10.0, 0.0)]
    for a, b in [(0, 3), (3, 1)]:
        pd.addEdge(ids[a], ids[b])
        pd.addEdge(ids[b], ids[a])
    assert route() == [(0.0, 0.0), (5.0, -1.0), (10.0, 0.0)]


def test_disc_colliding_at_the_start_is_a_clear_error() -> None:
    occ = np.zeros((8, 8), dtype=bool)
    occ[1, 0] = True
    world = World(occ, (0, 0), (7, 7))
    with pytest.raises(WorldError, match="start"):
        OmplPlanner("rrt", radius=0.7).plan(world, Budget(time_s=0.1), seed=0)


def test_adapter_reports_unknown_planners_and_bad_budgets() -> None:
    cw = ContinuousWorld.from_world(corridor_world())
    with pytest.raises(UnknownNameError, match="unknown OMPL planner"):
        ompl_adapter.solve(cw, "lazyprmstarstar", seed=0, time_s=0.1, max_checks=None, settings={}, simplify=False)
    with pytest.raises(ParameterError):
        ompl_adapter.solve(cw, "rrt", seed=0, time_s=None, max_checks=None, settings={}, simplify=False)


def test_a_planner_missing_from_the_bindings_is_reported_not_faked(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(ompl_adapter.OMPL_PLANNERS, "ghost", ("GhostRRT", False))
    assert not ompl_adapter.available("ghost")
    cw = ContinuousWorld.from_world(corridor_world())
    with pytest.raises(UnknownNameError, match="not provided by the installed ompl bindings"):
        ompl_adapter.solve(cw, "ghost", seed=0, time_s=0.1, max_checks=None, settings={}, simplify=False)
