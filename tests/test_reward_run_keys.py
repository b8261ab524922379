"""The RS ``rs_nodes`` setting: passed to the multiplier, and absent from run keys at its default."""
from __future__ import annotations

from dataclasses import asdict

import numpy as np
import pytest

from evaluation.experiment import parse_experiment, run_key
from learned.rewards import RewardConfig, build_grid_reward
from learned.settings import without_added
from worldgen.errors import ParameterError
from worldgen.segmentation import SegmentationParams, segment
from worldgen.world import World

PIN = """
name = "pin"
worlds = ["fig13"]
[[agent]]
algo = "dqn"
label = "dqn-rs"
agents = 1
config = { reward = "cumulative", rs = "hard", episodes = 30 }
[[agent]]
algo = "dqn"
label = "dqn"
agents = 1
config = { episodes = 30 }
"""


def test_default_rs_nodes_leaves_stored_run_keys_unchanged() -> None:
    # Keys computed with the code before rs_nodes existed (main at 1c0764e).
    rs, plain = parse_experiment(PIN).entries
    assert run_key(rs, "fig13", "0123456789abcdef", 0) == "77f9c475f786f79a027e"
    assert run_key(plain, "fig13", "0123456789abcdef", 0) == "4aa73c52342ca2f93420"
    comp = parse_experiment(PIN.replace('rs = "hard",', 'rs = "hard", rs_nodes = "components",')).entries[0]
    assert run_key(comp, "fig13", "0123456789abcdef", 0) != "77f9c475f786f79a027e"


def test_rs_nodes_reaches_the_multiplier() -> None:
    occ = np.zeros((6, 6), bool)
    occ[:, 3] = True
    world = World(occ, (0, 0), (2, 5))
    for nodes in ("paper", "components"):
        rew = build_grid_reward(world, RewardConfig(rs="hard", rs_nodes=nodes))
        expected = segment(occ, SegmentationParams(6, 2, nodes), goal=(2, 5)).multiplier()
        np.testing.assert_array_equal(rew.multiplier, expected)
        assert rew.segmentation.params.nodes == nodes


def test_rs_nodes_validation() -> None:
    with pytest.raises(ParameterError):
        RewardConfig(rs="hard", rs_nodes="pieces")
    with pytest.raises(ParameterError):
        RewardConfig(rs_nodes="components")
    with pytest.raises(ParameterError):
        RewardConfig(rs="soft", rs_reading="entry", rs_nodes="components")
    assert "rs_nodes" not in without_added(asdict(RewardConfig()))
    assert without_added(asdict(RewardConfig(rs="hard", rs_nodes="components")))["rs_nodes"] == "components"
