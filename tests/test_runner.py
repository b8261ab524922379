"""Runner: jobs-invariant results, failures recorded without stopping others, resume, kill -9 and resume."""
from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import eval_plugin  # noqa: F401
from evaluation.experiment import parse_experiment, validate
from evaluation.runner import pending_by_title, pending_work, run_experiment
from evaluation.store import Store

from subproc import default_sigint

HERE = Path(__file__).resolve().parent

EXP = """
name = "runner"
plugins = ["eval_plugin"]
worlds = ["evaltest-open", "evaltest-wall"]
chunk = 2
[[planner]]
name = "evaltest-walk"
seeds = 6
budget = { steps = 300 }
[[planner]]
name = "evaltest-line"
seeds = 2
[[planner]]
name = "evaltest-boom"
params = { bad_seed = 1 }
seeds = 3
[[agent]]
algo = "evaltest-toy"
agents = 4
config = { reward = "cumulative", episodes = 30 }
"""

_TIMING = {"time_s", "wall_s", "started_at", "finished_at", "train_wall_s", "host", "git_rev", "versions", "experiment"}
#: timings inside a run's stats (OMPL's and APF's setup / solve / simplify times, training throughput)
_STATS_TIMING = ("_time_s", "_per_s_batch")


def _rows(store: Store) -> dict[str, dict]:
    rows = store.runs(trajectories=True)
    out = {}
    for r in rows:
        r = {k: v for k, v in r.items() if k not in _TIMING}
        r["stats"] = {k: v for k, v in (r["stats"] or {}).items() if not k.endswith(_STATS_TIMING)}
        r["trajectory"] = np.asarray(r["trajectory"]).tolist()
        out[r["run_key"]] = r
    return out


def test_results_do_not_depend_on_jobs(tmp_path: Path) -> None:
    a = Store(tmp_path / "a.db")
    b = Store(tmp_path / "b.db")
    s1 = run_experiment(validate(parse_experiment(EXP, "e")), a, jobs=1, show_progress=False)
    s2 = run_experiment(validate(parse_experiment(EXP, "e")), b, jobs=2, show_progress=False)
    assert s1.total_runs == s2.total_runs == 2 * (6 + 2 + 3 + 4)
    ra, rb = _rows(a), _rows(b)
    assert ra == rb and len(ra) == s1.total_runs
    ka = sorted(ra)
    assert a.curves(ka).keys() == b.curves(ka).keys()
    for k, c in a.curves(ka).items():
        for name, arr in c.items():
            np.testing.assert_array_equal(arr, b.curves([k])[k][name])


def test_failed_runs_are_recorded_and_the_others_go_on(tmp_path: Path) -> None:
    store = Store(tmp_path / "s.db")
    summary = run_experiment(validate(parse_experiment(EXP, "e")), store, jobs=1, show_progress=False)
    rows = store.runs()
    errs = [r for r in rows if r["status"] == "error"]
    assert summary.error_runs == len(errs) == 2          # seed 1 of boom, on both worlds
    assert all(r["planner"] == "evaltest-boom" and r["seed"] == 1 and "boom on seed 1" in r["error"] for r in errs)
    assert summary.done_runs == len(rows) - 2
    # the straight line crashes through the wall: the harness re-check overrides the claim
    line_wall = [r for r in rows if r["planner"] == "evaltest-line" and r["world"] == "evaltest-wall"]
    assert all(r["claimed_outcome"] == "reached" and r["outcome"] == "crashed" for r in line_wall)
    # resume: only the error rows are run again
    exp = validate(parse_experiment(EXP, "e"))
    work, skipped = pending_work(exp, store)
    assert skipped == len(rows) - 2 and sum(len(s) for _, s in work) == 2
    again = run_experiment(exp, store, jobs=1, show_progress=False)
    assert again.skipped_runs == len(rows) - 2 and again.error_runs == 2 and again.done_runs == 0


