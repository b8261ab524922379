"""The Dask executor's costs: an 8-cell learned experiment on 1 versus 2 LocalCluster workers, and
the per-cell scheduling overhead.

    python benchmarks/dask_executor.py [--episodes 60] [--agents 2] [--cells 40]

1. Speedup: 8 small DQN cells (8 trap worlds, ``--agents`` agents of ``--episodes`` episodes each)
   on 1 and on 2 workers (target >= 1.7x). On a shared, loaded machine two workers may not get
   two cores, so it also prints how many cells ran at once (from the cells' start and finish
   times: peak and mean) and the mean per-cell time on each: a speedup below target with cells
   that ran together but each took longer means the cores were busy elsewhere.
2. Overhead: ``--cells`` trivial A* cells on one Dask worker against the same cells in one
   process (:class:`evaluation.executors.InProcess`), both minus their one-cell run (start-up),
   per cell (target <= 1 s). Also the idle gap between consecutive cells on the worker.

Stores go to a temporary folder. Figures are upper bounds on a loaded machine.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from evaluation.experiment import parse_experiment, validate  # noqa: E402
from evaluation.runner import run_experiment  # noqa: E402
from evaluation.store import Store  # noqa: E402

WORLDS = [f"trap:size=12,traps=1,walls=1,seed={s}" for s in range(8)]


def learned_exp(episodes: int, agents: int) -> str:
    worlds = ", ".join(f'"{w}"' for w in WORLDS)
    return (f'name = "bench-dask"\nworlds = [{worlds}]\n[[agent]]\nalgo = "dqn"\nagents = {agents}\nseed = 1000\n'
            f'config = {{ reward = "cumulative", reading = "potential", episodes = {episodes} }}\n')


def trivial_exp(cells: int) -> str:
    return (f'name = "bench-overhead"\nworlds = ["trap:size=12,traps=0,walls=0"]\nchunk = 1\n'
            f'[[planner]]\nname = "astar"\nseeds = {cells}\n')


def timed_run(text: str, db: Path, executor: str, jobs: int) -> tuple[float, list[dict]]:
    exp = validate(parse_experiment(text, "bench"))
    with Store(db) as store:
        t0 = time.perf_counter()
        summary = run_experiment(exp, store, jobs=jobs, executor=executor, show_progress=False)
        wall = time.perf_counter() - t0
        assert summary.error_runs == 0, summary.errors
        return wall, store.runs(trajectories=True)


def cell_spans(rows: list[dict], by: str = "cell_key") -> list[tuple[float, float]]:
    """(start, end) of each cell: its first run's start to its last run's finish (``by="run_key"``
    for cells of one run each: a cell key is shared by every chunk of an entry on a world)."""
    spans: dict[str, list[float]] = {}
    for r in rows:
        s = spans.setdefault(r[by], [r["started_at"], r["finished_at"]])
        s[0], s[1] = min(s[0], r["started_at"]), max(s[1], r["finished_at"])
    return sorted((a, b) for a, b in spans.values())


def concurrency(spans: list[tuple[float, float]]) -> tuple[int, float]:
    """Peak number of cells running at once, and the mean (total cell time / span of the run)."""
    events = sorted([(a, 1) for a, _ in spans] + [(b, -1) for _, b in spans], key=lambda e: (e[0], e[1]))
    peak = cur = 0
    for _, d in events:
        cur += d
        peak = max(peak, cur)
    busy = sum(b - a for a, b in spans)
    return peak, busy / (max(b for _, b in spans) - min(a for a, _ in spans))


def best_split(durations: list[float], workers: int = 2) -> float:
    """The shortest makespan of these cell durations on ``workers`` workers (exhaustive over the
    assignments: cells are few), i.e. the wall time of a perfect scheduler with no overhead."""
    best = float("inf")
    n = len(durations)
    for code in range(workers ** max(0, n - 1)):   # the first cell on worker 0 (symmetry)
        loads = [0.0] * workers
        loads[0] = durations[0] if n else 0.0
        for d in durations[1:]:
            code, w = divmod(code, workers)
            loads[w] += d
        best = min(best, max(loads))
    return best


def same_results(a: list[dict], b: list[dict]) -> bool:
    keep = ("run_key", "status", "outcome", "length_m", "episodes_to_converge")
    pick = lambda rows: sorted((tuple(r[k] for k in keep), np.asarray(r["trajectory"]).tobytes()) for r in rows)  # noqa: E731
    return pick(a) == pick(b)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--agents", type=int, default=2)
    ap.add_argument("--cells", type=int, default=40)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-dask-"))

    text = learned_exp(args.episodes, args.agents)
    results = {}
    for jobs in (1, 2):
        wall, rows = timed_run(text, tmp / f"learned{jobs}.db", "dask", jobs)
        spans = cell_spans(rows)
        peak, mean = concurrency(spans)
        per_cell = sum(b - a for a, b in spans) / len(spans)
        results[jobs] = (wall, rows)
        print(f"8 DQN cells ({args.agents} agents x {args.episodes} episodes) on {jobs} Dask worker(s): "
              f"{wall:.1f} s; cells at once: peak {peak}, mean {mean:.2f}; per-cell time {per_cell:.1f} s")
    speedup = results[1][0] / results[2][0]
    print(f"speedup 2 vs 1 workers: {speedup:.2f}x (target >= 1.7x); "
          f"identical results: {same_results(results[1][1], results[2][1])}")
    one = [b - a for a, b in cell_spans(results[1][1])]
    ideal = sum(one) / best_split(one)
    print(f"cell times on 1 worker: {', '.join(f'{d:.1f}' for d in sorted(one))} s; a perfect 2-worker "
          f"schedule of them, without start-up or overhead, is {ideal:.2f}x faster, so the executor reaches "
          f"{speedup / ideal:.0%} of what these cells allow")

    walls = {}
    for executor in ("local", "dask"):   # local with jobs=1 is the in-process executor
        for n in (1, args.cells + 1):
            walls[executor, n] = timed_run(trivial_exp(n), tmp / f"trivial-{executor}-{n}.db", executor, 1)
    n = args.cells
    per = {e: (walls[e, n + 1][0] - walls[e, 1][0]) / n for e in ("local", "dask")}
    spans = cell_spans(walls["dask", n + 1][1], by="run_key")
    gaps = sorted(b[0] - a[1] for a, b in zip(spans, spans[1:]))
    print(f"{n} trivial A* cells: {per['local'] * 1e3:.1f} ms/cell in process, {per['dask'] * 1e3:.1f} ms/cell on "
          f"one Dask worker -> overhead {(per['dask'] - per['local']) * 1e3:.1f} ms/cell (target <= 1000 ms; a negative "
          f"figure is below this measurement's noise); "
          f"idle gap between cells on the worker: median {gaps[len(gaps) // 2] * 1e3:.1f} ms, "
          f"max {gaps[-1] * 1e3:.1f} ms; Dask start-up and shutdown: "
          f"{walls['dask', 1][0] - walls['local', 1][0]:.1f} s")


if __name__ == "__main__":
    main()
