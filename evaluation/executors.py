"""Where an experiment's cells run: the executor interface and the two executors without extra packages.

An executor gets the cells with work to do and calls back, in the driver's main thread, as each
cell finishes (``done``) and now and then with the number of cells running (``running``); the
runner turns those calls into store writes and the progress display, so every executor writes
the store the same way. Executors:

- :class:`InProcess`: every cell in this process, one after the other (``--jobs 1``).
- :class:`LocalPool`: a spawn process pool on this machine (the default).
- :class:`evaluation.dask_executor.DaskExecutor`: a Dask distributed cluster (``--executor dask``).

Interrupts: a ``KeyboardInterrupt`` (Ctrl-C, or SIGTERM inside :func:`terminate_as_interrupt`)
leaves ``run`` only after every worker process it started is dead; the cells already passed to
``done`` are the ones kept.
"""
from __future__ import annotations

import multiprocessing
import signal
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Protocol

from worldgen.errors import ParameterError

from . import harness
from .experiment import Cell, import_plugins
from .learned_types import Checkpointing

#: The cells with work to do: (cell, the seeds of it still to run).
Work = list[tuple[Cell, tuple[int, ...]]]
#: ``done(i, records, env)``: cell ``work[i]`` finished; ``env`` is the environment the records were
#: made in (:func:`evaluation.store.environment` on the worker), or None for the driver's own.
Done = Callable[[int, list[harness.RunRecord], "dict[str, Any] | None"], None]
#: ``running(n)``: about ``n`` cells are being run now.
Running = Callable[[int], None]

EXECUTORS = ("local", "dask")
WORKER_DIED = "the worker process died while running this cell (a crash in native code, or killed)"


class Executor(Protocol):
    """Runs cells and reports each finished one through ``done``, in the calling thread."""

    def run(self, work: Work, plugins: tuple[str, ...], done: Done, running: Running) -> None: ...


def make_executor(name: str, jobs: int, scheduler: str | None = None,
                  checkpointing: Checkpointing | None = None) -> Executor:
    """The executor ``name`` (``local`` or ``dask``) with ``jobs`` workers, or a Dask scheduler's address.

    ``checkpointing``: where learned batches save their trainers (:mod:`learned.checkpoint`); not
    used with a remote Dask scheduler, whose workers do not share this machine's disk."""
    if name not in EXECUTORS:
        raise ParameterError(f"unknown executor {name!r}: choose {' or '.join(EXECUTORS)}")
    if jobs < 1:
        raise ParameterError(f"--jobs must be at least 1, got {jobs}")
    if name == "dask":
        from .dask_executor import DaskExecutor

        return DaskExecutor(jobs, scheduler, checkpointing if scheduler is None else None)
    if scheduler is not None:
        raise ParameterError("--scheduler needs --executor dask")
    return InProcess(checkpointing) if jobs == 1 else LocalPool(jobs, checkpointing)


def error_records(cell: Cell, seeds: tuple[int, ...], exc: BaseException) -> list[harness.RunRecord]:
    """One error record per seed of ``cell``, for a cell whose worker could not return its records."""
    return [harness._error(harness._record(cell, s), exc) for s in seeds]


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Inside: SIGTERM raises ``KeyboardInterrupt`` like Ctrl-C, so a terminated run stops its workers too."""
    def _raise(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def sigint_ignored() -> Iterator[None]:
    """Inside: Ctrl-C is ignored, and so it is in every process started here (SIG_IGN survives exec).

    A terminal's Ctrl-C reaches every process of its group; the driver stops its workers itself,
    so workers start with SIGINT ignored rather than print a traceback of their own."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def init_worker(plugins: tuple[str, ...]) -> None:
    """Set up a worker process: one torch/BLAS thread, the experiment's plugins imported."""
    harness.limit_threads()
    import_plugins(plugins)


class InProcess:
    """Every cell in this process, in order (one torch/BLAS thread, as in a worker)."""

    def __init__(self, checkpointing: Checkpointing | None = None) -> None:
        self.checkpointing = checkpointing

    def run(self, work: Work, plugins: tuple[str, ...], done: Done, running: Running) -> None:
        harness.limit_threads()
        for i, (cell, seeds) in enumerate(work):
            running(1)
            done(i, harness.run_cell(cell, seeds, self.checkpointing), None)


class LocalPool:
    """A spawn process pool of ``jobs`` single-threaded workers on this machine.

    A worker process that dies (a crash in native code) breaks the pool: the cells that were
    pending in it are rerun one at a time in fresh one-worker pools, so only the cell that kills
    its worker is recorded as an error (after two tries)."""

    def __init__(self, jobs: int, checkpointing: Checkpointing | None = None) -> None:
        self.jobs = jobs
        self.checkpointing = checkpointing
        # no fork of a process that may hold torch/OMPL threads
        self.ctx = multiprocessing.get_context("spawn")

    def run(self, work: Work, plugins: tuple[str, ...], done: Done, running: Running) -> None:
        if len(work) <= 1:
            InProcess(self.checkpointing).run(work, plugins, done, running)
            return
        pool = ProcessPoolExecutor(max_workers=min(self.jobs, len(work)), mp_context=self.ctx,
                                   initializer=init_worker, initargs=(plugins,))
        broken: list[int] = []
        try:
            with sigint_ignored():  # the pool starts its workers in submit
                futures: dict[Future[list[harness.RunRecord]], int] = {
                    pool.submit(harness.run_cell, cell, seeds, self.checkpointing): i
                    for i, (cell, seeds) in enumerate(work)}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                running(min(self.jobs, sum(1 for f in pending if f.running())))
                for f in finished:
                    i = futures[f]
                    try:
                        recs = f.result()
                    except BrokenProcessPool:
                        broken.append(i)
                        continue
                    except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be unpickled
                        recs = error_records(*work[i], exc)
                    done(i, recs, None)
        except BaseException:
            _kill_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        for i in sorted(broken):
            running(1)
            done(i, self._run_isolated(*work[i], plugins), None)

    def _run_isolated(self, cell: Cell, seeds: tuple[int, ...], plugins: tuple[str, ...]) -> list[harness.RunRecord]:
        pool = ProcessPoolExecutor(max_workers=1, mp_context=self.ctx, initializer=init_worker, initargs=(plugins,))
        try:
            with sigint_ignored():
                future = pool.submit(harness.run_cell, cell, seeds, self.checkpointing)
            return future.result()
        except BrokenProcessPool:
            return error_records(cell, seeds, RuntimeError(WORKER_DIED))
        except Exception as exc:  # noqa: BLE001
            return error_records(cell, seeds, exc)
        except BaseException:
            _kill_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    """Kill a pool's worker processes and reap them (``shutdown`` would wait for their cells to end).

    Python 3.11 has no public call for it (3.14 adds ``kill_workers``): the process table is read
    before ``shutdown`` clears it."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        p.kill()
    for p in procs:
        p.join(timeout=10)