def test_pending_units_of_one_entry_and_world_are_listed_together() -> None:
    cell = lambda title: SimpleNamespace(title=title)  # noqa: E731 - pending_by_title reads only the title
    work = [(cell("DDQN on env1"), (1, 2, 3)), (cell("A* on env1"), (0,)), (cell("DDQN on env1"), (4, 5))]
    assert list(pending_by_title(work).items()) == [("DDQN on env1", (2, 5)), ("A* on env1", (1, 1))]


def test_a_partly_stored_learned_cell_is_retrained_whole(tmp_path: Path) -> None:
    store = Store(tmp_path / "s.db")
    exp = validate(parse_experiment(EXP, "e"))
    run_experiment(exp, store, jobs=1, show_progress=False)
    toy = [c for c in exp.cells() if c.entry.kind == "agent"][0]
    with store.conn:
        store.conn.execute("DELETE FROM runs WHERE run_key = ?", (toy.run_key(toy.seeds[-1]),))
    work, skipped = pending_work(exp, store)
    learned = [(c.title, s) for c, s in work if c.entry.kind == "agent"]
    assert learned == [(toy.title, toy.seeds)]
    by_title = pending_by_title(work)                      # what `trapbench run --check` lists
    assert by_title[toy.title] == (1, len(toy.seeds))
    assert sum(r for _, r in by_title.values()) == sum(len(s) for _, s in work)
    assert sum(u for u, _ in by_title.values()) == len(work)
    assert skipped == exp.n_runs() - 2 - len(toy.seeds)   # the error rows of boom are pending too
    # the retrained batch reproduces the stored agents (same batch, same seeds)
    before = {k: v for k, v in _rows(store).items() if k in {toy.run_key(s) for s in toy.seeds}}
    run_experiment(exp, store, jobs=1, show_progress=False)
    after = {k: v for k, v in _rows(store).items() if k in before}
    assert after == before and len(_rows(store)) == exp.n_runs()


def test_a_dying_worker_is_recorded_as_an_error(tmp_path: Path) -> None:
    text = ('name = "die"\nplugins = ["eval_plugin"]\nworlds = ["evaltest-open"]\nchunk = 1\n'
            '[[planner]]\nname = "evaltest-die"\nseeds = 3\n')
    store = Store(tmp_path / "d.db")
    summary = run_experiment(validate(parse_experiment(text, "e")), store, jobs=2, show_progress=False)
    rows = {r["seed"]: r for r in store.runs()}
    assert rows[0]["status"] == "error" and "worker process died" in rows[0]["error"]
    assert rows[1]["status"] == rows[2]["status"] == "ok"
    assert summary.error_runs == 1 and summary.done_runs == 2


KILL_EXP = """
name = "killme"
plugins = ["eval_plugin"]
worlds = ["evaltest-open", "evaltest-wall"]
chunk = 1
[[planner]]
name = "evaltest-line"
params = { sleep = 0.25 }
seeds = 16
"""


def _count(db: Path) -> int:
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def start_run(tmp_path: Path, text: str, *extra: str, min_rows: int = 3) -> tuple[subprocess.Popen, list[str], dict, Path]:
    """Start ``trapbench run`` on the experiment ``text`` in a subprocess (its own session) and wait
    until ``min_rows`` runs are stored; return the process, its command, environment and store."""
    exp_file = tmp_path / "exp.toml"
    exp_file.write_text(text)
    db = tmp_path / "run.db"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE.parent), str(HERE), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "evaluation.cli.main", "run", str(exp_file), "--db", str(db), "--no-report", "--quiet",
           *extra]
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=default_sigint)
    deadline = time.time() + 180
    while _count(db) < min_rows and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    if proc.poll() is not None or _count(db) < min_rows:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"the run ended (or stalled) before it could be stopped: {err[-2000:]}")
    return proc, cmd, env, db


