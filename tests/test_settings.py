"""Named learned-agent settings and run-key stability (settings added later keep old keys valid)."""
from __future__ import annotations

from dataclasses import replace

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

#: Keys of runs stored under ``settings = "competent"`` before it gained ``inputs = rowcol`` (computed
#: by the code of 4dc8c93): the same entries written ``competent-v1`` must keep them.
V1_KEYS = [
    ({"reward": "traditional"}, 25, "c307085e6680a3bbefdb"),
    ({"reward": "cumulative", "rs": "hard", "converge_on": "training"}, None, "427601dc33cc123b3954"),
]


def _key(algo, params, batch):
    e = Entry("agent", algo, "L", params, (0, 1), Budget(), ("fig13",), batch=batch)
    return run_key(e, "fig13", "abc123", 7)


@pytest.mark.parametrize("algo,params,batch,key", OLD_KEYS)
def test_stored_run_keys_unchanged(algo, params, batch, key):
    assert _key(algo, params, batch) == key


@pytest.mark.parametrize("params,batch,key", V1_KEYS)
def test_renamed_setting_keeps_its_stored_keys(params, batch, key):
    assert _key("ddqn", {"settings": "competent-v1", **params}, batch) == key
    assert _key("ddqn", {"settings": "competent", **params}, batch) != key     # the new setting: new runs


def test_new_values_change_the_key():
    algo, params, batch, key = OLD_KEYS[2]
    assert _key(algo, {**params, "goal_phi": "map"}, batch) != key


def test_competent_settings_resolve_for_every_backend():
    from evaluation.learned_backends import DQNBackend, QLearningBackend

    agent, rew = DQNBackend("ddqn").split({"settings": "competent"})
    assert (agent.crash, agent.step_cap, agent.episodes, agent.eps_step, agent.head, agent.update_every,
            agent.eval_every, agent.keep, agent.converge_on, agent.inputs) == (
        "refuse", "HW", 600, 0.002, "action-out", 4, 10, "best", "greedy", "rowcol")
    v1, _ = DQNBackend("ddqn").split({"settings": "competent-v1"})
    assert v1 == replace(agent, inputs="position")
    assert (rew.model, rew.reading, rew.goal_phi) == ("cumulative", "potential", "map")
    agent, rew = DQNBackend("dqn").split({"settings": "competent", "reward": "traditional"})
    assert (rew.model, rew.reading, rew.goal_phi) == ("traditional", "literal", "zero")   # the positive control
    assert agent.crash == "refuse"
    agent, rew = QLearningBackend("qlearning").split({"settings": "competent", "episodes": 100})
    assert agent.episodes == 100 and agent.step_cap == "HW" and not hasattr(agent, "head")
    agent, rew = DQNBackend("dqn").split({"settings": "competent", "reading": "literal"})
    assert rew.reading == "literal" and rew.goal_phi == "zero"
    paper_agent, paper_rew = DQNBackend("dqn").split({"settings": "paper"})
    default_agent, default_rew = DQNBackend("dqn").split({})
    assert paper_agent == default_agent and paper_rew == default_rew


def test_unknown_settings_name_is_a_parameter_error():
    from evaluation.learned_backends import DQNBackend
    from worldgen.errors import ParameterError

    with pytest.raises(ParameterError, match="competent"):
        DQNBackend("dqn").split({"settings": "fast"})


def test_settings_key_in_toml():
    from evaluation.experiment import parse_experiment
    from worldgen.errors import FileFormatError

    text = ('name = "x"\nworlds = ["fig13"]\n[[agent]]\nalgo = "ddqn"\nsettings = "competent"\n'
            'config = { episodes = 50 }\n')
    e = parse_experiment(text).entries[0]
    assert e.params == {"settings": "competent", "episodes": 50}
    with pytest.raises(FileFormatError):
        parse_experiment(text.replace("episodes = 50", 'settings = "paper"'))


def test_cli_options_over_settings():
    import argparse

    from evaluation.cli import train

    p = argparse.ArgumentParser()
    train.register(p.add_subparsers())
    args = p.parse_args(["train", "fig13", "--agent", "ddqn", "--settings", "competent", "--episodes", "50",
                         "--step-cap", "90", "--gamma", "0.9", "--eps-end", "0.05"])
    agent, rew = train._configs(args)
    assert (agent.episodes, agent.step_cap, agent.gamma, rew.gamma, agent.eps_min, agent.keep) == \
        (50, 90, 0.9, 0.9, 0.05, "best")
    args = p.parse_args(["train", "fig13", "--reading", "increment"])
    agent, rew = train._configs(args)
    assert rew.goal_phi == "map" and agent.eval_every == 0


def test_backend_runs_carry_the_greedy_curve_and_the_rules():
    import numpy as np

    from evaluation.learned_backends import QLearningBackend
    from worldgen.world import World

    w = World(np.zeros((5, 5), bool), (0, 0), (4, 4), name="open5")
    runs = QLearningBackend("qlearning").train(w, {"settings": "competent", "episodes": 20}, (0, 1), Budget())
    for r in runs:
        g = r.curve["greedy"]
        assert g.shape == (20,) and np.isnan(g[[0, 5, 18]]).all() and set(g[[9, 19]]) <= {0.0, 1.0}
        assert r.result.params["keep"] == "best" and r.result.params["converge_on"] == "greedy"
    plain = QLearningBackend("qlearning").train(w, {"episodes": 3}, (0,), Budget())[0]
    assert "greedy" not in plain.curve and plain.result.params["keep"] == "final"
