"""The Dask executor and interrupts of ``trapbench run``: same store whatever the executor, worker
deaths retried or recorded, Ctrl-C and SIGTERM end cleanly (no traceback, no live worker)."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

import eval_plugin  # noqa: F401
from evaluation.cli.main import main
from evaluation.executors import make_executor
from evaluation.experiment import load_experiment, parse_experiment, validate
from evaluation.runner import run_experiment
from evaluation.store import Store
from test_runner import EXP, KILL_EXP, _rows, assert_resumes, start_run
from worldgen.errors import ParameterError

dask = pytest.importorskip("dask")
ROOT = Path(__file__).resolve().parent.parent


def _same_stores(a: Store, b: Store) -> None:
    ra, rb = _rows(a), _rows(b)
    assert ra == rb and ra
    keys = sorted(ra)
    ca, cb = a.curves(keys), b.curves(keys)
    assert ca.keys() == cb.keys()
    for k, c in ca.items():
        assert c.keys() == cb[k].keys()
        for name, arr in c.items():
            np.testing.assert_array_equal(arr, cb[k][name])


#: test_runner's experiment on one world: walks, a line, a failing seed and a learned cell with curves
SMALL_EXP = EXP.replace('worlds = ["evaltest-open", "evaltest-wall"]', 'worlds = ["evaltest-wall"]')


def test_results_do_not_depend_on_the_executor_or_the_workers(tmp_path: Path) -> None:
    stores = {}
    for name, executor, jobs in (("local", "local", 2), ("dask1", "dask", 1), ("dask2", "dask", 2)):
        stores[name] = Store(tmp_path / f"{name}.db")
        s = run_experiment(validate(parse_experiment(SMALL_EXP, "e")), stores[name], jobs=jobs, executor=executor,
                           show_progress=False)
        assert s.total_runs == 15 and s.error_runs == 1   # boom's bad seed
    _same_stores(stores["local"], stores["dask1"])
    _same_stores(stores["local"], stores["dask2"])
    # the runs carry the environment of the worker that made them
    rows = stores["dask2"].runs()
    assert {r["host"].split(" (")[0] for r in rows} == {socket.gethostname()} and all(r["versions"] for r in rows)


def test_a_cell_that_keeps_killing_its_worker_is_recorded_as_an_error(tmp_path: Path) -> None:
    text = ('name = "die"\nplugins = ["eval_plugin"]\nworlds = ["evaltest-open"]\nchunk = 1\n'
            '[[planner]]\nname = "evaltest-die"\nseeds = 3\n')
    store = Store(tmp_path / "d.db")
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):   # two tries, as the local pool
        summary = run_experiment(validate(parse_experiment(text, "e")), store, jobs=2, executor="dask",
                                 show_progress=False)
    rows = {r["seed"]: r for r in store.runs()}
    assert rows[0]["status"] == "error" and "worker process died" in rows[0]["error"]
    assert rows[1]["status"] == rows[2]["status"] == "ok"
    assert summary.error_runs == 1 and summary.done_runs == 2


def test_without_distributed_the_dask_executor_says_how_to_install_it(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)   # import distributed now fails
    with pytest.raises(ParameterError, match=r"pip install -e '\.\[cluster\]'"):
        make_executor("dask", 2)
    exp = tmp_path / "e.toml"
    exp.write_text(KILL_EXP)
    assert main(["run", str(exp), "--executor", "dask", "--db", str(tmp_path / "x.db"), "--no-report", "-q"]) == 2


def test_bad_executor_arguments_are_clear_errors() -> None:
    with pytest.raises(ParameterError, match="--scheduler needs --executor dask"):
        make_executor("local", 2, "tcp://127.0.0.1:8786")
    with pytest.raises(ParameterError, match="unknown executor"):
        make_executor("slurm", 2)


def _workers(proc: subprocess.Popen) -> list[psutil.Process]:
    """The worker processes of a run: its spawned children (not multiprocessing's resource tracker)."""
    kids = psutil.Process(proc.pid).children(recursive=True)
    return [p for p in kids if "resource_tracker" not in " ".join(p.cmdline())]


def test_a_worker_killed_mid_cell_is_retried_and_nothing_is_lost(tmp_path: Path) -> None:
    proc, cmd, env, db = start_run(tmp_path, KILL_EXP.replace("sleep = 0.25", "sleep = 0.5"),
                                   "--executor", "dask", "--jobs", "2")
    try:
        workers = _workers(proc)
        assert len(workers) == 2
        workers[0].kill()                   # kill -9 of one worker, busy in its cell
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err
    assert "32 runs done, 0 already stored, 0 failed" in " ".join(out.split())
    with Store(db) as store:
        rows = store.runs()
        assert len(rows) == 32 and len({(r["world"], r["seed"]) for r in rows}) == 32
        assert all(r["status"] == "ok" for r in rows)


@pytest.mark.parametrize("executor, signum", [
    ("local", signal.SIGINT), ("dask", signal.SIGTERM),
    pytest.param("local", signal.SIGTERM, marks=pytest.mark.slow),
    pytest.param("dask", signal.SIGINT, marks=pytest.mark.slow)], ids=["local-SIGINT", "dask-SIGTERM",
                                                                        "local-SIGTERM", "dask-SIGINT"])
def test_an_interrupted_run_stops_its_workers_and_keeps_the_finished_cells(tmp_path: Path, executor: str,
                                                                           signum: int) -> None:
    proc, cmd, env, db = start_run(tmp_path, KILL_EXP, "--executor", executor, "--jobs", "2")
    try:
        workers = _workers(proc)
        assert workers
        if signum == signal.SIGINT:
            os.killpg(proc.pid, signum)     # Ctrl-C: the terminal signals the whole process group
        else:
            proc.send_signal(signum)        # kill PID: the driver alone
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "interrupted" and "Traceback" not in err, err
    _, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive, f"workers still running: {alive}"
    assert_resumes(db, cmd, env, tmp_path)


@pytest.mark.slow
def test_driver_killed_mid_run_resumes_on_dask(tmp_path: Path) -> None:
    proc, cmd, env, db = start_run(tmp_path, KILL_EXP, "--executor", "dask", "--jobs", "2")
    try:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert_resumes(db, cmd, env, tmp_path)


@pytest.mark.slow
def test_quick_on_two_dask_workers_equals_quick_on_the_local_pool(tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    for db, extra in (("q.db", ["--executor", "dask", "--jobs", "2"]), ("p.db", [])):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "evaluation.cli.main", "run", "quick", "--db", str(tmp_path / db),
                               "--no-report", "--quiet", *extra], env=env, cwd=tmp_path, capture_output=True,
                              text=True, timeout=3600)
        assert done.returncode == 0, done.stderr
        print(f"quick {' '.join(extra) or '(local pool)'}: {time.perf_counter() - t0:.0f} s")
    with Store(tmp_path / "q.db") as q, Store(tmp_path / "p.db") as p:
        assert len(_rows(q)) == validate(load_experiment("quick")).n_runs()
        _same_stores(q, p)
