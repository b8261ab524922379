"""Run an experiment's cells as tasks on a Dask distributed cluster (``trapbench run --executor dask``).

- Without a scheduler address: a ``LocalCluster`` on this machine with ``jobs`` worker processes
  of one thread each (one torch/BLAS thread, as in the local pool), no memory limit (the local
  pool has none either) and its HTTP server on a free port. With one (``--scheduler tcp://host:8786``): the workers
  of that cluster, each needing the same installed trapbench and the shared data folder
  (``TRAPBENCH_DATA``); see docs/cluster.md.
- A task is one cell: its worker returns the cell's records and its own environment (host,
  versions, git revision, stored with the runs); the driver is the only writer of the store.
- The driver keeps at most one cell in flight per worker thread and submits the next when one
  ends (list scheduling, in the experiment's order). Cells submitted all at once are spread over
  the workers by Dask's duration estimates, which it lacks for cells of distinct names: measured,
  one of two workers then sat idle for 37 s twice while the other ran its queue (8 cells of
  40-50 s: 1.62x instead of the 1.98x these cells allow).
- A worker that dies mid-cell (killed, or a crash in native code) is restarted by its nanny and
  the scheduler runs the cell again elsewhere; a cell that has killed its worker more than
  ``distributed.scheduler.allowed-failures`` times (Dask's setting, 3 by default; the environment
  variable ``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES`` sets it for a LocalCluster) is
  recorded as an error and the others go on.
- Interrupted (Ctrl-C, SIGTERM): the cells in flight are cancelled and a LocalCluster is shut
  down with its worker processes before the interrupt goes on; a remote cluster's workers stay.
"""
from __future__ import annotations

import functools
import logging
import uuid
from collections import deque
from typing import Any

from worldgen.errors import ParameterError

from . import harness
from .experiment import Cell
from .learned_types import Checkpointing
from .executors import WORKER_DIED, Done, Running, Work, error_records, init_worker, sigint_ignored

INSTALL_HINT = "--executor dask needs the optional 'distributed' package: pip install -e '.[cluster]' (or pip install distributed)"
_CLOSE_TIMEOUT_S = 30
_FETCH_TIMEOUT_S = 20   # a cell's records are at most a few MB


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ParameterError(INSTALL_HINT) from None
    return distributed


class DaskExecutor:
    """Cells as Dask tasks, on a LocalCluster of ``jobs`` workers or on the scheduler at ``scheduler``."""

    def __init__(self, jobs: int, scheduler: str | None = None, checkpointing: Checkpointing | None = None) -> None:
        self.distributed = _distributed()
        self.jobs = jobs
        self.scheduler = scheduler
        self.checkpointing = checkpointing

    def run(self, work: Work, plugins: tuple[str, ...], done: Done, running: Running) -> None:
        if not work:
            return
        import dask

        d = self.distributed
        cluster, client = self._connect()
        token = uuid.uuid4().hex[:8]
        pending: dict[Any, int] = {}      # future -> index of its cell in work
        fetches = [0] * len(work)          # results lost while fetching them, per cell
        stale: list[Any] = []

        def submit(i: int) -> None:
            cell, seeds = work[i]
            key = f"{cell.title} #{i}-{token}-{fetches[i]}"
            pending[client.submit(_run_cell_task, cell, seeds, plugins, self.checkpointing, key=key)] = i

        waiting = deque(range(len(work)))

        def fill() -> None:
            slots = max(1, sum(client.nthreads().values()))
            while waiting and len(pending) < slots:
                submit(waiting.popleft())

        try:
            fill()
            max_fetches = int(dask.config.get("distributed.scheduler.allowed-failures")) + 1
            while pending:
                try:
                    finished = d.wait(list(pending), timeout=0.5, return_when="FIRST_COMPLETED").done
                except TimeoutError:
                    finished = set()
                running(min(sum(client.nthreads().values()), len(pending) - len(finished)))
                for f in finished:
                    i = pending.pop(f)
                    try:
                        recs, env = f.result(timeout=_FETCH_TIMEOUT_S)
                    except TimeoutError:
                        # the worker holding the result died before we fetched it, and Dask's
                        # recomputation can leave the fetch waiting forever: run the cell again
                        # (the stale future is kept, not cancelled: cancelling it under a waiting
                        # fetch makes asyncio print an unretrieved AllExit)
                        stale.append(f)
                        fetches[i] += 1
                        if fetches[i] < max_fetches:
                            submit(i)
                            continue
                        recs, env = error_records(*work[i], RuntimeError(f"{WORKER_DIED}: result lost")), None
                    except d.KilledWorker as exc:
                        recs, env = error_records(*work[i], RuntimeError(f"{WORKER_DIED}: {exc}")), None
                    except Exception as exc:  # noqa: BLE001 - e.g. a result that cannot be unpickled
                        recs, env = error_records(*work[i], exc), None
                    f.release()
                    done(i, recs, env)
                fill()
        except BaseException:
            client.cancel(list(pending), force=True)
            raise
        finally:
            _close(client, cluster)

    def _connect(self) -> tuple[Any, Any]:
        import dask

        d = self.distributed
        if self.scheduler is not None:
            try:
                return None, d.Client(self.scheduler, timeout=30)
            except (OSError, TimeoutError) as exc:
                raise ParameterError(f"cannot reach the Dask scheduler at {self.scheduler}: {exc}") from None
        # one cell at a time per worker thread: a worker that dies takes only the cell it was running with it
        with sigint_ignored(), dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
            cluster = d.LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                     memory_limit=0, dashboard_address=":0", silence_logs=logging.CRITICAL,
                                     preload=[__name__])
            try:
                client = d.Client(cluster)
            except BaseException:
                cluster.close(timeout=_CLOSE_TIMEOUT_S)
                raise
        return cluster, client


def _close(client: Any, cluster: Any) -> None:
    """Close the client and the local cluster. Every result is stored by now, so a shutdown slower
    than the timeout (a loaded machine: the suite once timed out at 10 s with two other training
    processes on the two cores) is reported, not raised."""
    try:
        client.close(timeout=_CLOSE_TIMEOUT_S)
    finally:
        if cluster is not None:
            try:
                cluster.close(timeout=_CLOSE_TIMEOUT_S)
            except TimeoutError:
                logging.getLogger(__name__).warning("the local Dask cluster did not shut down within %d s",
                                                    _CLOSE_TIMEOUT_S)


def dask_setup(worker: Any) -> None:
    """Preload hook of a LocalCluster worker process (Dask calls it at start, in the main thread).

    The worker ignores Ctrl-C (a terminal sends it to every process of the group): the driver
    shuts the cluster down itself. A nanny's restart of a dead worker starts from here too."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@functools.cache
def _setup(plugins: tuple[str, ...]) -> None:
    init_worker(plugins)


@functools.cache
def _worker_environment() -> dict[str, Any]:
    from .store import environment

    return environment()


def _run_cell_task(cell: Cell, seeds: tuple[int, ...], plugins: tuple[str, ...],
                   checkpointing: Checkpointing | None = None) -> tuple[list[harness.RunRecord], dict[str, Any]]:
    """The task a worker runs: one cell's records, and the worker's environment to store with them."""
    _setup(plugins)
    return harness.run_cell(cell, seeds, checkpointing), _worker_environment()
