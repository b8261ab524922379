"""The continuous step reward agrees with the reward module: values and the grid's readings."""
from __future__ import annotations

import numpy as np
import pytest

from learned.rewards import ContinuousReward, RewardConfig, build_grid_reward
from learned.uav_reward import READINGS, UAVReward
from worldgen.errors import ParameterError
from worldgen.grid import MOVES
from worldgen.registry import load_world


@pytest.mark.parametrize("name", ["env1", "london"])
@pytest.mark.parametrize("cfg", [RewardConfig(), RewardConfig(l=2, C=0.3), RewardConfig(rs="hard"),
                                 RewardConfig(rs="soft", omega=0.3, rho=0.7), RewardConfig(model="traditional")])
def test_values_match_continuous_reward(name, cfg):
    w = load_world(name)
    rng = np.random.default_rng(0)
    p = rng.uniform([0, 0], w.extent_m, (500, 2))
    ref = ContinuousReward(w, cfg).at(p) if cfg.model == "cumulative" else np.zeros(len(p))
    np.testing.assert_allclose(UAVReward(w, cfg).value(p), ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("reading,goal_phi", [("literal", None), ("potential", "zero"), ("potential", "map"),
                                              ("increment", "zero"), ("increment", "map")])
@pytest.mark.parametrize("rs", ["none", "hard", "soft"])
@pytest.mark.parametrize("crash_ends", [True, False])
def test_step_reward_at_cell_centres_is_the_grid_reward(reading, goal_phi, rs, crash_ends):
    w = load_world("fig13")
    cfg = RewardConfig(reading=reading, rs=rs, goal_phi=goal_phi)
    grid = build_grid_reward(w, cfg)
    cont = UAVReward(w, cfg, crash_ends=crash_ends)
    H, W = w.shape
    free = np.argwhere(~w.occ)
    free = free[(free != w.goal).any(axis=1)]  # an episode never steps from inside the goal disc
    rng = np.random.default_rng(1)
    prev = free[rng.integers(len(free), size=400)]
    nxt = np.clip(prev + np.array(MOVES)[rng.integers(8, size=400)], 0, [H - 1, W - 1])
    beside = np.array([np.add(w.goal, m) for m in MOVES])  # steps into the goal, from each side
    beside = beside[~w.occ[beside[:, 0], beside[:, 1]]]
    prev, nxt = np.vstack([prev, beside]), np.vstack([nxt, np.tile(w.goal, (len(beside), 1))])
    n = len(prev)
    crashed = w.occ[nxt[:, 0], nxt[:, 1]] | (rng.random(n) < 0.1)
    reached = ~crashed & (nxt == w.goal).all(axis=1)
    assert reached.sum() >= 3
    centre = lambda c: (c[:, ::-1] + 0.5) * w.cell_size  # noqa: E731
    phi_prev = cont.value(centre(prev))
    got = cont.step(phi_prev, cont.value(centre(nxt)), crashed, reached)
    ref = grid.step_reward(prev[:, 0] * W + prev[:, 1], nxt[:, 0] * W + nxt[:, 1], crashed, reached,
                           crash_ends=crash_ends)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_goal_phi_map_makes_arriving_pay_in_open_space():
    """Hand-checked: beside the goal of the open 12x12 world Φ = C·9/1 = 4.5 (d floored at 1);
    arriving pays 1 − 4.5 with Φ(goal) = 0 and 1 + γ·4.5 − 4.5 = 0.775 with Φ(goal) = R(goal) = 4.5
    (potential) or 1 + 4.5 − 4.5 = 1 (increment)."""
    w = load_world("trap:size=12,traps=0,walls=0")
    beside = np.asarray(w.cell_to_xy((w.goal[0] + 1, w.goal[1])), dtype=np.float64)
    cases = {("potential", "zero"): 1 - 4.5, ("potential", "map"): 1 + 0.95 * 4.5 - 4.5,
             ("increment", "map"): 1.0, ("increment", "zero"): 1 - 4.5}
    for (reading, goal_phi), want in cases.items():
        r = UAVReward(w, RewardConfig(reading=reading, goal_phi=goal_phi))
        phi = r.value(beside)
        np.testing.assert_allclose(phi, [4.5])
        got = r.step(phi, np.zeros(1), np.zeros(1, bool), np.ones(1, bool))
        np.testing.assert_allclose(got, [want], err_msg=f"{reading}/{goal_phi}")


def test_every_implemented_reading_is_a_reward_module_reading():
    from typing import get_args

    from learned.rewards import Reading

    assert set(READINGS) <= set(get_args(Reading))
    with pytest.raises(ParameterError):
        UAVReward(load_world("fig13"), "potential")  # type: ignore[arg-type]
