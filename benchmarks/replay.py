"""Sequence-replay sampling (learned/ddpg/replay.py): its flat gathers against the plain (rows, slots)
fancy-indexing reference (learned/ddpg/reference.py ``ref_sample``), in the same run, on a replay
filled as a table6 cell's late in training (50 agents, ``--slots`` stored transitions each, the
`cpu` preset's 100 single transitions per update, or windows). Checks that both give the same batch
and prints milliseconds per sample and the ratio.

    python benchmarks/replay.py [--agents 50] [--slots 60000] [--batch 100] [--window 1] [--repeat 3]
"""
from __future__ import annotations

import argparse
import time
from dataclasses import fields

import numpy as np

from learned.ddpg.reference import ref_sample
from learned.ddpg.replay import SequenceBatch, SequenceReplay


def filled(agents: int, slots: int, obs_dim: int, seed: int = 0) -> SequenceReplay:
    """A replay of ``slots`` transitions per agent in episodes of about 100 steps (random contents)."""
    rng = np.random.default_rng(seed)
    r = SequenceReplay(agents, 100_000, obs_dim)
    for _ in range(slots):
        done = rng.random(agents) < 0.01
        r.add(rng.random((agents, obs_dim), dtype=np.float32), rng.random((agents, 2), dtype=np.float32),
              rng.random(agents, dtype=np.float32), done & (rng.random(agents) < 0.5), done,
              rng.random((agents, obs_dim), dtype=np.float32))
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=50)
    ap.add_argument("--slots", type=int, default=60_000)
    ap.add_argument("--obs-dim", type=int, default=40)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--window", type=int, default=1)
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    r = filled(args.agents, args.slots, args.obs_dim)
    rng = np.random.default_rng(1)
    u = rng.random((args.agents, args.batch))
    samplers = {"fancy indexing (reference)": lambda d: ref_sample(r, d, "window", args.window),
                "flat gathers (SequenceReplay.sample)": lambda d: r.sample(d, "window", args.window)}
    got, want = (fn(u) for fn in samplers.values())
    same = all(np.array_equal(getattr(got, f.name), getattr(want, f.name)) for f in fields(SequenceBatch))
    print(f"{args.agents} agents x {r.size.min()}-{r.size.max()} stored slots, {args.batch} sequences of "
          f"{args.window} per sample; same batch as the reference: {same}")
    best: dict[str, float] = {}
    for rep in range(args.repeat):
        for name, fn in samplers.items():
            draws = [rng.random((args.agents, args.batch)) for _ in range(args.calls)]
            t = time.perf_counter()
            for d in draws:
                fn(d)
            ms = (time.perf_counter() - t) / args.calls * 1e3
            best[name] = min(best.get(name, np.inf), ms)
            print(f"  repeat {rep}: {name}: {ms:.3f} ms per sample")
    ref, fast = best.values()
    print(f"best of {args.repeat}: reference {ref:.3f} ms, SequenceReplay.sample {fast:.3f} ms, {ref / fast:.2f}x")


if __name__ == "__main__":
    main()
