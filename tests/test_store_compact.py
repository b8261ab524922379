"""The compact store (schema 2): the curve codec, the migration of schema-1 stores bit for bit,
reading a schema-1 store read-only, and portable experiment origins."""
from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluation import curve_codec
from evaluation.store import _SCHEMA, CURVE_KEYS, SCHEMA_VERSION, Store, portable_origin
from worldgen.errors import FileFormatError

from test_store import _rec


def _bits(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.uint64)


def _round_trip(curves: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = curve_codec.decode(curve_codec.encode(curves))
    assert list(out) == list(curves)
    for k, v in curves.items():
        np.testing.assert_array_equal(_bits(out[k]), _bits(v), err_msg=k)
    return out


def test_codec_keeps_edge_values_bit_for_bit() -> None:
    nan = np.nan
    _round_trip({
        "empty": np.array([]),
        "all_missing": np.array([nan, nan, nan]),
        "ints_with_gaps": np.array([0, 1, nan, 1, 0, nan, 1]),
        "negative_ints": np.array([-5, 3, -2 ** 40, 2 ** 40]),
        "negative_zero": np.array([0.0, -0.0, 1.0]),          # not an integer column: -0.0 keeps its sign
        "float32_exact": np.array([0.5, 0.25, 3.0, 1e-3], dtype=np.float32).astype(float),
        "float64": np.array([0.1, 0.2, 1 / 3, 1e-300, -1e300, np.finfo(float).tiny / 2]),
        "epsilon": np.maximum(0.9 - 0.01 * np.arange(300), 0.1),
        "huge_int": np.array([2.0 ** 52, -(2.0 ** 52), 0.0]),
        "beyond_int64_range": np.array([1e30, -1e30]),
    })


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=False), st.integers(-2 ** 53, 2 ** 53)),
                max_size=80))
def test_codec_round_trip_property(values: list[float]) -> None:
    v = np.array(values, dtype=float)
    v[np.isnan(v)] = np.nan                                 # NaN payloads are not kept (schema 1 stored NULL)
    _round_trip({"a": v, "b": v[::-1].copy()})


def test_codec_packs_small() -> None:
    n = 300
    rng = np.random.default_rng(0)
    blob = curve_codec.encode({"return": rng.choice([-1.0, 0.0, 1.0], n), "success": rng.integers(0, 2, n),
                               "steps": rng.integers(1, 93, n), "epsilon": np.maximum(0.9 - 0.01 * np.arange(n), 0.1)})
    assert len(blob) < n * 3                                 # schema 1 spent about 50 bytes an episode
    plain = np.concatenate([np.zeros(n), np.ones(n)])
    assert len(curve_codec.encode({"x": plain})) < 100


def test_corrupt_blob_is_a_clear_error() -> None:
    blob = curve_codec.encode({"a": np.arange(10.0)})
    for bad in (b"XXXX" + blob[4:], blob[:-3], blob + b"\0"):
        with pytest.raises(FileFormatError, match="corrupt learning-curve blob"):
            curve_codec.decode(bad)


def _v1_store(path: Path) -> dict[str, dict[str, list[float]]]:
    """A schema-1 store written with schema 1's own SQL, and the curves schema 1's reader returned."""
    con = sqlite3.connect(path)
    con.executescript(_SCHEMA + """
        INSERT INTO meta VALUES ('schema_version', '1'), ('created', '0');
        CREATE TABLE curves (run_key TEXT, episode INTEGER, ret REAL, success INTEGER, steps INTEGER,
                             epsilon REAL, PRIMARY KEY (run_key, episode)) WITHOUT ROWID;
    """)
    rng = np.random.default_rng(3)
    expected: dict[str, dict[str, list[float]]] = {}
    for i, n in enumerate((1, 7, 300)):
        key = f"k{i}"
        ret = np.cumsum(rng.normal(size=n)) / 7.0
        suc = rng.integers(0, 2, n)
        steps = rng.integers(1, 100, n)
        eps = np.maximum(0.9 - 0.01 * np.arange(n), 0.1)
        rows = [(key, e, float(ret[e]), int(suc[e]), int(steps[e]), float(eps[e])) for e in range(n)]
        if n == 7:
            rows[3] = (key, 3, None, 1, None, 0.5)           # NULLs come back as NaN
        con.executemany("INSERT INTO curves VALUES (?, ?, ?, ?, ?, ?)", rows)
        expected[key] = {c: [np.nan if r[j + 2] is None else r[j + 2] for r in rows] for j, c in enumerate(CURVE_KEYS)}
        con.execute("INSERT INTO runs (run_key, status) VALUES (?, 'ok')", (key,))
    con.execute("INSERT INTO curves VALUES ('gappy', 0, 1.0, 1, 5, 0.9), ('gappy', 2, 2.0, 0, 6, 0.8)")
    expected["gappy"] = {"return": [1.0, 2.0], "success": [1, 0], "steps": [5, 6], "epsilon": [0.9, 0.8]}
    con.execute("INSERT INTO experiments VALUES ('e', 'h', 'name = \"e\"', '/tmp/wt-run/reports/configs/quick.toml',"
                " 0, 0, '[]', '{}')")
    con.execute("INSERT INTO experiments VALUES ('f', 'h', 'name = \"f\"', '/tmp/runs/c1.toml', 0, 0, '[]', '{}')")
    con.commit()
    con.close()
    return expected


