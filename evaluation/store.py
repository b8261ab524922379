"""The results store: one SQLite file in WAL mode that survives interrupted runs.

Schema (version :data:`SCHEMA_VERSION`)::

    meta(key TEXT PRIMARY KEY, value TEXT)            -- schema_version, created
    experiments(name TEXT PRIMARY KEY,                -- the experiment as last run
                config_hash TEXT, source TEXT,        -- hash and text of its TOML
                origin TEXT,                          -- preset name or file path
                first_run REAL, last_run REAL,        -- unix times
                notes TEXT,                           -- JSON list: optional entries skipped, and why
                world_hashes TEXT)                    -- JSON {world spec: content hash} at the last run
    runs(run_key TEXT PRIMARY KEY,                    -- hash(world spec + content, config, seed)
         experiment TEXT,                             -- the experiment that (last) produced it
         cell_key TEXT,                               -- hash(world, config): groups the seeds of a cell
         config_hash TEXT,                            -- hash(kind, name, params, budget)
         world TEXT, world_hash TEXT,                 -- world spec and World.content_hash()
         kind TEXT,                                   -- 'planner' or 'agent'
         planner TEXT, label TEXT,                    -- registry name / trainer algo; report label
         params TEXT, budget TEXT,                    -- JSON
         seed INTEGER,
         status TEXT,                                 -- 'ok' or 'error' (error rows are retried)
         error TEXT,                                  -- the exception, for status = 'error'
         outcome TEXT,                                -- reached / trapped / crashed / failed (harness re-check)
         claimed_outcome TEXT, reason TEXT,           -- what the planner said; why the harness decided
         length_m REAL, optimum_m REAL, optimality_ratio REAL,
         time_s REAL,                                 -- planning or inference time
         train_episodes INTEGER, env_steps INTEGER,   -- learned agents only
         train_wall_s REAL, episodes_to_converge INTEGER,
         stats TEXT,                                  -- JSON, planner-specific
         trajectory BLOB,                             -- zlib-compressed float64 (K, 2), metres
         wall_s REAL, started_at REAL, finished_at REAL,
         versions TEXT,                               -- JSON: trapbench, python, numpy, torch, ompl
         git_rev TEXT, host TEXT)
    curves(run_key TEXT PRIMARY KEY,                  -- learning curve of an agent run, one row a run
           episodes INTEGER, successes INTEGER,       -- episodes, and those that ended at the goal
           data BLOB)                                 -- named columns, packed by evaluation.curve_codec

Schema 1 kept one ``curves`` row per training episode (``ret``, ``success``, ``steps``,
``epsilon``); opening a schema-1 store migrates it in place, in one transaction, keeping every
value bit for bit (:func:`migrate`), then compacts the file.

Safety: every cell's rows (and curves) are written in one transaction by the single writer (the
runner's main process). SQLite's WAL journal makes each commit atomic, so a process killed at any
moment (kill -9) leaves the store at its last commit: finished cells are kept, the cells in flight
are lost, nothing is half written. ``synchronous = NORMAL`` may lose the last commits on a power
cut, never consistency. Readers (reports) do not block the writer.
"""
from __future__ import annotations

import csv
import itertools
import json
import math
import os
import platform
import socket
import sqlite3
import subprocess
import time
import zlib
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from worldgen.errors import FileFormatError
from worldgen.planning import _jsonable

from . import curve_codec

SCHEMA_VERSION = 2
#: Small pages: most rows are short (a run, a curve blob of a few KB), so 1 KiB pages waste less.
PAGE_SIZE = 1024

_RUN_COLUMNS = (
    "run_key", "experiment", "cell_key", "config_hash", "world", "world_hash", "kind", "planner", "label",
    "params", "budget", "seed", "status", "error", "outcome", "claimed_outcome", "reason", "length_m",
    "optimum_m", "optimality_ratio", "time_s", "train_episodes", "env_steps", "train_wall_s",
    "episodes_to_converge", "stats", "trajectory", "wall_s", "started_at", "finished_at", "versions",
    "git_rev", "host",
)
_REAL = {"length_m", "optimum_m", "optimality_ratio", "time_s", "train_wall_s", "wall_s", "started_at", "finished_at"}
_INT = {"seed", "train_episodes", "env_steps", "episodes_to_converge"}

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS experiments (name TEXT PRIMARY KEY, config_hash TEXT, source TEXT, origin TEXT,
                                        first_run REAL, last_run REAL, notes TEXT, world_hashes TEXT);
