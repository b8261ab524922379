"""Combining results stores made on different machines, and what a store holds.

``merge`` copies runs by run key into one output store, in one transaction: an identical duplicate
is skipped (timing, host, provenance and the producing experiment's name may differ), an error
row gives way to an ``ok`` row, and a run key whose *results* differ (outcome, lengths,
trajectory bytes, training counts or the learning curve) is an error naming the run, with nothing
written. An experiment defined in two stores must be defined alike, compared as parsed TOML as the
runner compares it (a comment is not a change; the text of its later run is kept). Merging the same
inputs twice changes nothing. Inputs are opened read-only (a schema-1
input is read as it is, not migrated), so a merge never modifies them.
"""
from __future__ import annotations

import fnmatch
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from worldgen.errors import FileFormatError, TrapbenchError

from . import curve_codec
from .experiment import same_definition
from .planned import planned_runs
from .store import _RUN_COLUMNS, Store

#: Columns that must agree for two rows of one run key to be the same result.
RESULT_COLUMNS = ("world", "world_hash", "kind", "planner", "params", "budget", "seed", "status", "outcome",
                  "claimed_outcome", "reason", "length_m", "optimum_m", "optimality_ratio", "train_episodes",
                  "env_steps", "episodes_to_converge", "trajectory")


class MergeConflict(TrapbenchError):
    """Two stores hold different results (or experiment definitions) under one key."""


@dataclass
class MergeSummary:
    experiments: list[str] = field(default_factory=list)
    added: int = 0
    replaced_errors: int = 0
    identical: int = 0
    kept_ok_over_error: int = 0


def _raw_runs(store: Store, keys: list[str] | None) -> dict[str, tuple[Any, ...]]:
    sel = f"SELECT {', '.join(_RUN_COLUMNS)} FROM runs"
    if keys is None:
        return {r[0]: r for r in store.conn.execute(sel)}
    out: dict[str, tuple[Any, ...]] = {}
    for i in range(0, len(keys), 500):
        chunk = keys[i:i + 500]
        out.update((r[0], r) for r in store.conn.execute(f"{sel} WHERE run_key IN ({','.join('?' * len(chunk))})",
                                                          chunk))
    return out


def _same_result(a: tuple[Any, ...], b: tuple[Any, ...]) -> list[str]:
    """The result columns in which two run rows differ."""
    idx = {c: i for i, c in enumerate(_RUN_COLUMNS)}
    return [c for c in RESULT_COLUMNS if a[idx[c]] != b[idx[c]]]


def _same_curve(a: bytes | None, b: bytes | None) -> bool:
    if a is None or b is None:
        return a is b
    da, db = curve_codec.decode(a), curve_codec.decode(b)
    return da.keys() == db.keys() and all(np.array_equal(da[k].view(np.uint64), db[k].view(np.uint64)) for k in da)


def _selected_keys(src: Store, names: list[str]) -> list[str]:
    keys: list[str] = []
    for name in names:
        keys += [p.key for p in planned_runs(src, name)[1] if p.key]
    return list(dict.fromkeys(keys))


def merge(out_path: str | os.PathLike[str], inputs: list[str | os.PathLike[str]],
          experiment: str | None = None) -> MergeSummary:
    """Merge ``inputs`` into the store at ``out_path`` (created if missing). With ``experiment``
    (an fnmatch pattern), only the matching experiments and the runs their configs expand to."""
    out_p = Path(out_path).resolve()
    for p in inputs:
        if Path(p).resolve() == out_p:
            raise FileFormatError(p, None, "an input of a merge cannot be its output")
    sources = [Store(p, read_only=True) for p in inputs]
    summary = MergeSummary()
    try:
        with Store(out_path) as out:
            with out.conn:
                for src in sources:
                    _merge_one(out, src, experiment, summary)
    finally:
        for s in sources:
            s.close()
    return summary