def test_kill_minus_9_mid_run_then_resume(tmp_path: Path) -> None:
    proc, cmd, env, db = start_run(tmp_path, KILL_EXP, "--jobs", "2")
    try:
        os.killpg(proc.pid, signal.SIGKILL)   # the run and its workers, as kill -9 of the job would
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert_resumes(db, cmd, env, tmp_path)


def assert_resumes(db: Path, cmd: list[str], env: dict, cwd: Path, total: int = 32) -> None:
    """The store of a stopped run is consistent, and rerunning ``cmd`` completes exactly the rest."""
    with Store(db) as store:
        assert store.integrity_ok()
        rows = store.runs()
        killed_at = len(rows)
        assert 3 <= killed_at < total
        assert all(r["status"] == "ok" and r["outcome"] in ("reached", "crashed") for r in rows)
        before = {r["run_key"]: r["finished_at"] for r in rows}
    done = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{total - killed_at} runs done, {killed_at} already stored, 0 failed" in " ".join(done.stdout.split())
    with Store(db) as store:
        assert store.integrity_ok()
        rows = store.runs()
        assert len(rows) == total and len({(r["world"], r["seed"]) for r in rows}) == total
        # the runs stored before the kill were not redone
        assert all(r["finished_at"] == before[r["run_key"]] for r in rows if r["run_key"] in before)


def test_bad_jobs_value_is_a_clear_error(tmp_path: Path) -> None:
    from worldgen.errors import ParameterError

    with pytest.raises(ParameterError, match="--jobs must be at least 1"):
        run_experiment(validate(parse_experiment(EXP, "e")), Store(tmp_path / "x.db"), jobs=0, show_progress=False)


def test_a_run_world_by_world_stores_the_runs_of_the_whole_experiment(tmp_path: Path) -> None:
    from worldgen.errors import ParameterError

    exp = validate(parse_experiment(EXP, "e"))
    part = exp.only_worlds(["evaltest-wall"])
    assert {c.world for c in part.cells()} == {"evaltest-wall"}
    assert part.n_runs() == exp.n_runs() // 2 and part.config_hash == exp.config_hash
    store = Store(tmp_path / "s.db")
    run_experiment(part, store, jobs=1, show_progress=False)
    assert {r["world"] for r in store.runs()} == {"evaltest-wall"}
    work, skipped = pending_work(exp, store)                # the whole file: the open world is left
    assert {c.world for c, _ in work} == {"evaltest-open", "evaltest-wall"}   # boom's error rows rerun
    assert sum(len(s) for c, s in work if c.world == "evaltest-open") == exp.n_runs() // 2
    assert skipped == exp.n_runs() // 2 - 1
    with pytest.raises(ParameterError, match="--world 'nowhere' is not among its worlds"):
        exp.only_worlds(["evaltest-open", "nowhere"])


def test_a_run_logging_to_a_file_prints_one_line_per_stored_unit(tmp_path: Path) -> None:
    import io

    from rich.console import Console

    out = io.StringIO()
    exp = validate(parse_experiment(EXP, "e"))
    work, _ = pending_work(exp, Store(tmp_path / "x.db"))
    with Store(tmp_path / "y.db") as store:
        run_experiment(exp, store, jobs=1, console=Console(file=out, force_terminal=False, width=300))
        rows = store.runs()
    lines = [ln for ln in out.getvalue().splitlines() if " units, " in ln]
    assert len(lines) == len(work) and f"[{len(work)}/{len(work)} units" in lines[-1]
    walk = [ln for ln in lines if "evaltest-walk on evaltest-open" in ln]
    assert len(walk) == 3                          # 6 seeds in chunks of 2
    stored = sum(r["outcome"] == "reached" for r in rows if r["label"] == "evaltest-walk" and r["world"] == "evaltest-open")
    said = sum(int(ln.split("(")[-1].split(" reached")[0]) for ln in walk if " reached" in ln)
    assert said == stored > 0
    assert any("error" in ln for ln in lines if "evaltest-boom" in ln)   # the failing seed is counted