CREATE TABLE IF NOT EXISTS runs ({", ".join(
    c + (" TEXT PRIMARY KEY" if c == "run_key" else " REAL" if c in _REAL else " INTEGER" if c in _INT
         else " BLOB" if c == "trajectory" else " TEXT") for c in _RUN_COLUMNS)});
CREATE INDEX IF NOT EXISTS runs_cell ON runs (cell_key);
CREATE INDEX IF NOT EXISTS runs_experiment ON runs (experiment);
"""
_CURVES_V2 = "CREATE TABLE IF NOT EXISTS {name} (run_key TEXT PRIMARY KEY, episodes INTEGER, successes INTEGER, data BLOB)"

CURVE_KEYS = ("return", "success", "steps", "epsilon")


# --------------------------------------------------------------------------------------------
# provenance


@lru_cache(maxsize=1)
def environment() -> dict[str, Any]:
    """Versions, git revision, host and core count of this process's environment (read, never imported)."""
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("trapbench", "numpy", "scipy", "torch", "ompl", "stable-baselines3", "gymnasium"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = None
    return {"versions": versions, "git_rev": git_revision(), "host": socket.gethostname(),
            "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "platform": platform.platform(), "cpu": _cpu_name()}


def git_revision() -> str | None:
    """``git rev-parse HEAD`` of the source tree (with ``+dirty`` when it has uncommitted changes)."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10)
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _cpu_name() -> str:
    """The CPU model and its widest SIMD level, e.g. ``AMD EPYC, AVX2``: MKL picks its kernels by
    them, so learned runs from machines that differ here differ by float rounding (docs/evaluation.md)."""
    name, flags = platform.processor(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                name = line.split(":", 1)[1].strip()
            elif line.startswith(("flags", "Features")):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    simd = next((label for flag, label in (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"),
                                           ("sse4_2", "SSE4.2"), ("asimd", "NEON")) if flag in flags), None)
    return f"{name}, {simd}" if simd else name


# --------------------------------------------------------------------------------------------
# encoding


def encode_trajectory(traj: np.ndarray | None) -> bytes | None:
    if traj is None:
        return None
    return zlib.compress(np.ascontiguousarray(traj, dtype="<f8").reshape(-1, 2).tobytes(), 6)


def decode_trajectory(blob: bytes | None) -> np.ndarray:
    if not blob:
        return np.empty((0, 2))
    return np.frombuffer(zlib.decompress(blob), dtype="<f8").reshape(-1, 2).copy()


def _num(v: Any) -> Any:
    if v is None:
        return None
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def _stored_column(name: str, values: Any, n: int) -> np.ndarray:
    """A curve column as schema 1 stored it: padded to ``n`` with NaN, non-finite values missing,
    and the integer columns (``success``, ``steps``) truncated to integers."""
    v = np.full(n, np.nan)
    a = np.asarray(values, dtype=float).reshape(-1)
    v[:a.size] = a
    v[~np.isfinite(v)] = np.nan
    if name in ("success", "steps"):
        v = np.trunc(v)
    return v


def curve_row(run_key: str, curve: dict[str, Any]) -> tuple[str, int, int, bytes]:
    """The ``curves`` row of one run: key, episodes, episodes that ended at the goal, packed blob.
    The four schema-1 columns always come first (NaN when the trainer did not record one)."""
    n = max(len(np.asarray(v).reshape(-1)) for v in curve.values())
    names = list(CURVE_KEYS) + [k for k in curve if k not in CURVE_KEYS]
    cols = {k: _stored_column(k, curve.get(k, ()), n) for k in names}
    successes = int(np.count_nonzero(cols["success"] > 0))
    return run_key, n, successes, curve_codec.encode(cols)


def _repo_root() -> Path:
    return Path(__file__).resolve().parent.parent


def portable_origin(origin: str | None) -> str | None:
    """An experiment's origin as stored: a preset name as is; a file path relative to the
    repository when the file lies inside it, else the bare file name (never a machine path).
    Schema-1 records that name a vanished absolute path are mapped to the file of the same name
    under ``reports/configs/`` when the repository has one."""
    if not origin or origin.startswith("preset ") or origin.startswith("<"):
        return origin
    p = Path(origin)
    root = _repo_root()
    try:
        full = p.resolve() if p.is_absolute() or p.exists() else None
    except OSError:
        full = None
    if full is not None and full.is_relative_to(root):
        return full.relative_to(root).as_posix()
    if not p.is_absolute():
        return p.as_posix()
    parts = p.parts
    if "reports" in parts and (root / Path(*parts[parts.index("reports"):])).exists():
        return Path(*parts[parts.index("reports"):]).as_posix()
    return p.name


def _pack_v1_rows(rows: Iterable[tuple[Any, ...]]) -> Iterator[tuple[str, int, int, bytes]]:
    """Schema-1 curve rows ``(run_key, episode, ret, success, steps, epsilon)`` sorted by key and
    episode, packed into one schema-2 row per run (NULL read as NaN, as schema 1's reader did; an
    ``episode`` column is kept only where the episode numbers are not 0, 1, 2, ...)."""
    key, vals, episodes = None, [], []

    def pack() -> tuple[str, int, int, bytes]:
        a = np.array(vals, dtype=float)
        curve = dict(zip(CURVE_KEYS, a.T))
        if not np.array_equal(np.asarray(episodes), np.arange(len(episodes))):
            curve["episode"] = np.asarray(episodes, dtype=float)
        return curve_row(key, curve)

    for run_key, episode, *row in rows:
        if run_key != key:
            if vals:
                yield pack()
            key, vals, episodes = run_key, [], []
        vals.append([np.nan if v is None else v for v in row])
        episodes.append(episode)
    if vals:
        yield pack()


def migrate(conn: sqlite3.Connection) -> None:
    """Migrate a schema-1 store to schema 2 in one transaction: one packed curve row per run (every
    value bit for bit), portable experiment origins, then VACUUM into 1 KiB pages."""
    with conn:
        conn.execute(_CURVES_V2.format(name="curves_v2"))
        rows = conn.execute("SELECT run_key, episode, ret, success, steps, epsilon FROM curves "
                            "ORDER BY run_key, episode")
        packed = _pack_v1_rows(rows)
        while batch := list(itertools.islice(packed, 500)):
            conn.executemany("INSERT INTO curves_v2 VALUES (?, ?, ?, ?)", batch)
        conn.execute("DROP TABLE curves")
        conn.execute("ALTER TABLE curves_v2 RENAME TO curves")
        for name, origin in conn.execute("SELECT name, origin FROM experiments").fetchall():
            if portable_origin(origin) != origin:
                conn.execute("UPDATE experiments SET origin = ? WHERE name = ?", (portable_origin(origin), name))
        conn.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))
    compact(conn)


def compact(conn: sqlite3.Connection) -> None:
    """Rewrite the file without free pages, in :data:`PAGE_SIZE` pages (WAL mode cannot change the
    page size, so VACUUM runs in rollback-journal mode and WAL is restored after)."""
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.execute("PRAGMA journal_mode=DELETE")
    conn.execute(f"PRAGMA page_size={PAGE_SIZE}")
    conn.execute("VACUUM")
    conn.execute("PRAGMA journal_mode=WAL")


class Store:
    """The results store at ``path`` (created if missing; a schema-1 store is migrated on opening)."""

    def __init__(self, path: str | os.PathLike[str], *, read_only: bool = False) -> None:
        self.path = Path(path)
        self.read_only = read_only
        if read_only:
            self._open_read_only()
            return
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fresh = not self.path.exists() or self.path.stat().st_size == 0
            self.conn = sqlite3.connect(self.path, timeout=30.0)
            if fresh:
                self.conn.execute(f"PRAGMA page_size={PAGE_SIZE}")
            self.conn.execute("PRAGMA journal_mode=WAL")
            self.conn.execute("PRAGMA synchronous=NORMAL")
            self.conn.execute("PRAGMA busy_timeout=30000")
            version = self.version = self._schema_version()
            if version == 1:
                migrate(self.conn)
            elif version is not None and version != SCHEMA_VERSION:
                raise FileFormatError(self.path, None, f"results store schema version {version}, "
                                                       f"this trapbench migrates version 1 and writes version {SCHEMA_VERSION}")
            with self.conn:
                self.conn.executescript(_SCHEMA)
                self.conn.execute(_CURVES_V2.format(name="curves"))
                if version is None:
                    self.conn.execute("INSERT INTO meta VALUES ('schema_version', ?), ('created', ?)",
                                      (str(SCHEMA_VERSION), str(time.time())))
            self.version = SCHEMA_VERSION
        except sqlite3.DatabaseError as exc:
            raise FileFormatError(self.path, None, f"not a usable results store: {exc}") from None

    def _open_read_only(self) -> None:
        """Open without writing anything (no migration, no schema): for merge inputs and reading a
        schema-1 store as it is."""
        if not self.path.is_file():
            raise FileFormatError(self.path, None, "results store not found")
        try:
            self.conn = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=30.0)
            self.version = self._schema_version()
        except sqlite3.DatabaseError as exc:
            raise FileFormatError(self.path, None, f"not a usable results store: {exc}") from None
        if self.version not in (1, SCHEMA_VERSION):
            raise FileFormatError(self.path, None, f"results store schema version {self.version}, "
                                                   f"this trapbench reads version 1 and version {SCHEMA_VERSION}")

    def _schema_version(self) -> int | None:
        """The stored schema version, or None for an empty file."""
        has_meta = self.conn.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name='meta'").fetchone()
        if not has_meta:
            return None
        row = self.conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        if row is None:
            return None
        try:
            return int(row[0])
        except ValueError:
            raise FileFormatError(self.path, None, f"results store schema version {row[0]!r} is not a number") from None

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- writing ------------------------------------------------------------------------------

    def put_experiment(self, name: str, config_hash: str, source: str, origin: str | None,
                       notes: list[str] | None = None, world_hashes: dict[str, str] | None = None) -> None:
        """Record (or update) an experiment's config before its runs are written."""
        now = time.time()
        with self.conn:
            self.conn.execute(
                "INSERT INTO experiments VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT(name) DO UPDATE SET "
                "config_hash=excluded.config_hash, source=excluded.source, origin=excluded.origin, "
                "last_run=excluded.last_run, notes=excluded.notes, world_hashes=excluded.world_hashes",
                (name, config_hash, source, portable_origin(origin), now, now, json.dumps(list(notes or [])),
                 json.dumps(dict(world_hashes or {}), sort_keys=True)))

    def put_runs(self, records: Iterable[Any], experiment: str, config_hashes: dict[str, str] | None = None,
                 env: dict[str, Any] | None = None) -> int:
        """Write scored runs (:class:`evaluation.harness.RunRecord`) and their curves in one transaction."""
        env = env or environment()
        rows, curve_rows = [], []
        for r in records:
            cfg_hash = (config_hashes or {}).get(r.run_key)
            row = {
                "run_key": r.run_key, "experiment": experiment, "cell_key": r.cell_key, "config_hash": cfg_hash,
                "world": r.world, "world_hash": r.world_hash, "kind": r.kind, "planner": r.planner,
                "label": r.label, "params": json.dumps(_jsonable(r.params), sort_keys=True),
                "budget": json.dumps(r.budget, sort_keys=True), "seed": int(r.seed), "status": r.status,
                "error": r.error, "outcome": r.outcome, "claimed_outcome": r.claimed_outcome, "reason": r.reason,
                "length_m": r.length_m, "optimum_m": r.optimum_m, "optimality_ratio": r.optimality_ratio,
                "time_s": r.time_s, "train_episodes": r.train_episodes, "env_steps": r.env_steps,
                "train_wall_s": r.train_wall_s, "episodes_to_converge": r.episodes_to_converge,
                "stats": json.dumps(_jsonable(r.stats), sort_keys=True, allow_nan=False, default=str),
                "trajectory": encode_trajectory(r.trajectory), "wall_s": r.wall_s, "started_at": r.started_at,
                "finished_at": r.finished_at, "versions": json.dumps(env["versions"], sort_keys=True),
                "git_rev": env["git_rev"], "host": f"{env['host']} ({env['cpu']})" if env.get("cpu") else env["host"],
            }
            rows.append(tuple(_num(row[c]) for c in _RUN_COLUMNS))
            if r.curve:
                curve_rows.append(curve_row(r.run_key, r.curve))
        with self.conn:
            self.conn.executemany(f"INSERT OR REPLACE INTO runs ({', '.join(_RUN_COLUMNS)}) VALUES "
                                  f"({', '.join('?' * len(_RUN_COLUMNS))})", rows)
            self.conn.executemany("DELETE FROM curves WHERE run_key = ?", [(r[0],) for r in rows])
            self.conn.executemany("INSERT INTO curves VALUES (?, ?, ?, ?)", curve_rows)
        return len(rows)

    # -- reading ------------------------------------------------------------------------------

    def done_keys(self, keys: Iterable[str]) -> set[str]:
        """The subset of ``keys`` already finished (status 'ok'); error rows are not finished."""
        out: set[str] = set()
        for chunk in _chunks(list(keys), 500):
            q = f"SELECT run_key FROM runs WHERE status='ok' AND run_key IN ({','.join('?' * len(chunk))})"
            out.update(k for (k,) in self.conn.execute(q, chunk))
        return out

    def experiments(self) -> list[dict[str, Any]]:
        cur = self.conn.execute("SELECT name, config_hash, source, origin, first_run, last_run, notes, "
                                "world_hashes FROM experiments ORDER BY last_run DESC")
        cols = [d[0] for d in cur.description]
        out = [dict(zip(cols, row)) for row in cur]
        for e in out:
            e["notes"] = json.loads(e["notes"]) if e["notes"] else []
            e["world_hashes"] = json.loads(e["world_hashes"]) if e["world_hashes"] else {}
        return out

    def experiment(self, name: str) -> dict[str, Any] | None:
        return next((e for e in self.experiments() if e["name"] == name), None)

    def runs(self, keys: Iterable[str] | None = None, *, experiment: str | None = None,
             trajectories: bool = False) -> list[dict[str, Any]]:
        """Run rows as dicts (JSON columns decoded; the trajectory decoded when asked)."""
        cols = [c for c in _RUN_COLUMNS if trajectories or c != "trajectory"]
        sel = f"SELECT {', '.join(cols)} FROM runs"
        rows: list[tuple[Any, ...]] = []
        if keys is not None:
            for chunk in _chunks(list(keys), 500):
                rows += self.conn.execute(f"{sel} WHERE run_key IN ({','.join('?' * len(chunk))})", chunk).fetchall()
        elif experiment is not None:
            rows = self.conn.execute(f"{sel} WHERE experiment = ?", (experiment,)).fetchall()
        else:
            rows = self.conn.execute(sel).fetchall()
        out = []
        for row in rows:
            d = dict(zip(cols, row))
            for c in ("params", "budget", "stats", "versions"):
                d[c] = json.loads(d[c]) if d[c] else {}
            if trajectories:
                d["trajectory"] = decode_trajectory(d["trajectory"])
            out.append(d)
        out.sort(key=lambda d: (d["label"] or "", d["world"] or "", d["seed"]))
        return out

    def curve_rows(self, keys: Iterable[str]) -> Iterator[tuple[str, int, int, bytes]]:
        """Schema-2 ``curves`` rows (key, episodes, successes, blob) of ``keys`` that have a curve; a
        schema-1 store opened read-only is packed on the fly, exactly as :func:`migrate` packs it."""
        for chunk in _chunks(list(keys), 500):
            marks = ",".join("?" * len(chunk))
            if self.version == 1:
                q = (f"SELECT run_key, episode, ret, success, steps, epsilon FROM curves "
                     f"WHERE run_key IN ({marks}) ORDER BY run_key, episode")
                yield from _pack_v1_rows(self.conn.execute(q, chunk))
            else:
                yield from self.conn.execute(f"SELECT run_key, episodes, successes, data FROM curves "
                                             f"WHERE run_key IN ({marks})", chunk)

    def curves(self, keys: Iterable[str]) -> dict[str, dict[str, np.ndarray]]:
        """Learning curves by run key: float arrays over episodes, ``return``, ``success``, ``steps``,
        ``epsilon`` and whatever other columns the trainer recorded (NaN where a value is missing)."""
        return {k: curve_codec.decode(blob) for k, _n, _s, blob in self.curve_rows(keys)}

    def success_counts(self, keys: Iterable[str]) -> dict[str, tuple[int, int]]:
        """(training episodes that ended at the goal, episodes) by run key, read from the curve rows'
        totals (the reports need only these, not the whole curves)."""
        if self.version == 1:
            return {k: (s, n) for k, n, s, _b in self.curve_rows(keys)}
        out: dict[str, tuple[int, int]] = {}
        for chunk in _chunks(list(keys), 500):
            q = f"SELECT run_key, successes, episodes FROM curves WHERE run_key IN ({','.join('?' * len(chunk))})"
            out.update((k, (int(n), int(e))) for k, n, e in self.conn.execute(q, chunk))
        return out

    def size_info(self) -> dict[str, int]:
        """File size (bytes, with the WAL), run rows, curve rows and packed curve bytes."""
        wal = self.path.with_name(self.path.name + "-wal")
        size = self.path.stat().st_size + (wal.stat().st_size if wal.exists() else 0)
        runs = self.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        if self.version == 1:
            curves, curve_bytes = self.conn.execute("SELECT COUNT(DISTINCT run_key), 0 FROM curves").fetchone()
        else:
            curves, curve_bytes = self.conn.execute("SELECT COUNT(*), COALESCE(SUM(LENGTH(data)), 0) "
                                                    "FROM curves").fetchone()
        return {"file_bytes": size, "runs": int(runs), "curves": int(curves), "curve_bytes": int(curve_bytes)}

    def integrity_ok(self) -> bool:
        return self.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"

    # -- export -------------------------------------------------------------------------------

    def export_csv(self, path: str | os.PathLike[str], keys: Iterable[str] | None = None,
                   experiment: str | None = None) -> int:
        """Every run column except the trajectory, one row a run; JSON columns as JSON text."""
        rows = self.runs(keys, experiment=experiment)
        cols = [c for c in _RUN_COLUMNS if c != "trajectory"]
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        with p.open("w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for r in rows:
                w.writerow([json.dumps(r[c], sort_keys=True) if isinstance(r[c], dict) else
                            ("" if r[c] is None else r[c]) for c in cols])
        return len(rows)

    def export_planner_arena(self, path: str | os.PathLike[str], keys: Iterable[str] | None = None,
                             experiment: str | None = None) -> int:
        """Write the runs to a new SQLite file in OMPL's benchmark database schema (Planner Arena)."""
        rows = [r for r in self.runs(keys, experiment=experiment) if r["status"] in ("ok", "error")]
        exp = self.experiment(experiment) if experiment else None
        return write_planner_arena(path, rows, experiment or "trapbench", exp["source"] if exp else "")


def _chunks(xs: list[Any], n: int) -> Iterator[list[Any]]:
    for i in range(0, len(xs), n):
        yield xs[i:i + n]


# --------------------------------------------------------------------------------------------
# OMPL Planner Arena schema

#: OMPL's ompl::base::PlannerStatus values, in order (the ``status`` enum of a benchmark log).
OMPL_STATUS = ("Unknown status", "Invalid start", "Invalid goal", "Unrecognized goal type", "Timeout",
               "Approximate solution", "Exact solution", "Crash", "Abort", "Infeasible")
_OUTCOMES = ("reached", "trapped", "crashed", "failed", "error")
#: How a trapbench outcome maps to an OMPL status: reached = exact, trapped = approximate (a partial
#: path), failed = timeout, crashed (a collision) = unknown, error (the planner raised) = crash.
_STATUS_OF = {"reached": 6, "trapped": 5, "failed": 4, "crashed": 0, "error": 7}


def write_planner_arena(path: str | os.PathLike[str], rows: list[dict[str, Any]], name: str, setup: str) -> int:
    """Runs in OMPL's benchmark database schema, as ``ompl_benchmark_statistics.py`` writes it.

    Tables ``experiments``, ``plannerConfigs``, ``enums``, ``runs`` (fixed columns plus one
    column per run property) and ``progress`` (empty). One experiment per world (named
    ``NAME:world``), one planner configuration per report label. Run properties: ``time``,
    ``memory``, ``solved``, ``approximate_solution``, ``correct_solution``, ``status`` (OMPL's
    enum), ``solution_length``, ``solution_segments``, ``optimality_ratio``, ``outcome``
    (trapbench's enum) and ``seed``.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if p.exists():
        p.unlink()
    env = environment()
    conn = sqlite3.connect(p)
    try:
        with conn:
            conn.executescript("""
            CREATE TABLE experiments (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512), totaltime REAL,
                timelimit REAL, memorylimit REAL, runcount INTEGER, version VARCHAR(128), hostname VARCHAR(1024),
                cpuinfo TEXT, date DATETIME, seed VARCHAR(24), setup TEXT);
            CREATE TABLE plannerConfigs (id INTEGER PRIMARY KEY AUTOINCREMENT, name VARCHAR(512) NOT NULL,
                settings TEXT);
            CREATE TABLE enums (name VARCHAR(512), value INTEGER, description TEXT, PRIMARY KEY (name, value));
            CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, experimentid INTEGER, plannerid INTEGER,
                time REAL, memory REAL, solved BOOLEAN, approximate_solution BOOLEAN, correct_solution BOOLEAN,
                status ENUM, solution_length REAL, solution_segments INTEGER, optimality_ratio REAL,
                outcome ENUM, seed INTEGER,
                FOREIGN KEY (experimentid) REFERENCES experiments(id) ON DELETE CASCADE,
                FOREIGN KEY (plannerid) REFERENCES plannerConfigs(id) ON DELETE CASCADE);
            CREATE TABLE progress (runid INTEGER, time REAL, PRIMARY KEY (runid, time),
                FOREIGN KEY (runid) REFERENCES runs(id) ON DELETE CASCADE);
            """)
            conn.executemany("INSERT INTO enums VALUES ('status', ?, ?)", list(enumerate(OMPL_STATUS)))
            conn.executemany("INSERT INTO enums VALUES ('outcome', ?, ?)", list(enumerate(_OUTCOMES)))
            exp_ids: dict[str, int] = {}
            planner_ids: dict[str, int] = {}
            date = time.strftime("%Y-%m-%d %H:%M:%S")
            for world in sorted({r["world"] for r in rows}):
                wr = [r for r in rows if r["world"] == world]
                per = {}
                for r in wr:
                    per[r["label"]] = per.get(r["label"], 0) + 1
                limits = [r["budget"].get("time_s") for r in wr if r["budget"].get("time_s")]
                cur = conn.execute(
                    "INSERT INTO experiments (name, totaltime, timelimit, memorylimit, runcount, version, hostname, "
                    "cpuinfo, date, seed, setup) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (f"{name}:{world}", sum((r["wall_s"] or 0.0) for r in wr), max(limits) if limits else 0.0, 0.0,
                     max(per.values()), f"trapbench {env['versions'].get('trapbench') or '0.0.0'}", env["host"],
                     env["cpu"], date, "0", setup))
                exp_ids[world] = int(cur.lastrowid)
            for label in sorted({r["label"] for r in rows}):
                r0 = next(r for r in rows if r["label"] == label)
                settings = json.dumps({"planner": r0["planner"], "params": r0["params"], "budget": r0["budget"]},
                                      sort_keys=True)
                cur = conn.execute("INSERT INTO plannerConfigs (name, settings) VALUES (?, ?)",
                                   ("geometric_" + "".join(ch if ch.isalnum() else "_" for ch in label), settings))
                planner_ids[label] = int(cur.lastrowid)
            out = []
            for r in rows:
                oc = "error" if r["status"] == "error" else (r["outcome"] or "failed")
                solved = oc == "reached"
                out.append((exp_ids[r["world"]], planner_ids[r["label"]], r["time_s"], 0.0, int(solved),
                            int(oc == "trapped"), int(solved), _STATUS_OF[oc],
                            r["length_m"] if r["length_m"] is not None else None,
                            r["stats"].get("segments") if isinstance(r["stats"], dict) else None,
                            r["optimality_ratio"], _OUTCOMES.index(oc), r["seed"]))
            conn.executemany(
                "INSERT INTO runs (experimentid, plannerid, time, memory, solved, approximate_solution, "
                "correct_solution, status, solution_length, solution_segments, optimality_ratio, outcome, seed) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", out)
    finally:
        conn.close()
    return len(rows)
