"""``trapbench train``: end to end on a small run, the JSON summary, the run directory, bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest

from evaluation.cli.main import main
from learned.agent_io import load_agents


def test_train_json_and_run_dir(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["train", "fig13", "--agent", "ddqn", "--reward", "cumulative", "--rs", "hard", "--agents", "3",
                 "--episodes", "3", "--seed", "4", "--step-cap", "20", "-o", str(out), "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    for key in ("agents", "reached", "trapped", "crashed", "median_episodes_to_converge", "agent_steps_per_s"):
        assert key in s
    assert s["agents"] == 3 and s["reached"] + s["trapped"] + s["crashed"] == 3
    assert s["config"]["algo"] == "ddqn" and s["reward"]["rs"] == "hard"
    bundle = load_agents(out / "agents.pt")
    assert bundle.agents == 3 and bundle.world_name == "fig13"
    curves = np.load(out / "curves.npz")
    assert curves["success"].shape == (3, 3)
    assert json.loads((out / "summary.json").read_text())["seeds"] == s["seeds"]


def test_train_competent_settings_writes_the_greedy_curve(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["train", "fig13", "--agent", "qlearning", "--settings", "competent", "--agents", "2",
                 "--episodes", "6", "--eval-every", "3", "--start", "random", "-o", str(out), "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    assert s["config"]["step_cap"] == 400 and s["config"]["crash"] == "refuse" and s["keep"] == "best"
    assert s["reward"]["reading"] == "potential" and s["reward"]["goal_phi"] == "map"
    curves = np.load(out / "curves.npz")
    assert curves["greedy"].shape == (2, 6) and np.isnan(curves["greedy"][:, [0, 1, 3, 4]]).all()


def test_train_human_summary(capsys):
    assert main(["train", "fig13", "--agents", "2", "--episodes", "2", "--step-cap", "10", "--head", "action-out"]) == 0
    text = capsys.readouterr().out
    assert "trapped" in text and "episodes to converge" in text


@pytest.mark.parametrize("argv", [
    ["train", "fig13", "--agents", "0"],
    ["train", "no-such-world"],
    ["train", "fig13", "--agent", "sb3-dqn", "--head", "action-in"],
    ["train", "fig13", "--episodes", "0"],
    ["train", "fig13", "--rs", "soft", "--omega", "1.5"],
    ["train", "fig13", "--agent", "a3c"],
    ["train", "fig13", "--rs-reading", "entry"],            # the entry reading needs --rs hard/soft
    ["train", "fig13", "--rs", "hard", "--rs-reading", "exit"],
    ["train", "fig13", "--step-cap", "long"],
    ["train", "fig13", "--keep", "best"],                     # needs --eval-every
    ["train", "fig13", "--agent", "qlearning", "--update-every", "4"],
    ["train", "fig13", "--reading", "literal", "--goal-phi", "map"],
    ["train", "fig13", "--reward", "traditional", "--reading", "potential"],
    ["train", "fig13", "--settings", "fast"],
    ["train", "fig13", "--start", "anywhere"],
])
def test_bad_input_exits_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err
