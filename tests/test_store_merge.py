"""Merging results stores by run key (`trapbench store merge`) and `trapbench store info`."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from evaluation.cli.main import main
from evaluation.store import Store
from evaluation.store_merge import MergeConflict, info, merge

from test_store import _rec

EXP = 'name = "e"\n[[planner]]\nname = "astar"\nworlds = ["fig13"]\nseeds = 1\n'


def _store(path: Path, *recs) -> Path:
    with Store(path) as s:
        s.put_experiment("e", "h1", EXP, "e.toml")
        s.put_runs(list(recs), "e")
    return path


def _rows(path: Path) -> dict[str, tuple]:
    with Store(path, read_only=True) as s:
        return {r["run_key"]: (r["status"], r["outcome"], r["length_m"]) for r in s.runs()}


def test_merge_combines_skips_identical_and_is_idempotent(tmp_path: Path) -> None:
    a = _store(tmp_path / "a.db", _rec("k1", 0), _rec("k2", 1, curve=True))
    slow = _rec("k2", 1, curve=True)
    slow.wall_s, slow.time_s = 99.0, 5.0                     # timing may differ between machines
    b = _store(tmp_path / "b.db", slow, _rec("k3", 2, "trapped"))
    out = tmp_path / "out.db"
    s = merge(out, [a, b])
    assert (s.added, s.identical) == (3, 1)
    assert set(_rows(out)) == {"k1", "k2", "k3"}
    with Store(out) as st:
        np.testing.assert_array_equal(st.curves(["k2"])["k2"]["return"], [1.0, 2.0, 3.5])
        assert st.experiment("e")["config_hash"] == "h1"
    before = out.read_bytes()
    s2 = merge(out, [a, b])
    assert (s2.added, s2.identical) == (0, 4) and _rows(out) == _rows(tmp_path / "out.db")
    assert len(out.read_bytes()) == len(before)


def test_a_different_result_is_an_error_and_nothing_is_written(tmp_path: Path) -> None:
    a = _store(tmp_path / "a.db", _rec("k1", 0))
    other = _rec("k1", 0)
    other.length_m = 13.0
    b = _store(tmp_path / "b.db", other, _rec("k9", 5))
    out = tmp_path / "out.db"
    merge(out, [a])
    with pytest.raises(MergeConflict, match=r"run k1 \(p on w, seed 0\).*length_m"):
        merge(out, [b])
    assert set(_rows(out)) == {"k1"}                          # k9 was not written either
    curve_a, curve_b = _rec("c", 0, curve=True), _rec("c", 0, curve=True)
    curve_b.curve["return"] = np.array([1.0, 2.0, 3.5000000000000004])
    merge(tmp_path / "c.db", [_store(tmp_path / "ca.db", curve_a)])
    with pytest.raises(MergeConflict, match="curve"):
        merge(tmp_path / "c.db", [_store(tmp_path / "cb.db", curve_b)])


def test_an_error_row_gives_way_to_an_ok_row(tmp_path: Path) -> None:
    err = _store(tmp_path / "err.db", _rec("k1", 0, status="error"))
    ok = _store(tmp_path / "ok.db", _rec("k1", 0))
    out = tmp_path / "out.db"
    assert merge(out, [err, ok]).replaced_errors == 1
    assert _rows(out)["k1"][0] == "ok"
    assert merge(out, [err]).kept_ok_over_error == 1
    assert _rows(out)["k1"][0] == "ok"


def test_conflicting_experiment_definitions_and_self_merge_are_refused(tmp_path: Path) -> None:
    a = _store(tmp_path / "a.db", _rec("k1", 0))
    b = tmp_path / "b.db"
    with Store(b) as s:
        s.put_experiment("e", "h2", EXP.replace("seeds = 1", "seeds = 2"), "e.toml")
    out = tmp_path / "out.db"
    merge(out, [a])
    with pytest.raises(MergeConflict, match="experiment 'e' differs"):
        merge(out, [b])
    with pytest.raises(Exception, match="cannot be its output"):
        merge(a, [a])


def test_a_comment_is_not_a_different_definition(tmp_path: Path) -> None:
    """As the runner compares definitions: parsed TOML; the later run's text is the one kept."""
    a = _store(tmp_path / "a.db", _rec("k1", 0))
    b = tmp_path / "b.db"
    with Store(b) as s:
        s.put_experiment("e", "h2", "# a comment\n" + EXP, "e.toml")   # stored after a's, so later
        s.put_runs([_rec("k2", 1)], "e")
    out = tmp_path / "out.db"
    s = merge(out, [a, b])
    assert s.added == 2 and set(_rows(out)) == {"k1", "k2"}
    with Store(out, read_only=True) as st:
        assert (st.experiment("e")["config_hash"], st.experiment("e")["source"]) == ("h2", "# a comment\n" + EXP)


@pytest.fixture(scope="module")
def real_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real experiment (A* on fig13, 2 seeds) run into a store, plus a stray run."""
    from evaluation.experiment import load_experiment
    from evaluation.runner import run_experiment

    tmp_path = tmp_path_factory.mktemp("real")
    db = tmp_path / "real.db"
    spec = tmp_path / "tiny.toml"
    spec.write_text('name = "tiny"\n[[planner]]\nname = "astar"\nworlds = ["fig13"]\nseeds = 2\n')
    with Store(db) as s:
        run_experiment(load_experiment(str(spec)), s, jobs=1, show_progress=False)
        s.put_runs([_rec("stray", 9)], "other")
    return db


def test_experiment_pattern_selects_the_runs_its_config_expands_to(tmp_path: Path, real_store: Path) -> None:
    db = real_store
    out = tmp_path / "out.db"
    s = merge(out, [db], experiment="ti*")
    assert s.experiments == ["tiny"] and s.added == 2
    d = info(out)
    assert d["experiments"][0] | {"origin": None} == {"name": "tiny", "origin": None, "planned": 2, "ok": 2,
                                                     "error": 0, "missing": 0}
    assert d["unplanned_runs"] == 0 and info(db)["unplanned_runs"] == 1
    with pytest.raises(Exception, match="no experiment matches 'nope'"):
        merge(out, [db], experiment="nope")


def test_store_cli(tmp_path: Path, real_store: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = real_store
    assert main(["store", "merge", str(tmp_path / "m.db"), str(db)]) == 0
    assert "3 runs added" in capsys.readouterr().out
    assert main(["store", "info", str(tmp_path / "m.db"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["schema_version"] == 2 and d["runs"] == 3 and d["experiments"][0]["ok"] == 2
    assert main(["store", "info", str(tmp_path / "missing.db")]) == 2
    assert "not found" in capsys.readouterr().err
