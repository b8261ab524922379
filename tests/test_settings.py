"""Named learned-agent settings and run-key stability (settings added later keep old keys valid)."""
from __future__ import annotations

import pytest

from evaluation.experiment import Entry, run_key
from worldgen.planning import Budget

#: Run keys computed by the code before any setting of issue 13 existed (same entries, world hash
#: "abc123", seed 7): adding settings at their old values must not change them.
OLD_KEYS = [
    ("dqn", {"reward": "cumulative", "rs": "hard", "episodes": 300}, None, "eaa71c0c01d386f53d04"),
    ("ddqn", {"reward": "traditional"}, None, "e841d5fd1bdd562d4458"),
    ("dqn", {"reward": "cumulative", "reading": "potential", "rs": "soft", "crash": "refuse", "step_cap": 50}, 25,
     "c6ffbe09793ffba3d48a"),
    ("qlearning", {"reward": "cumulative", "reading": "potential", "rs": "hard", "episodes": 100}, None,
     "e294df5500ef53755964"),
    ("qlearning", {"reward": "traditional", "gamma": 0.9}, None, "a590044c143191e21ce7"),
]


def _key(algo, params, batch):
    e = Entry("agent", algo, "L", params, (0, 1), Budget(), ("fig13",), batch=batch)
    return run_key(e, "fig13", "abc123", 7)


@pytest.mark.parametrize("algo,params,batch,key", OLD_KEYS)
def test_stored_run_keys_unchanged(algo, params, batch, key):
    assert _key(algo, params, batch) == key


def test_new_values_change_the_key():
    algo, params, batch, key = OLD_KEYS[2]
    assert _key(algo, {**params, "goal_phi": "map"}, batch) != key