def _merge_one(out: Store, src: Store, pattern: str | None, summary: MergeSummary) -> None:
    exps = [e for e in src.experiments() if pattern is None or fnmatch.fnmatchcase(e["name"], pattern)]
    if pattern is not None and not exps:
        raise FileFormatError(src.path, None, f"no experiment matches {pattern!r}")
    for e in exps:
        mine = out.experiment(e["name"])
        if mine is not None and not same_definition(e["source"], e["config_hash"], mine["source"],
                                                    mine["config_hash"]):
            raise MergeConflict(f"experiment {e['name']!r} differs between {src.path} and {out.path} "
                                f"(config {e['config_hash']} vs {mine['config_hash']}); nothing merged")
        later = e if mine is None or (e["last_run"] or 0) >= (mine["last_run"] or 0) else mine
        first = min(x["first_run"] for x in (e, mine) if x is not None)
        out.conn.execute(
            "INSERT OR REPLACE INTO experiments VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (e["name"], later["config_hash"], later["source"], later["origin"], first, later["last_run"],
             json.dumps(later["notes"]), json.dumps(later["world_hashes"], sort_keys=True)))
        if e["name"] not in summary.experiments:
            summary.experiments.append(e["name"])
    keys = None if pattern is None else _selected_keys(src, [e["name"] for e in exps])
    theirs = _raw_runs(src, keys)
    ours = _raw_runs(out, list(theirs))
    their_curves = {r[0]: r for r in src.curve_rows(theirs)}
    our_curves = {r[0]: r for r in out.curve_rows(ours)}
    status = _RUN_COLUMNS.index("status")
    write: list[tuple[Any, ...]] = []
    for key, row in theirs.items():
        old = ours.get(key)
        if old is not None:
            if old[status] == "ok" and row[status] != "ok":
                summary.kept_ok_over_error += 1
                continue
            if not (old[status] != "ok" and row[status] == "ok"):
                diff = _same_result(old, row)
                if not diff and not _same_curve((our_curves.get(key) or (None,) * 4)[3],
                                                (their_curves.get(key) or (None,) * 4)[3]):
                    diff = ["curve"]
                if diff:
                    label, world, seed = (row[_RUN_COLUMNS.index(c)] for c in ("label", "world", "seed"))
                    raise MergeConflict(f"run {key} ({label} on {world}, seed {seed}) differs between "
                                        f"{src.path} and {out.path} in {', '.join(diff)}; nothing merged")
                summary.identical += 1
                continue
            summary.replaced_errors += 1
        else:
            summary.added += 1
        write.append(row)
    out.conn.executemany(f"INSERT OR REPLACE INTO runs ({', '.join(_RUN_COLUMNS)}) VALUES "
                         f"({', '.join('?' * len(_RUN_COLUMNS))})", write)
    written = [(r[0],) for r in write]
    out.conn.executemany("DELETE FROM curves WHERE run_key = ?", written)
    out.conn.executemany("INSERT INTO curves VALUES (?, ?, ?, ?)",
                         [their_curves[k] for (k,) in written if k in their_curves])


def info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Per experiment: runs planned, stored ok, stored as errors, missing; the file's size, its packed
    curve bytes, and the runs that no stored experiment expands to."""
    with Store(path, read_only=True) as store:
        rows = {k: st for k, st in store.conn.execute("SELECT run_key, status FROM runs")}
        covered: set[str] = set()
        exps = []
        for e in sorted(store.experiments(), key=lambda e: e["name"]):
            planned = planned_runs(store, e["name"])[1]
            keys = [p.key for p in planned if p.key]
            covered.update(keys)
            ok = sum(1 for k in keys if rows.get(k) == "ok")
            err = sum(1 for k in keys if rows.get(k) not in (None, "ok"))
            exps.append({"name": e["name"], "origin": e["origin"], "planned": len(planned), "ok": ok,
                         "error": err, "missing": len(planned) - ok - err})
        sizes = store.size_info()
        return {"path": str(path), "schema_version": store.version, **sizes, "experiments": exps,
                "unplanned_runs": sum(1 for k in rows if k not in covered)}
