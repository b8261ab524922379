"""The random walker's exact reach probability (learned.reach): brute-force enumeration of every
action sequence on tiny worlds, closed forms, the bracket of the early stop, the paper worlds."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from learned.reach import reach_probability
from worldgen.errors import ParameterError
from worldgen.grid import MOVES
from worldgen.registry import load_world
from worldgen.world import World

from test_optimum import plain_move


def brute_force(world: World, start: tuple[int, int], crash_ends: bool, cap: int) -> float:
    """Probability over all 8^cap equally likely action sequences that the walk reaches the goal."""
    hits = 0
    for seq in itertools.product(range(8), repeat=cap):
        s = start
        for a in seq:
            s2, crashed = plain_move(world.occ, s, MOVES[a])
            if crashed and crash_ends:
                break
            s = s2
            if s == world.goal:
                hits += 1
                break
    return hits / 8 ** cap


def tiny_world() -> World:
    occ = np.zeros((3, 3), bool)
    occ[1, 1] = True
    return World(occ, start=(0, 0), goal=(2, 1))


@pytest.mark.parametrize("crash", ["end", "refuse"])
@pytest.mark.parametrize("cap", [1, 3, 5])
def test_fixed_start_matches_enumeration(crash, cap):
    w = tiny_world()
    r = reach_probability(w, crash=crash, step_cap=cap, rtol=0)
    assert r.steps == cap and r.bound == 0.0
    assert r.probability == pytest.approx(brute_force(w, w.start, crash == "end", cap), abs=1e-15)


@pytest.mark.parametrize("crash", ["end", "refuse"])
def test_exploring_starts_average_the_free_non_goal_cells(crash):
    w = tiny_world()
    starts = [(r, c) for r in range(3) for c in range(3) if not w.occ[r, c] and (r, c) != w.goal]
    expected = np.mean([brute_force(w, s, crash == "end", 4) for s in starts])
    r = reach_probability(w, crash=crash, step_cap=4, start="random", rtol=0)
    assert r.probability == pytest.approx(expected, abs=1e-15)


def test_two_cell_corridor_closed_forms():
    """1×2, goal to the right: one move in 8 reaches, the other 7 leave the map."""
    w = World(np.zeros((1, 2), bool), start=(0, 0), goal=(0, 1))
    for cap in (1, 5, 50):
        assert reach_probability(w, "end", cap).probability == pytest.approx(1 / 8)
        assert reach_probability(w, "refuse", cap, rtol=0).probability == pytest.approx(1 - (7 / 8) ** cap)


def test_early_stop_brackets_the_exact_value():
    w = load_world("fig13")
    exact = reach_probability(w, "refuse", 400, rtol=0)
    early = reach_probability(w, "refuse", 400, rtol=1e3)
    assert early.steps < exact.steps == 400
    assert early.probability <= exact.probability <= early.probability + early.bound


def test_the_paper_worlds_known_values():
    """Fixed start: crash ends (cap 2 (H + W)) against refused crashes with a cap of H·W."""
    fig13, env1 = load_world("fig13"), load_world("env1")
    assert reach_probability(fig13, "end").probability == pytest.approx(1.1e-13, rel=0.05)
    assert reach_probability(env1, "end").probability == pytest.approx(7.9e-10, rel=0.05)
    assert reach_probability(fig13, "refuse", "HW").probability == pytest.approx(1.4e-2, rel=0.05)
    assert reach_probability(env1, "refuse", "HW").probability == pytest.approx(2.1e-2, rel=0.05)
    # With crashes ending the walk, a longer cap stays in the same order of magnitude.
    assert reach_probability(fig13, "end", "HW").probability < 2e-13


def test_start_on_the_goal_and_bad_input():
    w = World(np.zeros((2, 2), bool), start=(1, 1), goal=(1, 1))
    assert reach_probability(w).probability == 1.0
    with pytest.raises(ParameterError):
        reach_probability(tiny_world(), crash="bounce")
    with pytest.raises(ParameterError):
        reach_probability(tiny_world(), start="anywhere")
    with pytest.raises(ParameterError):
        reach_probability(tiny_world(), step_cap=-3)
