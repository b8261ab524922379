"""``trapbench worlds segment`` and ``worlds reward``: JSON schema, pictures, parameter errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from evaluation.cli.main import main
from worldgen.registry import register_world
from worldgen.world import World


def _wall_world() -> World:
    occ = np.zeros((11, 11), bool)
    occ[0:8, 5] = True
    return World(occ, (0, 0), (0, 10), name="test-wall", metadata={"segmentation": {"region": 4, "parts": 1}})


register_world("test-analysis-wall", _wall_world, "11x11 with a wall (tests)")


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_segment_json_schema(capsys):
    code, out, _ = _run(capsys, "worlds", "segment", "test-analysis-wall", "--json")
    assert code == 0
    d = json.loads(out)
    assert set(d) >= {"regions", "connectivity", "multiplier", "route"}
    # metadata["segmentation"] supplies N = 4, λ = 1: stride 3 on 11 cells -> 4 x 4 regions.
    assert len(d["regions"]) == 16 and len(d["connectivity"]) == 16
    reg = d["regions"][0]
    assert reg["id"] == 0 and reg["rows"] == [0, 4] and reg["cols"] == [0, 4] and reg["config"] == "A"
    assert [b["index"] for b in reg["borders"]] == [0, 1, 2, 3]
    assert reg["borders"][0]["cells"] == [[0, 0], [0, 1], [0, 2]]
    assert np.array(d["connectivity"][0]).shape == (4, 4)
    m = np.array(d["multiplier"])
    assert m.shape == (11, 11) and (m[np.array(_wall_world().occ)] == 0).all()
    assert isinstance(d["route"], list) and all(isinstance(n, int) for n in d["route"])


def test_segment_explicit_params_override_metadata(capsys):
    code, out, _ = _run(capsys, "worlds", "segment", "test-analysis-wall", "--region", "6", "--parts", "2", "--json")
    d = json.loads(out)
    assert len(d["regions"]) == 4 and len(d["regions"][0]["borders"]) == 8


def test_segment_picture_and_summary(tmp_path, capsys):
    png = tmp_path / "seg.png"
    code, out, _ = _run(capsys, "worlds", "segment", "test-analysis-wall", "-o", str(png))
    assert code == 0 and png.stat().st_size > 1000
    assert "16 regions" in out and "route" in out


def test_reward_json_and_heat_map(tmp_path, capsys):
    png = tmp_path / "heat.png"
    code, out, _ = _run(capsys, "worlds", "reward", "test-analysis-wall", "--model", "cumulative", "--rs", "soft",
                        "--C", "0.4", "--l", "2", "--omega", "0.3", "--rho", "0.6", "-o", str(png), "--json")
    assert code == 0 and png.stat().st_size > 1000
    d = json.loads(out)
    r = np.array(d["reward"], dtype=float)
    assert r.shape == (11, 11)
    assert r[0, 10] == 1.0 and r[0, 5] == -1.0
    code, out, _ = _run(capsys, "worlds", "reward", "test-analysis-wall", "--model", "traditional", "--json")
    r = np.array(json.loads(out)["reward"], dtype=float)
    assert r[0, 10] == 1.0 and r[0, 0] == 0.0


@pytest.mark.parametrize("argv", [
    ["worlds", "segment", "test-analysis-wall", "--region", "2"],
    ["worlds", "segment", "test-analysis-wall", "--parts", "0"],
    ["worlds", "segment", "test-analysis-wall", "--region", "6", "--parts", "6"],
    ["worlds", "reward", "test-analysis-wall", "--model", "cumulative", "--omega", "1"],
    ["worlds", "reward", "test-analysis-wall", "--model", "cumulative", "--rho", "0"],
    ["worlds", "reward", "test-analysis-wall", "--model", "cumulative", "--C", "0.75"],
    ["worlds", "reward", "test-analysis-wall", "--model", "cumulative", "--l", "-1"],
    ["worlds", "reward", "test-analysis-wall", "--model", "traditional", "--rs", "hard"],
    ["worlds", "segment", "no-such-world"],
])
def test_bad_parameters_one_line_exit_2(argv, capsys):
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert err.strip().count("\n") == 0 and err.startswith("error:")


def test_fig13_segment(tmp_path, capsys):
    pytest.importorskip("worldgen.generators")
    png = tmp_path / "seg.png"
    code, out, _ = _run(capsys, "worlds", "segment", "fig13", "--region", "6", "--parts", "2", "-o", str(png), "--json")
    assert code == 0 and png.exists()
    d = json.loads(out)
    assert len(d["regions"]) == 16 and d["route"]
    m = np.array(d["multiplier"])
    # The bottom of the U-shaped pocket (rows 11-14, cols 5-9) faces the closed base toward the goal.
    assert (m[11:15, 6:10] == 0).all()
    # Above the mouth the way is open.
    assert (m[0:3, 5:14] == 1).all()
