"""``trapbench scen``: the London_0_256 scenarios, a tampered file, and bad input."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from evaluation.cli.main import main


@pytest.fixture(scope="module")
def london_256(movingai_dir: Path) -> tuple[Path, Path]:
    return movingai_dir / "London_0_256.map", movingai_dir / "London_0_256.map.scen"


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_london_256_all_match_json(london_256: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    m, s = london_256
    assert main(["scen", str(m), str(s), "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)  # exactly one JSON object on stdout
    for key in ("scenarios", "matched", "max_abs_error", "median_ms", "mismatches"):
        assert key in data
    assert data["scenarios"] == 1000 and data["matched"] == 1000
    assert data["mismatches"] == [] and data["unreachable"] == 0
    assert 0 <= data["max_abs_error"] <= 1e-6
    assert data["median_ms"] > 0


def _tampered(src: Path, dst: Path, lines_to_change: dict[int, float]) -> Path:
    """A copy of ``src`` with the optimal length on the given (1-based) lines replaced."""
    rows = src.read_text().split("\n")
    for lineno, value in lines_to_change.items():
        fields = rows[lineno - 1].split("\t")
        fields[8] = f"{value:.8f}"
        rows[lineno - 1] = "\t".join(fields)
    dst.write_text("\n".join(rows))
    return dst


def test_tampered_scen_fails(london_256: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m, s = london_256
    rows = s.read_text().split("\n")
    line = 500
    optimal = float(rows[line - 1].split("\t")[8])
    bad = _tampered(s, tmp_path / "London_0_256.map.scen", {line: optimal + 0.01, 800: 1.0e6})
    assert main(["scen", str(m), str(bad), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["scenarios"] == 1000 and data["matched"] == 998
    assert [mm["line"] for mm in data["mismatches"]] == [line, 800]
    assert data["mismatches"][0]["abs_error"] == pytest.approx(0.01, abs=1e-6)
    assert data["max_abs_error"] > 1e5


def test_printed_precision_tolerance(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 6 significant digits, as older files print: 14.1421 vs 10*sqrt(2) = 14.14213..., error 3.6e-5 < 0.5e-4
    (tmp_path / "open.map").write_text("type octile\nheight 12\nwidth 12\nmap\n" + "\n".join(["." * 12] * 12))
    (tmp_path / "open.map.scen").write_text("version 1\n0\topen.map\t12\t12\t0\t0\t10\t10\t14.1421\n"
                                            "0\topen.map\t12\t12\t0\t0\t10\t10\t14.1431\n")
    args = ["scen", str(tmp_path / "open.map"), str(tmp_path / "open.map.scen")]
    assert main([*args, "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["matched"] == 1 and data["mismatches"][0]["line"] == 3
    assert main([*args, "--planner", "astar"]) == 1
    out = capsys.readouterr().out
    assert "1 of 2 scenarios do not match" in out and "14.1431" in out
    (tmp_path / "ok.scen").write_text("version 1\n0\topen.map\t12\t12\t0\t0\t10\t10\t14.1421\n")
    assert main(["scen", str(tmp_path / "open.map"), str(tmp_path / "ok.scen")]) == 0
    assert "all 1 scenarios match" in capsys.readouterr().out


def test_map_name_mismatch_is_a_warning(london_256: tuple[Path, Path], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    m, s = london_256
    renamed = tmp_path / "renamed.map"
    renamed.write_bytes(m.read_bytes())
    assert main(["scen", str(renamed), str(s), "--json"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["matched"] == 1000
    assert "warning" in cap.err and "London_0_256.map" in cap.err


def test_missing_file(london_256: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m, s = london_256
    assert main(["scen", str(tmp_path / "nope.map"), str(s)]) == 2
    assert "nope.map" in _one_error_line(capsys.readouterr().err)
    assert main(["scen", str(m), str(tmp_path / "nope.scen"), "--json"]) == 2
    cap = capsys.readouterr()
    assert "nope.scen" in _one_error_line(cap.err) and cap.out == ""


def test_unknown_planner(london_256: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    m, s = london_256
    assert main(["scen", str(m), str(s), "--planner", "rrt"]) == 2
    assert "rrt" in _one_error_line(capsys.readouterr().err)


def test_malformed_and_inconsistent_scen(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "a.map").write_text("type octile\nheight 3\nwidth 4\nmap\n....\n.@@.\n....")
    cases = {
        "garbage.scen": ("version 1\n0\ta.map\t4\t3\t0\t0\tx\t2\t3.0\n", "line 2"),
        "wall.scen": ("version 1\n0\ta.map\t4\t3\t0\t0\t1\t1\t3.0\n", "line 2"),
        "size.scen": ("version 1\n0\ta.map\t5\t3\t0\t0\t3\t2\t3.0\n", "line 2"),
        "empty.scen": ("version 1\n", "no scenarios"),
    }
    for name, (text, expect) in cases.items():
        (tmp_path / name).write_text(text)
        assert main(["scen", str(tmp_path / "a.map"), str(tmp_path / name)]) == 2, name
        assert expect in _one_error_line(capsys.readouterr().err), name


def test_unreachable_goal_is_a_mismatch(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "b.map").write_text("type octile\nheight 3\nwidth 3\nmap\n.@.\n.@.\n.@.")
    (tmp_path / "b.scen").write_text("version 1\n0\tb.map\t3\t3\t0\t0\t2\t0\t2.0\n")
    assert main(["scen", str(tmp_path / "b.map"), str(tmp_path / "b.scen"), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["unreachable"] == 1 and data["max_abs_error"] is None
    assert data["mismatches"][0]["length"] is None