def _check_curves(store: Store, expected: dict[str, dict[str, list[float]]]) -> None:
    got = store.curves(list(expected))
    assert set(got) == set(expected)
    for k, cols in expected.items():
        for c, v in cols.items():
            np.testing.assert_array_equal(_bits(got[k][c]), _bits(np.array(v, dtype=float)), err_msg=f"{k} {c}")
    counts = store.success_counts(list(expected))
    assert counts == {k: (int(np.sum(np.array(v["success"]) > 0)), len(v["success"])) for k, v in expected.items()}


def test_a_schema_1_store_reads_read_only_and_migrates_bit_for_bit(tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    expected = _v1_store(db)
    before = db.read_bytes()
    with Store(db, read_only=True) as ro:                     # read as it is: nothing written
        assert ro.version == 1
        _check_curves(ro, expected)
    assert db.read_bytes() == before
    with Store(db) as s:                                       # opening for writing migrates in place
        assert s.version == SCHEMA_VERSION
        _check_curves(s, expected)
        assert np.array_equal(s.curves(["gappy"])["gappy"]["episode"], [0, 2])   # gaps are kept, not hidden
        assert "episode" not in s.curves(["k2"])["k2"]
        assert s.conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] == "2"
        assert s.conn.execute("PRAGMA page_size").fetchone()[0] == 1024
        assert s.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        origins = {e["name"]: e["origin"] for e in s.experiments()}
        assert origins == {"e": "reports/configs/quick.toml" if Path("reports/configs/quick.toml").exists()
                           else "quick.toml", "f": "c1.toml"}
        assert s.integrity_ok()
    with Store(db) as s:                                       # reopening does not migrate again
        _check_curves(s, expected)


def test_new_runs_store_every_curve_column_as_schema_1_did(tmp_path: Path) -> None:
    r = _rec("k", 0, curve=True)
    r.curve = {"return": np.array([1.0, np.inf, 2.5]), "success": np.array([0.0, 1.0, 1.0]),
               "steps": np.array([3.0, 4.0]), "greedy": np.array([np.nan, 1.0, np.nan])}
    with Store(tmp_path / "n.db") as s:
        s.put_runs([r], "e")
        c = s.curves(["k"])["k"]
        assert list(c) == ["return", "success", "steps", "epsilon", "greedy"]
        np.testing.assert_array_equal(c["return"], [1.0, np.nan, 2.5])        # non-finite -> missing
        np.testing.assert_array_equal(c["steps"], [3.0, 4.0, np.nan])         # padded to the episodes
        assert np.isnan(c["epsilon"]).all() and s.success_counts(["k"]) == {"k": (2, 3)}


def test_portable_origin() -> None:
    root = Path(__file__).resolve().parent.parent
    assert portable_origin("preset quick") == "preset quick"
    assert portable_origin(None) is None
    assert portable_origin(str(root / "reports" / "configs" / "exploration.toml")) == "reports/configs/exploration.toml"
    assert portable_origin("/elsewhere/x/y.toml") == "y.toml"
    assert portable_origin("configs/mine.toml") == "configs/mine.toml"


def test_read_only_needs_an_existing_store(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="not found"):
        Store(tmp_path / "missing.db", read_only=True)
