"""Results store: round trips, resumability keys, error rows, CSV and Planner Arena exports."""
from __future__ import annotations

import csv
import socket
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from evaluation.harness import RunRecord
from evaluation.store import OMPL_STATUS, SCHEMA_VERSION, Store, _cpu_name, decode_trajectory, encode_trajectory
from worldgen.errors import FileFormatError


def _rec(key: str, seed: int, outcome: str = "reached", status: str = "ok", label: str = "p", world: str = "w",
         curve: bool = False) -> RunRecord:
    r = RunRecord(run_key=key, cell_key="c", kind="agent" if curve else "planner", planner="p", label=label,
                  params={"a": 1, "b": "x"}, budget={"time_s": 1.0, "steps": None}, world=world, world_hash="h",
                  seed=seed, status=status, error=None if status == "ok" else "RuntimeError: boom",
                  outcome=outcome if status == "ok" else None, claimed_outcome=outcome, reason="r",
                  length_m=12.5, optimum_m=10.0, optimality_ratio=1.25, time_s=0.01,
                  stats={"n": np.int64(3), "f": np.float64(0.5), "inf": float("inf"), "arr": np.arange(3)},
                  trajectory=np.array([[0.5, 0.5], [1.5, 2.5]]), wall_s=0.02, started_at=1.0, finished_at=2.0)
    if curve:
        r.train_episodes, r.env_steps, r.episodes_to_converge = 3, 60, 2
        r.curve = {"return": np.array([1.0, 2.0, 3.5]), "success": np.array([0, 1, 1]),
                   "steps": np.array([30, 20, 10]), "epsilon": np.array([0.9, 0.89, 0.88])}
    return r


def test_round_trip_and_done_keys(tmp_path: Path) -> None:
    db = tmp_path / "r.db"
    with Store(db) as s:
        s.put_experiment("e", "hash", "name = 'e'", "e.toml", ["x: skipped"])
        s.put_runs([_rec("k1", 0), _rec("k2", 1, "trapped"), _rec("k3", 2, status="error"),
                    _rec("k4", 3, curve=True)], "e", {"k1": "cfg"})
        assert s.done_keys(["k1", "k2", "k3", "k4", "nope"]) == {"k1", "k2", "k4"}
    with Store(db) as s:  # reopened
        assert s.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        rows = {r["run_key"]: r for r in s.runs(trajectories=True)}
        assert rows["k1"]["params"] == {"a": 1, "b": "x"} and rows["k1"]["config_hash"] == "cfg"
        assert rows["k1"]["stats"] == {"n": 3, "f": 0.5, "inf": None, "arr": [0, 1, 2]}
        np.testing.assert_array_equal(rows["k1"]["trajectory"], [[0.5, 0.5], [1.5, 2.5]])
        assert rows["k3"]["status"] == "error" and rows["k3"]["outcome"] is None
        assert rows["k1"]["versions"]["numpy"] == np.__version__
        # where it ran, with the CPU model and SIMD level that decide MKL's float path
        assert rows["k1"]["host"] == f"{socket.gethostname()} ({_cpu_name()})"
        c = s.curves(["k4", "k1"])
        assert list(c) == ["k4"]
        np.testing.assert_array_equal(c["k4"]["return"], [1.0, 2.0, 3.5])
        np.testing.assert_array_equal(c["k4"]["success"], [0, 1, 1])
        assert s.experiment("e")["notes"] == ["x: skipped"]
        # an error row is replaced by its successful retry, curves are replaced not duplicated
        s.put_runs([_rec("k3", 2), _rec("k4", 3, curve=True)], "e")
        assert s.done_keys(["k3"]) == {"k3"}
        assert s.conn.execute("SELECT COUNT(*), SUM(episodes) FROM curves").fetchone() == (1, 3)
        assert s.integrity_ok()


def test_trajectory_encoding_round_trip() -> None:
    t = np.random.default_rng(0).normal(size=(50, 2))
    np.testing.assert_array_equal(decode_trajectory(encode_trajectory(t)), t)
    assert decode_trajectory(None).shape == (0, 2) and encode_trajectory(None) is None


def test_not_a_store_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.db"
    bad.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(FileFormatError, match="not a usable results store"):
        Store(bad)
    other = tmp_path / "v.db"
    Store(other).close()
    con = sqlite3.connect(other)
    con.execute("UPDATE meta SET value = '999' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(FileFormatError, match=f"schema version 999.*version {SCHEMA_VERSION}"):
        Store(other)


def test_csv_export(tmp_path: Path) -> None:
    with Store(tmp_path / "c.db") as s:
        s.put_runs([_rec("k1", 0), _rec("k2", 1, "trapped")], "e")
        n = s.export_csv(tmp_path / "out.csv")
    rows = list(csv.DictReader((tmp_path / "out.csv").open()))
    assert n == 2 and [r["outcome"] for r in rows] == ["reached", "trapped"]
    assert "trajectory" not in rows[0] and rows[0]["params"] == '{"a": 1, "b": "x"}'


def test_planner_arena_export_follows_the_ompl_schema(tmp_path: Path) -> None:
    with Store(tmp_path / "a.db") as s:
        s.put_experiment("e", "h", "name = 'e'", "e.toml")
        s.put_runs([_rec("k1", 0), _rec("k2", 1, "trapped"), _rec("k3", 2, status="error"),
                    _rec("k4", 0, label="q", world="v")], "e")
        n = s.export_planner_arena(tmp_path / "arena.db", experiment="e")
    assert n == 4
    con = sqlite3.connect(tmp_path / "arena.db")
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"experiments", "plannerConfigs", "enums", "runs", "progress"} <= tables
    cols = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    assert {"id", "experimentid", "plannerid", "time", "memory", "solved", "status", "solution_length"} <= cols
    exp_cols = {r[1] for r in con.execute("PRAGMA table_info(experiments)")}
    assert {"name", "totaltime", "timelimit", "memorylimit", "runcount", "version", "hostname", "cpuinfo",
            "date", "seed", "setup"} <= exp_cols
    assert [r[0] for r in con.execute("SELECT description FROM enums WHERE name='status' ORDER BY value")] == \
        list(OMPL_STATUS)
    assert sorted(r[0] for r in con.execute("SELECT name FROM experiments")) == ["e:v", "e:w"]
    assert sorted(r[0] for r in con.execute("SELECT name FROM plannerConfigs")) == ["geometric_p", "geometric_q"]
    got = con.execute("SELECT r.solved, e.description FROM runs r JOIN enums e ON e.name='status' AND "
                      "e.value=r.status JOIN plannerConfigs p ON p.id=r.plannerid WHERE p.name='geometric_p' "
                      "ORDER BY r.seed").fetchall()
    assert got == [(1, "Exact solution"), (0, "Approximate solution"), (0, "Crash")]
    assert con.execute("PRAGMA foreign_key_check").fetchall() == []
