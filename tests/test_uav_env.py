"""The continuous world's gymnasium env: check_env, eq. (6), outcomes, flags, rewards, bad input."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from learned.rewards import RewardConfig
from learned.uavenv import ENV_ID, UAVCore, UAVNavEnv
from worldgen.errors import ParameterError
from worldgen.world import World

EAST, WEST, SOUTH, NORTH = 0.0, np.pi, np.pi / 2, -np.pi / 2


def corridor(cell_size: float = 1.0) -> World:
    """5×5 open world, start (2, 0), goal (2, 4): the goal is 4 cells east of the start."""
    return World(np.zeros((5, 5), dtype=bool), start=(2, 0), goal=(2, 4), name="corridor", cell_size=cell_size)


@pytest.mark.parametrize("name", ["fig13", "env1", "london"])
def test_check_env_passes_on_the_registered_env(name):
    env = gym.make(ENV_ID, world=name, render_mode="rgb_array")
    check_env(env.unwrapped)
    frame = env.unwrapped.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


def test_observation_layout_at_the_start():
    env = UAVNavEnv(corridor(2.0), reward=RewardConfig(model="traditional"))
    obs, info = env.reset()
    assert obs.shape == (40,) and obs.dtype == np.float32
    # start centre (0.5, 2.5) cells; sensor range 6 cells. Ray 0 east: the frame at 4.5 cells;
    # ray 9 (90°, +y = south): 2.5; ray 18 west: 0.5; ray 27 north: 2.5.
    np.testing.assert_allclose(obs[[0, 9, 18, 27]], np.array([4.5, 2.5, 0.5, 2.5]) / 6, rtol=1e-6)
    np.testing.assert_allclose(obs[36:], [0.0, 0.5 / 5, 2.5 / 5, 1.0], rtol=1e-6)
    np.testing.assert_allclose(info["position"], [1.0, 5.0])


def test_kinematics_eq6_and_reaching_the_goal_disc():
    env = UAVNavEnv(corridor(2.0), reward=RewardConfig(model="traditional"))
    env.reset()
    v = env.core.v_max
    assert v == 2.0   # one cell (2 m) per Δt = 1 s
    obs, r, term, trunc, info = env.step([v / 2, SOUTH])
    np.testing.assert_allclose(info["position"], [1.0, 5.0 + 1.0], atol=1e-12)
    assert obs[36] == pytest.approx(0.5) and r == 0.0 and not term
    env.reset()
    for k in range(3):
        _, r, term, _, info = env.step([v, EAST])
        assert not term and r == 0.0
    np.testing.assert_allclose(info["position"], [7.0, 5.0])
    # the goal centre is at x = 9 m; its disc (radius 1 m) is entered at x = 8 m, half-way through the step
    _, r, term, trunc, info = env.step([v, EAST])
    assert term and not trunc and info["reached"] and r == 1.0
    np.testing.assert_allclose(info["position"], [8.0, 5.0], atol=1e-12)


def test_leaving_the_map_is_a_crash_that_ends_or_is_refused():
    env = UAVNavEnv(corridor(), reward=RewardConfig(model="traditional"))
    env.reset()
    _, r, term, trunc, info = env.step([1.0, WEST])
    assert info["crashed"] and term and not trunc and r == -1.0
    env = UAVNavEnv(corridor(), reward=RewardConfig(model="traditional"), crash="refuse")
    env.reset()
    obs, r, term, trunc, info = env.step([1.0, WEST])
    assert info["crashed"] and not term and r == -1.0
    np.testing.assert_allclose(info["position"], [0.5, 2.5])
    assert obs[36] == 0.0


def test_touching_an_obstacle_along_the_motion_is_a_crash():
    occ = np.zeros((5, 5), dtype=bool)
    occ[1, 2] = True
    w = World(occ, start=(2, 1), goal=(2, 4), name="wall")
    env = UAVNavEnv(w, reward=RewardConfig(model="traditional"))
    env.reset()
    # from (1.5, 2.5) north-east by 1 cell: the disc (radius 0.25) passes within 0.1 of the cell's corner (2, 2)
    _, _, term, _, info = env.step([1.0, -np.pi / 4])
    assert info["crashed"] and term
    env.reset()
    _, _, term, _, info = env.step([1.0, EAST])   # along row 2: clearance 0.5 from the obstacle
    assert not info["crashed"] and not term


def test_step_cap_truncates_without_terminating():
    env = UAVNavEnv(corridor(), reward=RewardConfig(model="traditional"), step_cap=3)
    env.reset()
    flags = [env.step([0.0, 0.0])[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    assert UAVCore(corridor()).step_cap == 2 * (5 + 5)


@pytest.mark.parametrize("reading, gamma, goal_phi", [("potential", 1.0, "zero"), ("potential", 1.0, "map"),
                                                     ("increment", 0.95, "map"), ("increment", 0.95, "zero")])
def test_shaped_readings_telescope_to_the_traditional_return(reading, gamma, goal_phi):
    """Undiscounted, a reaching episode earns R_reach + Φ(goal) − Φ(s_0) (the increment reading
    never discounts, whatever the learner's γ); Φ(goal) of the corridor's goal (2, 4) at the east
    edge: its 3×3 square has 3 cells outside the map, so C·9/(1·(1 + 3)) = 1.125."""
    w = corridor()
    cfg = RewardConfig(model="cumulative", reading=reading, gamma=gamma, goal_phi=goal_phi)
    env = UAVNavEnv(w, reward=cfg)
    env.reset()
    phi0 = env.core.phi[0]
    total = 0.0
    rng = np.random.default_rng(0)
    for _ in range(3):
        total += env.step([0.5, rng.uniform(-0.3, 0.3)])[1]
    total += env.step([0.0, 0.0])[1]
    while True:
        _, r, term, trunc, info = env.step([1.0, np.arctan2(2.5 - info_y(env), 4.5 - env.core.pos[0, 0])])
        total += r
        if term or trunc:
            break
    assert info["reached"]
    phi_goal = 0.5 * 9 / 4 if goal_phi == "map" else 0.0
    assert total == pytest.approx(cfg.r_reach + phi_goal - phi0)


def info_y(env: UAVNavEnv) -> float:
    return float(env.core.pos[0, 1])


def test_cumulative_literal_reward_is_the_value_of_the_new_position():
    w = corridor()
    cfg = RewardConfig(model="cumulative", reading="literal")
    env = UAVNavEnv(w, reward=cfg)
    env.reset()
    _, r, *_ = env.step([0.7, 0.2])
    from learned.rewards import cumulative_at

    assert r == pytest.approx(float(cumulative_at(w, env.core.pos, cfg)[0]))


@pytest.mark.parametrize("settings, word", [
    ({"v_max": 0}, "v_max"), ({"v_max": -1}, "v_max"), ({"dt": 0}, "Δt"), ({"dt": -0.5}, "Δt"),
    ({"sensor_range": 0}, "sensor range"), ({"sensor_range": -3}, "sensor range"),
    ({"goal_radius": 4.5}, "covers the start"), ({"map": "seen"}, "map mode"), ({"crash": "bounce"}, "crash mode"),
    ({"step_cap": 0}, "step cap"), ({"radius": 0}, "radius"),
])
def test_bad_settings_raise_parameter_error(settings, word):
    with pytest.raises(ParameterError, match=word):
        UAVNavEnv(corridor(), **settings)


def test_unknown_world_is_a_parameter_error():
    with pytest.raises(ParameterError):
        UAVNavEnv("no-such-world")


def test_unimplemented_reading_is_refused_with_one_line():
    with pytest.raises(ParameterError, match="not implemented|entry"):
        UAVNavEnv(corridor(), reward=RewardConfig(rs="hard", rs_reading="entry"))
