"""Size and speed of the compact results store (schema 2).

Prints, for the given stores: bytes per training episode of each curve column (traditional and
cumulative rewards apart), the bytes one 300-episode agent run adds (curve blob + run row), the
codec's encode/decode time against plain float64 + zlib measured in the same run, and the time of
``store info`` and of merging all the given stores into a fresh one.

    python benchmarks/store.py --stores results/table6.db results/classical-vs-learned.db ...
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
import zlib
from pathlib import Path

import numpy as np

from evaluation import curve_codec
from evaluation.store import Store
from evaluation.store_merge import info, merge


def column_bytes(stores: list[str], sample: int) -> None:
    """Per-column packed bytes per episode, by reward model, over up to ``sample`` curves a store."""
    per: dict[tuple[str, str], list[int]] = {}
    episodes: dict[str, int] = {}
    for path in stores:
        with Store(path, read_only=True) as s:
            q = ("SELECT r.params, c.data FROM curves c JOIN runs r ON r.run_key = c.run_key "
                 "ORDER BY c.run_key LIMIT ?")
            for params, blob in s.conn.execute(q, (sample,)):
                model = str(json.loads(params).get("reward", "traditional"))
                cols = curve_codec.decode(blob)
                n = len(next(iter(cols.values())))
                episodes[model] = episodes.get(model, 0) + n
                for name, v in cols.items():
                    per.setdefault((model, name), []).append(len(curve_codec.encode({name: v})) - 10 - len(name))
    print("packed bytes per episode, by reward model and column:")
    for (model, name), sizes in sorted(per.items()):
        print(f"  {model:12s} {name:8s} {sum(sizes) / episodes[model]:6.2f}")


def run_bytes(stores: list[str]) -> None:
    for path in stores:
        with Store(path, read_only=True) as s:
            n, curve, row = s.conn.execute(
                "SELECT COUNT(*), AVG(LENGTH(c.data) * 300.0 / c.episodes), "
                "AVG(LENGTH(r.params) + LENGTH(r.stats) + LENGTH(r.versions) + COALESCE(LENGTH(r.trajectory), 0) + 200)"
                " FROM curves c JOIN runs r ON r.run_key = c.run_key").fetchone()
            if n:
                print(f"  {Path(path).name}: {n} agent runs, per 300-episode run: curve {curve / 1e3:.2f} KB "
                      f"+ run row about {row / 1e3:.2f} KB")


def codec_speed(stores: list[str], repeat: int) -> None:
    with Store(stores[0], read_only=True) as s:
        blobs = [b for (b,) in s.conn.execute("SELECT data FROM curves WHERE episodes = 300 LIMIT 200")]
    if not blobs:
        return
    curves = [curve_codec.decode(b) for b in blobs]
    t = time.perf_counter()
    for _ in range(repeat):
        packed = [curve_codec.encode(c) for c in curves]
    enc = (time.perf_counter() - t) / repeat / len(curves)
    t = time.perf_counter()
    for _ in range(repeat):
        for b in packed:
            curve_codec.decode(b)
    dec = (time.perf_counter() - t) / repeat / len(curves)
    t = time.perf_counter()
    for _ in range(repeat):
        plain = [zlib.compress(np.stack(list(c.values())).tobytes(), 6) for c in curves]
    ref = (time.perf_counter() - t) / repeat / len(curves)
    size, ref_size = sum(map(len, packed)), sum(map(len, plain))
    print(f"codec, 300-episode curves: encode {enc * 1e3:.2f} ms, decode {dec * 1e6:.0f} µs; "
          f"plain float64 + zlib encode {ref * 1e3:.2f} ms and {ref_size / size:.2f}x the size")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stores", nargs="+", required=True)
    ap.add_argument("--sample", type=int, default=2000, help="curves a store for the column table")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    total = sum(Path(p).stat().st_size for p in a.stores)
    print(f"{len(a.stores)} stores, {total / 1e6:.1f} MB")
    column_bytes(a.stores, a.sample)
    run_bytes(a.stores)
    codec_speed(a.stores, a.repeat)
    t = time.perf_counter()
    for p in a.stores:
        info(p)
    print(f"store info, all stores: {time.perf_counter() - t:.2f} s")
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        s = merge(Path(d) / "all.db", a.stores)
        print(f"merge of all stores into a new one: {time.perf_counter() - t:.2f} s ({s.added} runs, "
              f"{(Path(d) / 'all.db').stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
