"""The CLI at its edges: pipes, literal user text, --version, "did you mean", case-insensitive names."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from evaluation.cli.main import main
from worldgen.names import did_you_mean, fold_case

from subproc import default_sigint

ROOT = Path(__file__).resolve().parents[1]


def run(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_version(capsys) -> None:
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.startswith("trapbench ") and len(out.split()) == 2


def test_piped_output_is_not_wrapped(tmp_path) -> None:
    """A long result line and a long error line each stay one line when stdout/stderr is a pipe."""
    long_name = "trap:size=30,traps=2,seed=3,clutter=0.01"
    proc = subprocess.run([sys.executable, "-m", "evaluation.cli.main", "plan", long_name, "-p", "astar"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    first = proc.stdout.splitlines()[0]
    assert first.startswith("astar on ") and first.endswith("points") and "solve" in first
    bad = str(tmp_path / ("x" * 120) / "y.png")
    proc = subprocess.run([sys.executable, "-m", "evaluation.cli.main", "plan", "nonesuch" * 12, "-p", "astar",
                           "-o", bad], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1


def test_toml_table_names_are_printed_literally(capsys, tmp_path) -> None:
    toml = tmp_path / "bad.toml"
    toml.write_text('name = "bad"\nworlds = ["fig13"]\n\n[[planner]]\nname = "astar"\nseeds = "x"\n')
    code, _, err = run(capsys, "run", str(toml), "--db", str(tmp_path / "s.db"), "--check")
    assert code == 2 and "[[planner]] #1: seeds must be an integer" in err


def test_did_you_mean_helpers() -> None:
    assert "'fig13'" in did_you_mean("fig14", ["fig13", "env1", "london"])
    assert did_you_mean("zzzz", ["fig13", "env1"]) == ""
    assert fold_case("RRT", ["rrt", "rrtstar"]) == "rrt"
    assert fold_case("a", ["A", "a"]) is None  # ambiguous: both differ only by case


@pytest.mark.parametrize("argv, hint", [
    (("plan", "fig14", "-p", "astar"), "did you mean 'fig13'"),
    (("plan", "tarp:size=20", "-p", "astar"), "did you mean 'trap'"),
    (("plan", "fig13", "-p", "rrtt"), "did you mean 'rrt'"),
])
def test_unknown_names_suggest(capsys, argv, hint) -> None:
    code, _, err = run(capsys, *argv)
    assert code == 2 and hint in err and len(err.strip().splitlines()) == 1


def test_planner_name_case_insensitive(capsys) -> None:
    code, out, _ = run(capsys, "plan", "fig13", "-p", "ASTAR")
    assert code == 0 and "reached" in out


@pytest.mark.parametrize("argv", [
    ("plan", "fig13", "-p", "astar", "-o", "pyproject.toml/x.png"),
    ("worlds", "show", "fig13", "-o", "pyproject.toml/x.png"),
    ("worlds", "reward", "fig13", "--model", "cumulative", "-o", "/proc/trapbench-x.png"),
    ("train", "fig13", "--agents", "1", "--episodes", "1", "-o", "pyproject.toml/run"),
    ("train", "fig13", "--agents", "1", "--episodes", "1", "-o", "/proc/trapbench-x"),
    ("run", "quick", "--report", "/proc/trapbench-x.md"),
    ("run", "quick", "--report", "pyproject.toml/q.md"),
])
def test_output_locations_checked_first(capsys, monkeypatch, tmp_path, argv) -> None:
    """A bad output location is one line and exit 2 before any work (no store is even created)."""
    monkeypatch.chdir(ROOT)
    argv = tuple(a.replace("pyproject.toml", str(ROOT / "pyproject.toml")) for a in argv)
    if argv[0] == "run":
        argv = (*argv, "--db", str(tmp_path / "s.db"))
    code, out, err = run(capsys, *argv)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and ("is a file, not a folder" in err or "cannot" in err)
    assert not (tmp_path / "s.db").exists()


def test_report_checks_every_output_first(capsys, tmp_path) -> None:
    db = tmp_path / "s.db"
    toml = tmp_path / "tiny.toml"
    toml.write_text('name = "tiny"\nworlds = ["fig13"]\n\n[[planner]]\nname = "astar"\nseeds = 1\n')
    assert run(capsys, "run", str(toml), "--db", str(db), "--no-report", "-q")[0] == 0
    for flags in (("-o", "/proc/x.md"), ("-o", str(tmp_path / "r.md"), "--csv", "/proc/r.csv"),
                  ("-o", str(tmp_path / "r.md"), "--arena", "/proc/a.db")):
        code, _, err = run(capsys, "report", "--db", str(db), *flags)
        assert code == 2 and "cannot write in /proc" in err
        assert not (tmp_path / "r.md").exists()


def test_run_writes_its_report_to_the_user_output_folder(capsys, tmp_path, monkeypatch) -> None:
    """The default report location is trapbench-out/NAME.md, never the tracked reports/ folder."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text('name = "tiny"\nworlds = ["fig13"]\n\n[[planner]]\nname = "astar"\nseeds = 1\n')
    code, out, _ = run(capsys, "run", "tiny.toml", "--db", "s.db", "-q")
    assert code == 0 and (tmp_path / "trapbench-out" / "tiny.md").is_file()
    assert not (tmp_path / "reports").exists()


