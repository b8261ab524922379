"""Run an experiment's cells on an executor and write every result to the store.

- Executors (:mod:`evaluation.executors`): a local process pool of ``jobs`` workers (default:
  the cores this process may use; ``jobs = 1`` runs the cells in this process), or a Dask
  cluster (``executor="dask"``, :mod:`evaluation.dask_executor`). Every worker runs with one
  torch/BLAS thread.
- Results do not depend on the executor, on ``jobs`` or on scheduling: every run's seed comes
  from the experiment, and every run (or, for a learned cell, every agent) is independent of the others.
- Resumable: runs already in the store (status ``ok``) are skipped, so rerunning an interrupted
  experiment completes exactly the rest. Error rows are retried. A learned batch stopped midway
  resumes from its trainer's last checkpoint (``checkpointing``, :mod:`learned.checkpoint`), with
  the same bits as an uninterrupted run.
- The main process is the only writer; each finished cell is one transaction, so killing the
  run loses at most the cells in flight (see :mod:`evaluation.store`). An interrupt
  (``KeyboardInterrupt``) stops the workers first and keeps the cells already written.
- A failing cell is recorded with its error and the others go on; a cell whose worker process
  dies is retried a bounded number of times, then recorded as an error (see each executor).
- Runs are stored with the environment of the process that made them (a Dask worker's host and
  versions; the driver's for the local pool, which runs on the same machine).
"""
from __future__ import annotations

import os
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from . import harness
from .executors import make_executor
from .experiment import Cell, Experiment, validate
from .learned_types import Checkpointing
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


def pending_by_title(work: list[tuple[Cell, tuple[int, ...]]]) -> dict[str, tuple[int, int]]:
    """What :func:`pending_work` left, per entry and world in the experiment's order: (units, runs)."""
    out: dict[str, tuple[int, int]] = {}
    for cell, seeds in work:
        units, runs = out.get(cell.title, (0, 0))
        out[cell.title] = (units + 1, runs + len(seeds))
    return out


def cell_line(n: int, total: int, title: str, recs: list[harness.RunRecord], elapsed_s: float) -> str:
    """One plain line per stored cell, for a run whose progress goes to a file (a background run's log,
    where the live bar does not draw): when, how far, which cell, and its outcomes."""
    counts = Counter(r.outcome if r.status == "ok" else "error" for r in recs)
    outcomes = ", ".join(f"{counts[k]} {k}" for k in ("reached", "trapped", "crashed", "failed", "error") if counts[k])
    return (f"{time.strftime('%Y-%m-%d %H:%M:%S')} [{n}/{total} units, {elapsed_s / 60:.1f} min] {title}: "
            f"{len(recs)} runs ({outcomes or 'no outcome'})")


def run_experiment(exp: Experiment, store: Store, *, jobs: int | None = None, executor: str = "local",
                   scheduler: str | None = None, show_progress: bool = True, console: Console | None = None,
                   checkpointing: Checkpointing | None = None) -> RunSummary:
    """Validate ``exp`` (if not yet), run what the store lacks, write each cell's runs as it finishes.

    ``executor``: ``local`` (a process pool of ``jobs`` workers) or ``dask`` (a LocalCluster of
    ``jobs`` workers, or the Dask scheduler at ``scheduler``). ``checkpointing``: where learned
    batches save their trainers while they train, so a batch stopped midway resumes from its last
    save (``trapbench run`` puts them beside the store; None: no checkpoints)."""
    if not exp.world_hashes:
        validate(exp)
    jobs = default_jobs() if jobs is None else int(jobs)
    runner = make_executor(executor, jobs, scheduler, checkpointing)
    t0 = time.perf_counter()
    env = environment()
    store.put_experiment(exp.name, exp.config_hash, exp.source, exp.path, exp.skipped, exp.world_hashes)
    work, skipped = pending_work(exp, store)
    summary = RunSummary(exp.name, exp.n_runs(), skipped, cells=len(work), notices=list(exp.skipped))
    cfg_hashes = {c.run_key(s): c.entry.config_hash() for c, seeds in work for s in seeds}

    console = console or Console(stderr=True)
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("cells · {task.fields[running]} running · {task.fields[failed]} failed"),
                        TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                        console=console, disable=not show_progress, transient=False)
    with progress:
        task = progress.add_task(exp.name, total=len(work), running=0, failed=0)

        finished = [0]

        def done(i: int, recs: list[harness.RunRecord], worker_env: dict[str, Any] | None) -> None:
            cell = work[i][0]
            store.put_runs(recs, exp.name, cfg_hashes, worker_env or env)
            errs = [r for r in recs if r.status != "ok"]
            summary.done_runs += len(recs) - len(errs)
            summary.error_runs += len(errs)
            if errs:
                summary.failed_cells += 1
                if len(summary.errors) < 10:
                    summary.errors.append(f"{cell.title}: {(errs[0].error or '').strip().splitlines()[-1]}")
            progress.update(task, advance=1, failed=summary.failed_cells)
            finished[0] += 1
            if show_progress and not console.is_terminal:
                console.print(cell_line(finished[0], len(work), cell.title, recs, time.perf_counter() - t0),
                              highlight=False, soft_wrap=True)

        def running(n: int) -> None:
            progress.update(task, running=n)

        runner.run(work, exp.plugins, done, running)
        running(0)
    summary.elapsed_s = time.perf_counter() - t0
    return summary
