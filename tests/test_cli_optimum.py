"""``trapbench worlds optimum``: the optimum's outcome and the reach probability, text and JSON, errors."""
from __future__ import annotations

import json

import pytest

from evaluation.cli.main import main


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_fig13_potential_json(capsys):
    code, out, _ = _run(capsys, "worlds", "optimum", "fig13", "--model", "cumulative", "--reading", "potential",
                        "--json")
    assert code == 0
    d = json.loads(out)
    opt, reach = d["optimum"], d["reach"]
    assert opt["outcome"] == "reached" and opt["moves"] == 32 and opt["astar_cells"] == pytest.approx(32.41, abs=0.01)
    assert len(opt["path"]) == 33 and opt["path"][0] == [1, 9] and opt["path"][-1] == [18, 9]
    assert reach["probability"] == pytest.approx(1.1e-13, rel=0.05) and reach["step_cap"] == 80
    assert d["reward"]["reading"] == "potential" and d["reward"]["goal_phi"] == "zero"


def test_settings_reach_the_solver(capsys):
    code, out, _ = _run(capsys, "worlds", "optimum", "fig13", "--model", "cumulative", "--reading", "increment",
                        "--crash", "refuse", "--step-cap", "HW", "--start", "random", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["optimum"]["outcome"] == "trapped" and d["optimum"]["crash"] == "refuse"
    assert d["reach"]["step_cap"] == 400 and d["reach"]["start"] == "random"
    assert d["reward"]["goal_phi"] == "map"


def test_text_output(capsys):
    code, out, _ = _run(capsys, "worlds", "optimum", "env1", "--model", "cumulative", "--reading", "literal",
                        "--rs", "hard")
    assert code == 0
    assert "optimum: trapped" in out and "A* 33.9 cells" in out and "probability 7.9" in out


@pytest.mark.parametrize("argv", [
    ["--model", "traditional", "--step-cap", "0"],
    ["--model", "traditional", "--step-cap", "many"],
    ["--model", "traditional", "--reading", "potential"],
    ["--model", "cumulative", "--gamma", "1.5"],
    ["--model", "cumulative", "--goal-phi", "map"],
])
def test_bad_options_are_one_line_exit_2(capsys, argv):
    code = None
    try:
        code = main(["worlds", "optimum", "fig13", *argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and err.strip()
