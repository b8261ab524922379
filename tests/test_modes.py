"""The shared mode checks (learned/modes.py): every entry point that takes a crash or start mode
(or the continuous env's map and input modes) refuses a bad value with the same message."""
from __future__ import annotations

import pytest

from learned.ddpg.config import DDPGConfig
from learned.dqn.config import DQNConfig
from learned.frsvg.config import FRSVGConfig
from learned.gridenv import GridNavEnv, input_table
from learned.modes import CRASH_MODES, START_MODES, check_choice, check_crash, check_start, check_uav_modes
from learned.optimum import solve
from learned.reach import reach_probability
from learned.tabular import QLearningConfig
from learned.uavenv import UAVConfig
from worldgen.errors import ParameterError
from worldgen.registry import load_world

CRASH_MSG = "crash mode must be 'end' or 'refuse', got 'explode'"
START_MSG = "start mode must be 'fixed' or 'random' (exploring starts), got 'anywhere'"


def test_check_choice_names_the_setting_the_options_and_the_value() -> None:
    check_choice("loss", "huber", ("squared", "huber"))
    with pytest.raises(ParameterError, match=r"^loss must be 'squared' or 'huber', got 'l1'$"):
        check_choice("loss", "l1", ("squared", "huber"))
    with pytest.raises(ParameterError, match=r"^x must be 'a', 'b' or 'c', got 3$"):
        check_choice("x", 3, ("a", "b", "c"))
    # a non-string never matches, even one equal to an option under ==
    with pytest.raises(ParameterError, match="got None"):
        check_choice("x", None, ("a",))


@pytest.mark.parametrize("mode", CRASH_MODES)
def test_every_crash_mode_is_accepted(mode: str) -> None:
    check_crash(mode)


@pytest.mark.parametrize("mode", START_MODES)
def test_every_start_mode_is_accepted(mode: str) -> None:
    check_start(mode)


def test_uav_modes() -> None:
    check_uav_modes("refuse", "observed", "random", "rowcol")
    with pytest.raises(ParameterError, match=r"^map mode must be 'known' or 'observed', got 'seen'$"):
        check_uav_modes("end", "seen", "fixed", "position")
    with pytest.raises(ParameterError, match=r"^inputs must be 'position' or 'rowcol', got 'xy'$"):
        check_uav_modes("end", "known", "fixed", "xy")


def _grid_and_continuous_entry_points() -> list:
    world = load_world("fig13")
    return [
        ("grid env", lambda crash="end", start="fixed": GridNavEnv(world, crash=crash, start=start)),
        ("value iteration", lambda crash="end", start="fixed": solve(world, crash=crash)),
        ("reach probability", lambda crash="end", start="fixed": reach_probability(world, crash=crash, start=start)),
        ("DQN config", lambda crash="end", start="fixed": DQNConfig(crash=crash, start=start)),
        ("tabular config", lambda crash="end", start="fixed": QLearningConfig(crash=crash, start=start)),
        ("UAV config", lambda crash="end", start="fixed": UAVConfig(crash=crash, start=start)),
        ("DDPG config", lambda crash="end", start="fixed": DDPGConfig(crash=crash, start=start)),
        ("FRSVG config", lambda crash="end", start="fixed": FRSVGConfig(crash=crash, start=start)),
    ]


@pytest.mark.parametrize("name_make", _grid_and_continuous_entry_points(), ids=lambda nm: nm[0])
def test_every_entry_point_refuses_a_bad_crash_mode_alike(name_make) -> None:
    _, make = name_make
    with pytest.raises(ParameterError, match=f"^{CRASH_MSG}$"):
        make(crash="explode")


@pytest.mark.parametrize("name_make", [nm for nm in _grid_and_continuous_entry_points() if nm[0] != "value iteration"],
                         ids=lambda nm: nm[0])
def test_every_entry_point_refuses_a_bad_start_mode_alike(name_make) -> None:
    _, make = name_make
    with pytest.raises(ParameterError, match=rf"^{START_MSG.replace('(', '[(]').replace(')', '[)]')}$"):
        make(start="anywhere")


@pytest.mark.parametrize("make", [lambda v: DQNConfig(inputs=v), lambda v: input_table((4, 5), v),
                                  lambda v: UAVConfig(inputs=v)], ids=["DQN config", "grid input table", "UAV config"])
def test_every_entry_point_refuses_an_unknown_position_input_alike(make) -> None:
    """The grid and continuous agents share one set of position inputs and one error for a bad one."""
    with pytest.raises(ParameterError, match=r"^inputs must be 'position' or 'rowcol', got 'xy'$"):
        make("xy")
    assert make("rowcol") is not None
