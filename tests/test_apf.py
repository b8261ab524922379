"""APF and APF-RS, and the shared no-progress detector."""
from __future__ import annotations

import numpy as np
import pytest

from baselines.apf import APFParams, APFPlanner
from reference_geometry import dense_path_ok
from worldgen.distance import distance_field
from worldgen.errors import ParameterError, WorldError
from worldgen.planning import Budget, Outcome
from worldgen.progress import ProgressMonitor, ProgressParams, cost_at, detect
from worldgen.world import World


def u_trap(cell: float = 1.0) -> World:
    """26x26: a U (arms rows 6 and 19 from col 8, back wall col 15) opening toward the start."""
    occ = np.zeros((26, 26), dtype=bool)
    occ[6:20, 15] = True
    occ[6, 8:16] = True
    occ[19, 8:16] = True
    return World(occ, (12, 2), (12, 23), cell_size=cell, name="u-trap")


@pytest.mark.parametrize("cell", [1.0, 2.5])
def test_apf_is_trapped_in_a_u_and_apf_rs_gets_out(cell: float) -> None:
    world = u_trap(cell)
    apf = APFPlanner(rs=False).plan(world, Budget(), seed=0)
    assert apf.outcome is Outcome.TRAPPED
    assert apf.stats["trap"] in ("revisit", "stall", "step_cap")
    end = apf.trajectory[-1] / cell
    assert 8 <= end[0] <= 15 and 6 <= end[1] <= 20  # stuck inside the pocket
    assert not np.allclose(apf.trajectory[-1], world.cell_to_xy(world.goal))
    rs = APFPlanner(rs=True).plan(world, Budget(), seed=0)
    assert rs.outcome is Outcome.REACHED, rs.stats
    assert np.allclose(rs.trajectory[-1], world.cell_to_xy(world.goal))
    assert dense_path_ok(world, rs.trajectory, 0.25 * cell)
    assert rs.stats["target_switches"] >= 2


def test_apf_reaches_the_goal_in_open_space_along_a_straight_line() -> None:
    world = World(np.zeros((12, 12), dtype=bool), (2, 2), (9, 9))
    res = APFPlanner().plan(world, Budget(), seed=0)
    assert res.outcome is Outcome.REACHED
    straight = np.hypot(7, 7)
    assert res.length_m == pytest.approx(straight, rel=0.02)
    assert dense_path_ok(world, res.trajectory, 0.25)


def test_apf_is_deterministic() -> None:
    world = u_trap()
    for rs in (False, True):
        a = APFPlanner(rs=rs).plan(world, Budget(), seed=0)
        b = APFPlanner(rs=rs).plan(world, Budget(), seed=99)
        assert a.outcome == b.outcome and np.array_equal(a.trajectory, b.trajectory)


def test_step_cap_is_trapped_never_reached() -> None:
    world = World(np.zeros((30, 30), dtype=bool), (1, 1), (28, 28))
    res = APFPlanner().plan(world, Budget(steps=20), seed=0)
    assert res.outcome is Outcome.TRAPPED and res.stats["trap"] == "step_cap"
    assert len(res.trajectory) == 21


def test_unreachable_goal_is_failed_and_start_in_obstacle_is_an_error() -> None:
    occ = np.zeros((10, 10), dtype=bool)
    occ[:, 5] = True
    world = World(occ, (0, 0), (9, 9))
    for rs in (False, True):
        res = APFPlanner(rs=rs).plan(world, Budget(), seed=0)
        assert res.outcome is Outcome.FAILED and "unreachable" in res.stats["reason"]
    occ = np.zeros((6, 6), dtype=bool)
    occ[0, 1] = True
    with pytest.raises(WorldError, match="start"):
        APFPlanner(config=APFParams(radius=0.7)).plan(World(occ, (0, 0), (5, 5)), Budget(), seed=0)


def test_apf_params_are_validated() -> None:
    with pytest.raises(ParameterError, match="step"):
        APFParams(step=0.0)
    with pytest.raises(ParameterError, match="k_rep"):
        APFParams(k_rep=-1.0)
    with pytest.raises(ParameterError, match="window"):
        APFParams(window=-3)
    with pytest.raises(ParameterError):
        APFParams(nodes="pieces")