def test_run_refuses_a_changed_experiment_without_replace(capsys, tmp_path) -> None:
    db, toml = tmp_path / "s.db", tmp_path / "tiny.toml"
    base = 'name = "tiny"\nworlds = ["fig13"]\n\n[[planner]]\nname = "astar"\nseeds = 1\n'
    toml.write_text(base)
    assert run(capsys, "run", str(toml), "--db", str(db), "--no-report", "-q")[0] == 0
    toml.write_text("# a comment is not a change\n" + base)
    assert run(capsys, "run", str(toml), "--db", str(db), "--no-report", "-q")[0] == 0
    toml.write_text(base.replace('["fig13"]', '["env1"]'))
    code, _, err = run(capsys, "run", str(toml), "--db", str(db), "--no-report", "-q")
    assert code == 2 and "--replace" in err and len(err.strip().splitlines()) == 1
    from evaluation.store import Store

    with Store(db) as store:
        assert "fig13" in store.experiment("tiny")["source"]  # nothing replaced
    assert run(capsys, "run", str(toml), "--db", str(db), "--no-report", "-q", "--replace")[0] == 0
    with Store(db) as store:
        assert "env1" in store.experiment("tiny")["source"]


@pytest.mark.parametrize("sig, delay", [("SIGINT", 1.0), ("SIGINT", 8.0), ("SIGTERM", 8.0)])
def test_scen_interrupted_exits_130_without_traceback(movingai_dir, sig, delay) -> None:
    """Ctrl-C (or SIGTERM) while loading or while a compiled A* kernel runs: 'interrupted', exit 130."""
    import signal
    import time

    m = movingai_dir / "London_0_1024.map"
    proc = subprocess.Popen([sys.executable, "-m", "evaluation.cli.main", "scen", str(m), f"{m}.scen"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    time.sleep(delay)
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip() == "interrupted" and "Traceback" not in err


@pytest.mark.parametrize("command", ["scen", "train", "run", "report", "plan", "worlds reward"])
def test_help_is_plain_and_complete(capsys, command) -> None:
    """No reST markup in --help; every option has a help line; defaults the help omits are shown."""
    code, out, _ = run(capsys, *command.split(), "--help")
    assert code == 0
    assert "``" not in out and ":mod:" not in out and ":class:" not in out
    if command == "train":
        for flag in ("--reward", "--omega", "--rho"):
            line = out.split(f"  {flag} ")[1].split("\n  --")[0]
            assert len(line.split()) > 3, line
        assert "(default cumulative)" in " ".join(out.split())
    if command == "worlds reward":
        assert "reward model" in out.split("--model")[2]


def test_plain_text_strips_rest() -> None:
    from evaluation.cli.main import plain_text

    assert plain_text("``a b`` :mod:`learned.tabular` :class:`~worldgen.errors.ParameterError`") == \
        "a b learned.tabular ParameterError"


def test_map_export_carries_the_attribution_beside_it(capsys, tmp_path) -> None:
    from worldgen.movingai import attribution_path, read_map, write_map
    from worldgen.generators import fig13
    from dataclasses import replace

    world = fig13()
    plain = write_map(world, tmp_path / "plain.map")
    assert not attribution_path(plain).exists()  # nothing to attribute
    attributed = replace(world, metadata={**world.metadata, "attribution": "© OpenStreetMap contributors (ODbL)"})
    written = write_map(attributed, tmp_path / "osm.map")
    text = attribution_path(written).read_text(encoding="utf-8")
    assert "© OpenStreetMap contributors (ODbL)" in text and text.startswith("osm.map:")
    assert (read_map(written) == world.occ).all()  # the map itself stays a plain MovingAI map


def test_reward_summary_says_when_free_cells_pay_more_than_the_goal(capsys) -> None:
    code, out, _ = run(capsys, "worlds", "reward", "fig13", "--model", "cumulative", "--rs", "hard")
    assert code == 0 and "free cells pay up to 1.125, more than the goal's 1" in out
    code, out, _ = run(capsys, "worlds", "reward", "fig13", "--model", "traditional")
    assert code == 0 and "note:" not in out
