"""``trapbench plan``: JSON output, PNG drawing, and exit code 2 (one line, no traceback) on bad input."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from evaluation.cli.main import main


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("planner", ["astar", "rrtconnect", "apf", "apf-rs"])
def test_json_has_the_promised_keys(capsys: pytest.CaptureFixture[str], planner: str) -> None:
    budget = "30" if planner.startswith("apf") else "0.5"   # APF(-RS) is deterministic: a time cap only makes it flaky
    code, out, _ = run(capsys, "plan", "fig13", "--planner", planner, "--budget", budget, "--seed", "3", "--json")
    assert code == 0
    d = json.loads(out)
    assert {"outcome", "length_m", "time_s", "stats", "trajectory", "world"} <= set(d)
    assert d["world"] == {"name": "fig13", "shape": [20, 20], "cell_size_m": d["world"]["cell_size_m"],
                          "start": d["world"]["start"], "goal": d["world"]["goal"]}
    assert len(d["world"]["start"]) == 2 and len(d["world"]["goal"]) == 2
    assert all(len(p) == 2 for p in d["trajectory"])
    assert d["outcome"] in ("reached", "trapped", "crashed", "failed")
    if planner == "apf":
        assert d["outcome"] == "trapped"
    else:
        assert d["outcome"] == "reached"


def test_params_and_png(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "sub" / "rrt.png"
    code, out, _ = run(capsys, "plan", "env1", "--planner", "rrtconnect", "--param", "range=5",
                       "--param", "checker=fcl", "--budget", "1.0", "-o", str(png))
    assert code == 0 and "rrtconnect" in out and "reached" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_step_budget_and_planner_listing(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "plan", "fig13", "--planner", "apf", "--steps", "5", "--json")
    d = json.loads(out)
    assert code == 0 and d["outcome"] == "trapped" and d["stats"]["trap"] == "step_cap"
    code, out, _ = run(capsys, "plan", "--planners")
    assert code == 0 and "rrtconnect" in out and "apf-rs" in out


@pytest.mark.parametrize("argv,needle", [
    (["plan", "fig13", "--planner", "warp"], "unknown planner"),
    (["plan", "fig13", "--planner", "rrt", "--param", "range=far"], "expected a number"),
    (["plan", "fig13", "--planner", "rrt", "--param", "range"], "KEY=VALUE"),
    (["plan", "fig13", "--planner", "rrt", "--param", "nope=1"], "unknown parameter"),
    (["plan", "fig13", "--planner", "rrt", "--budget", "-1"], "--budget"),
    (["plan", "fig13", "--planner", "rrt", "--seed", "x"], "--seed"),
    (["plan", "atlantis", "--planner", "rrt"], "unknown world"),
    (["plan", "fig13", "--planner", "rrt", "-o", "out.jpg"], "PNG"),
    (["plan", "fig13"], "--planner"),
])
def test_bad_input_exits_2_with_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_console_script_prints_no_traceback_and_no_binding_noise() -> None:
    p = subprocess.run([sys.executable, "-m", "evaluation.cli.main", "plan", "fig13", "--planner", "bitstar",
                        "--budget", "0.2", "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["outcome"] == "reached"
    assert p.stderr.strip() == ""
    p = subprocess.run([sys.executable, "-m", "evaluation.cli.main", "plan", "fig13", "--planner", "nope"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
