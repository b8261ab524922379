"""Run an experiment's cells on a local process pool and write every result to the store.

- ``jobs`` worker processes (default: the cores this process may use), each limited to one
  torch/BLAS thread; ``jobs = 1`` runs the cells in this process.
- Results do not depend on ``jobs`` or on scheduling: every run's seed comes from the
  experiment, and every run (or, for a learned cell, every agent) is independent of the others.
- Resumable: runs already in the store (status ``ok``) are skipped, so rerunning an interrupted
  experiment completes exactly the rest. Error rows are retried.
- The main process is the only writer; each finished cell is one transaction, so killing the
  run loses at most the cells in flight (see :mod:`evaluation.store`).
- A failing cell is recorded with its error and the others go on; a worker process that dies
  (a crash in native code) breaks the pool: the cells that were pending in it are rerun one at a
  time in fresh one-worker pools, so only the cell that kills its worker is recorded as an error.
"""
from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from worldgen.errors import ParameterError

from . import harness
from .experiment import Cell, Experiment, import_plugins, validate
from .store import Store, environment


@dataclass
class RunSummary:
    """What a call of :func:`run_experiment` did."""

    experiment: str
    total_runs: int
    skipped_runs: int           # already in the store
    done_runs: int = 0          # finished now (status ok)
    error_runs: int = 0
    cells: int = 0              # cells with work to do
    failed_cells: int = 0
    elapsed_s: float = 0.0
    errors: list[str] = field(default_factory=list)   # first few errors, "cell: message"
    notices: list[str] = field(default_factory=list)  # skipped optional entries


def default_jobs() -> int:
    """The number of cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def pending_work(exp: Experiment, store: Store) -> tuple[list[tuple[Cell, tuple[int, ...]]], int]:
    """The (cell, seeds still to run) pairs of a validated experiment, and the number of runs already done.

    A learned cell is all or nothing: its agents train together and an agent's result depends (by
    float rounding) on the batch it trained in, so a partly stored cell is retrained whole."""
    cells = exp.cells()
    done = store.done_keys(c.run_key(s) for c in cells for s in c.seeds)
    work, skipped = [], 0
    for c in cells:
        todo = tuple(s for s in c.seeds if c.run_key(s) not in done)
        if todo and c.entry.kind == "agent":
            todo = c.seeds
        skipped += len(c.seeds) - len(todo)
        if todo:
            work.append((c, todo))
    return work, skipped


def _init_worker(plugins: tuple[str, ...]) -> None:
    harness.limit_threads()
    import_plugins(plugins)


def _work(cell: Cell, seeds: tuple[int, ...]) -> list[harness.RunRecord]:
    return harness.run_cell(cell, seeds)


def run_experiment(exp: Experiment, store: Store, *, jobs: int | None = None, show_progress: bool = True,
                   console: Console | None = None) -> RunSummary:
    """Validate ``exp`` (if not yet), run what the store lacks, write each cell's runs as it finishes."""
    if not exp.world_hashes:
        validate(exp)
    jobs = default_jobs() if jobs is None else int(jobs)
    if jobs < 1:
        raise ParameterError(f"--jobs must be at least 1, got {jobs}")
    t0 = time.perf_counter()
    env = environment()
    store.put_experiment(exp.name, exp.config_hash, exp.source, exp.path, exp.skipped, exp.world_hashes)
    work, skipped = pending_work(exp, store)
    summary = RunSummary(exp.name, exp.n_runs(), skipped, cells=len(work), notices=list(exp.skipped))
    cfg_hashes = {c.run_key(s): c.entry.config_hash() for c, seeds in work for s in seeds}

    def record(cell: Cell, recs: list[harness.RunRecord]) -> None:
        store.put_runs(recs, exp.name, cfg_hashes, env)
        errs = [r for r in recs if r.status != "ok"]
        summary.done_runs += len(recs) - len(errs)
        summary.error_runs += len(errs)
        if errs:
            summary.failed_cells += 1
            if len(summary.errors) < 10:
                summary.errors.append(f"{cell.title}: {(errs[0].error or '').strip().splitlines()[-1]}")

    console = console or Console(stderr=True)
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("cells · {task.fields[running]} running · {task.fields[failed]} failed"),
                        TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                        console=console, disable=not show_progress, transient=False)
    with progress:
        task = progress.add_task(exp.name, total=len(work), running=0, failed=0)

        def advance(running: int) -> None:
            progress.update(task, advance=1, running=running, failed=summary.failed_cells)

        if jobs == 1 or len(work) <= 1:
            if jobs == 1:
                harness.limit_threads()
            for cell, seeds in work:
                progress.update(task, running=1)
                record(cell, harness.run_cell(cell, seeds))
                advance(0)
        else:
            _run_pool(work, jobs, exp, record, advance, progress, task)
    summary.elapsed_s = time.perf_counter() - t0
    return summary


def _run_pool(work: list[tuple[Cell, tuple[int, ...]]], jobs: int, exp: Experiment, record: Any, advance: Any,
              progress: Progress, task: Any) -> None:
    ctx = multiprocessing.get_context("spawn")  # no fork of a process that may hold torch/OMPL threads
    queue = list(work)
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(queue)), mp_context=ctx,
                               initializer=_init_worker, initargs=(exp.plugins,))
    futures: dict[Future[list[harness.RunRecord]], int] = {}
    try:
        for i, (cell, seeds) in enumerate(queue):
            futures[pool.submit(_work, cell, seeds)] = i
        broken: list[int] = []
        pending = set(futures)
        while pending:
            finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            running = sum(1 for f in pending if f.running())
            for f in finished:
                i = futures[f]
                cell, seeds = queue[i]
                try:
                    recs = f.result()
                except BrokenProcessPool:
                    broken.append(i)
                    continue
                except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be unpickled
                    recs = [harness._error(harness._record(cell, s), exc) for s in seeds]
                record(cell, recs)
                advance(running)
            if not finished:
                progress.update(task, running=running)
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        for p in list(getattr(pool, "_processes", {}).values()):
            p.kill()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    # A dead worker breaks the whole pool and every cell pending in it; rerun those cells one at
    # a time, each in a fresh one-worker pool, so that only the cell that kills its worker fails.
    for i in sorted(broken):
        cell, seeds = queue[i]
        record(cell, _run_isolated(cell, seeds, ctx, exp.plugins))
        advance(0)


def _run_isolated(cell: Cell, seeds: tuple[int, ...], ctx: Any, plugins: tuple[str, ...]) -> list[harness.RunRecord]:
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_init_worker, initargs=(plugins,)) as pool:
        try:
            return pool.submit(_work, cell, seeds).result()
        except BrokenProcessPool:
            err: BaseException = RuntimeError("the worker process died while running this cell "
                                              "(a crash in native code, or killed)")
        except Exception as exc:  # noqa: BLE001
            err = exc
    return [harness._error(harness._record(cell, s), err) for s in seeds]