# ------------------------------------------------------------------------ the shared detector

def _line_world() -> tuple[np.ndarray, float]:
    occ = np.zeros((5, 40), dtype=bool)
    return distance_field(occ, (2, 39)), 2.0


def test_cost_at_reads_the_holding_cell() -> None:
    field, s = _line_world()
    c = cost_at(field, s, np.array([[1.0, 5.0], [78.9, 5.0], [-1.0, 5.0]]))
    assert c[0] == field[2, 0] and c[1] == 0.0 and np.isinf(c[2])


def test_progress_along_a_line_is_not_a_trap() -> None:
    field, s = _line_world()
    traj = np.column_stack([np.linspace(1.0, 79.0, 200), np.full(200, 5.0)])
    assert detect(field, s, traj, ProgressParams(window=20, min_gain=0.5)) is None


def test_stall_is_detected_after_the_window() -> None:
    field, s = _line_world()
    traj = np.column_stack([np.concatenate([np.linspace(1.0, 20.0, 30), np.full(50, 20.0) + np.arange(50) % 2 * 0.3]),
                            np.full(80, 5.0)])
    v = detect(field, s, traj, ProgressParams(window=25, min_gain=0.5, revisit_tol=0.0))
    assert v is not None and v.reason == "stall" and 29 + 25 - 2 <= v.step <= 29 + 25 + 1


def test_revisit_needs_the_same_key_and_the_gap() -> None:
    field, s = _line_world()
    traj = np.array([[1.0, 5.0], [2.0, 5.0], [3.0, 5.0], [4.0, 5.0], [5.0, 5.0], [3.0, 5.0]])
    p = ProgressParams(window=100, revisit_tol=0.1, min_gap=2)
    v = detect(field, s, traj, p)
    assert v is not None and v.reason == "revisit" and v.step == 5
    assert detect(field, s, traj, p, keys=np.array([0, 0, 0, 0, 0, 1])) is None
    assert detect(field, s, traj, ProgressParams(window=100, revisit_tol=0.1, min_gap=4)) is None


def test_monitor_and_detect_agree_and_step_cap() -> None:
    field, s = _line_world()
    traj = np.column_stack([np.linspace(1.0, 30.0, 60), np.full(60, 5.0)])
    mon = ProgressMonitor(field, s, ProgressParams(window=10), step_cap=40)
    verdicts = [mon.update(x, y) for x, y in traj]
    first = next(v for v in verdicts if v is not None)
    assert first.reason == "step_cap" and first.step == 40
    assert detect(field, s, traj, ProgressParams(window=10), step_cap=40) == first
    with pytest.raises(ParameterError):
        ProgressParams(window=0)


def test_apf_rs_defaults_to_component_pieces_and_reports_them() -> None:
    res = APFPlanner(rs=True).plan(u_trap(), Budget(), seed=0)
    assert res.stats["nodes"] == "components" and "escapes" in res.stats
    paper = APFPlanner(rs=True, config=APFParams(nodes="paper")).plan(u_trap(), Budget(), seed=0)
    assert paper.stats["nodes"] == "paper" and paper.outcome is Outcome.REACHED


@pytest.mark.slow
def test_apf_rs_boundary_following_gets_unpinned() -> None:
    # Pinned below a wall corner with its (fine-level) target straight behind it, APF-RS chatters in
    # place and the revisit test ends the run; following the wall's boundary frees it.
    from worldgen.registry import resolve

    world = resolve("trap:size=20,traps=2,walls=2,clutter=0.1,seed=7").world
    stuck = APFPlanner(rs=True, config=APFParams(escape=False)).plan(world, Budget(), seed=0)
    assert stuck.outcome is Outcome.TRAPPED and stuck.stats["trap"] == "revisit"
    free = APFPlanner(rs=True).plan(world, Budget(), seed=0)
    assert free.outcome is Outcome.REACHED and free.stats["escapes"] >= 1
    assert dense_path_ok(world, free.trajectory, 0.25)
