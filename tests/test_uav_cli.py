"""``trapbench worlds sense``: 40 observations as JSON, a PNG, and one-line errors with exit 2."""
from __future__ import annotations

import json

import pytest

from evaluation.cli.main import main


def test_sense_env1_json_prints_40_observations(capsys):
    assert main(["worlds", "sense", "env1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["observation"]) == 40 and len(out["readings_m"]) == 36
    assert out["position_m"] == [2.5, 12.5]                      # env1's start (12, 2), 1 m cells
    assert out["readings_m"][18] == pytest.approx(2.5)           # west: the map edge 2.5 m away
    assert all(0.0 <= v <= 1.0 for v in out["observation"])
    assert "south" in out["frame"]


def test_sense_at_a_position_draws_a_png(tmp_path, capsys):
    png = tmp_path / "rays.png"
    assert main(["worlds", "sense", "fig13", "--at", "10,10.5", "-o", str(png)]) == 0
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("argv", [["nope"], ["env1", "--at", "3"], ["env1", "--at", "99,1"],
                                  ["env1", "--sensor-range", "0"], ["env1", "-o", "x.txt"]])
def test_bad_input_is_one_line_and_exit_2(argv, capsys):
    assert main(["worlds", "sense", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "Traceback" not in err
