"""Exploring starts of the continuous world (``start = "random"``): where they put an agent, that an
agent's start state equals a fresh env placed there by hand, determinism, and that fixed starts
and evaluation rollouts start at the world's start."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from learned.batched_uav import BatchedUAVEnv
from learned.rewards import RewardConfig
from learned.uavenv import UAVConfig, UAVCore, UAVNavEnv
from worldgen.continuous import ContinuousWorld
from worldgen.errors import ParameterError
from worldgen.registry import load_world

RS_OBS = UAVConfig(start="random", map="observed", reward=RewardConfig(reading="potential", rs="hard", goal_phi="map"),
                   step_cap=6)


def _drive(env: BatchedUAVEnv, steps: int, seed: int = 3) -> list[np.ndarray]:
    """Random actions for ``steps`` steps (own generator); the positions right after every reset."""
    rng = np.random.default_rng(seed)
    starts = [env.core.pos.copy()]
    for _ in range(steps):
        acts = np.column_stack([rng.random(env.agents) * env.v_max, (2 * rng.random(env.agents) - 1) * np.pi])
        st = env.step(acts)
        if st.done.any():
            starts.append(env.core.pos[st.done].copy())
    return starts


@pytest.mark.parametrize("name", ["env1", "london"])
def test_random_starts_are_clear_free_cell_centres_outside_the_goal(name):
    env = BatchedUAVEnv(name, 6, replace(RS_OBS, map="known"), seeds=range(6))
    env.reset()
    world, core = env.world, env.core
    cw = ContinuousWorld.from_world(world, radius_cells=core.config.radius)
    pts = np.concatenate(_drive(env, 25))
    assert len(pts) > 6
    s = world.cell_size
    cells = np.floor(pts / s).astype(int)[:, ::-1]
    np.testing.assert_allclose(pts, (cells[:, ::-1] + 0.5) * s)               # cell centres
    assert not world.occ[cells[:, 0], cells[:, 1]].any()                       # free cells
    assert (np.hypot(*(pts - core.goal_xy).T) > core.goal_radius).all()        # outside the goal radius
    assert (cw.clearance_exact(pts) >= cw.radius).all()                        # the disc fits there
    assert len(np.unique(cells, axis=0)) > len(pts) // 2                       # spread over the map


def test_candidate_cells_exclude_the_goal_and_blocked_cells_by_hand():
    core = UAVCore(load_world("fig13"), 1, replace(RS_OBS, map="known"))
    world = core.world
    got = {tuple(c) for c in core.start_cells}
    free = {tuple(c) for c in np.argwhere(~world.occ)}
    assert got == free - {tuple(world.goal)}       # cell world: a free cell's centre always clears the disc
    assert tuple(world.start) in got


def test_same_seed_same_starts_and_independent_of_batch_mates():
    a = BatchedUAVEnv("env1", 3, RS_OBS, seeds=[4, 9, 4])
    assert np.array_equal(a.core.pos[0], a.core.pos[2]) and not np.array_equal(a.core.pos[0], a.core.pos[1])
    first = a.core.pos.copy()
    a.step(np.zeros((3, 2)))
    a.reset()
    np.testing.assert_array_equal(a.core.pos, first)                           # reset rewinds to episode 0
    b = BatchedUAVEnv("env1", 1, RS_OBS, seeds=[9])
    # agent 9's n-th reset is the n-th draw of its own stream, whatever its batch-mates do
    for _ in range(3):
        a.core.reset(np.array([False, True, False]))
        b.core.reset(np.ones(1, dtype=bool))
        np.testing.assert_array_equal(a.core.pos[1], b.core.pos[0])


@pytest.mark.parametrize("name, cfg", [
    ("env1", RS_OBS),
    ("fig13", replace(RS_OBS, map="known", reward=RewardConfig(reading="potential", rs="soft"))),
    ("london", replace(RS_OBS, reward=RewardConfig(reading="literal", rs="soft"))),
])
def test_random_reset_equals_a_fresh_env_started_there(name, cfg):
    """Plain reference: the world with its start moved to the drawn cell, fixed starts."""
    env = BatchedUAVEnv(name, 4, cfg, seeds=range(20, 24))
    obs = env.reset()
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(12):
        core = env.core
        for k in range(env.agents):
            if core.t[k] != 0:
                continue
            cell = tuple(int(v) for v in np.floor(core.pos[k] / env.world.cell_size)[::-1])
            ref = UAVCore(replace(env.world, start=cell), 1, replace(cfg, start="fixed"))
            np.testing.assert_array_equal(obs[k], ref.observations()[0])
            np.testing.assert_array_equal(core.readings[k], ref.readings[0])
            assert core.phi[k] == ref.phi[0] and core.speed[k] == 0.0
            if cfg.map == "observed":
                for a in ("occ", "multiplier", "table", "tile_m"):
                    np.testing.assert_array_equal(getattr(core.observed, a)[k], getattr(ref.observed, a)[0])
            checked += 1
        acts = np.column_stack([rng.random(env.agents) * env.v_max, (2 * rng.random(env.agents) - 1) * np.pi])
        obs = env.step(acts).obs
    assert checked > env.agents


def test_first_step_after_a_random_reset_equals_the_reference_step():
    env = BatchedUAVEnv("env1", 1, RS_OBS, seeds=[7])
    env.reset()
    cell = tuple(int(v) for v in np.floor(env.core.pos[0] / env.world.cell_size)[::-1])
    ref = UAVNavEnv(replace(env.world, start=cell), config=replace(RS_OBS, start="fixed"))
    ref.reset()
    rng = np.random.default_rng(1)
    for _ in range(4):
        a = np.array([rng.random() * env.v_max, (2 * rng.random() - 1) * np.pi])
        st = env.step(a[None])
        o, r, term, trunc, _ = ref.step(a)
        np.testing.assert_array_equal(st.next_obs[0], o)
        assert st.reward[0] == r and st.terminated[0] == term and st.truncated[0] == trunc
        if term or trunc:
            break


def test_fixed_start_is_the_world_start_and_the_default():
    assert UAVConfig().start == "fixed"
    env = BatchedUAVEnv("env1", 3, replace(RS_OBS, start="fixed"), seeds=[1, 2, 3])
    starts = np.concatenate(_drive(env, 20))
    assert (starts == env.core.start_xy).all()


def test_single_env_random_starts_follow_its_reset_seed():
    a, b = UAVNavEnv("env1", config=RS_OBS), UAVNavEnv("env1", config=RS_OBS)
    pa = [a.reset(seed=5)[1]["position"]] + [a.reset()[1]["position"] for _ in range(3)]
    pb = [b.reset(seed=5)[1]["position"]] + [b.reset()[1]["position"] for _ in range(3)]
    np.testing.assert_array_equal(pa, pb)
    assert len({tuple(p) for p in pa}) > 1
    np.testing.assert_array_equal(BatchedUAVEnv("env1", 1, RS_OBS, seeds=[5]).reset()[0], a.reset(seed=5)[0])


def test_planner_rollout_starts_at_the_world_start_under_random_training_starts():
    from learned.uav_planner import ContinuousAgentPlanner

    world = load_world("env1")
    res = ContinuousAgentPlanner(lambda obs: np.array([0.0, 0.0]), "hover", RS_OBS).plan(world)
    np.testing.assert_allclose(res.trajectory[0], world.cell_to_xy(world.start))


def test_bad_start_is_a_parameter_error():
    with pytest.raises(ParameterError, match="start"):
        UAVConfig(start="anywhere")
