"""``trapbench run PRESET_OR_FILE [--jobs N] [--executor local|dask] [--scheduler ADDRESS] [--db results.db] [--world W ...]
[--checkpoints DIR | --no-checkpoints] [--checkpoint-every SECONDS]``.

Runs an experiment, then writes its report. Ctrl-C or SIGTERM stops the workers, keeps the
finished cells in the store, prints "interrupted" and exits 130 (in :mod:`evaluation.cli.main`)."""
from __future__ import annotations

import argparse

from .console import console, err_console, message
from .outputs import OUTPUT_DIR, check_output_file, default_report_path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run an experiment (a preset or a TOML file) into the results store",
                       description="Run an experiment: validate it, run every run the store does not have yet "
                                   "(on a process pool or a Dask cluster), then write its markdown report.")
    p.add_argument("experiment", metavar="PRESET_OR_FILE",
                   help="a built-in preset (quick, table6, training-efficiency, classical-vs-learned) or a .toml file")
    p.add_argument("--jobs", "-j", type=int, default=None, help="worker processes (default: the number of cores)")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="where cells run: a local process pool (default) or a Dask cluster (pip install -e '.[cluster]')")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="with --executor dask: the scheduler of a running cluster (default: a local cluster of --jobs workers)")
    p.add_argument("--db", default="results.db", help="results store (SQLite; default results.db)")
    p.add_argument("--report", "-o", default=None, metavar="PATH",
                   help=f"where to write the report (default {OUTPUT_DIR}/NAME.md)")
    p.add_argument("--no-report", action="store_true", help="do not write the report")
    p.add_argument("--check", action="store_true", help="only validate the experiment and list what is left to run (runs and units per entry and world)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    p.add_argument("--replace", action="store_true",
                   help="run even when the store holds a different experiment of the same name (replaces its definition)")
    p.add_argument("--world", action="append", default=None, metavar="WORLD", dest="worlds",
                   help="run only the cells of this world of the experiment; give it again for more (the stored "
                        "definition stays the whole experiment; a later run of all of it skips what is stored)")
    p.add_argument("--checkpoints", default=None, metavar="DIR",
                   help="where learned batches save their trainers while they train, so a batch stopped midway "
                        "(killed, Ctrl-C, a session's end) resumes from its last save with the same result "
                        "(default: DB.ckpt beside the store; each file is removed when its batch is stored)")
    p.add_argument("--checkpoint-every", type=float, default=600.0, metavar="SECONDS",
                   help="seconds of training between two saves of a batch (default 600)")
    p.add_argument("--no-checkpoints", action="store_true", help="train every batch from its start, saving nothing")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from worldgen.errors import ParameterError

    from ..executors import terminate_as_interrupt
    from ..experiment import check_replaces, load_experiment, validate
    from ..learned_types import Checkpointing
    from ..runner import pending_by_title, pending_work, run_experiment
    from ..store import Store

    if args.jobs is not None and args.jobs < 1:
        raise ParameterError(f"--jobs must be at least 1, got {args.jobs}")
    if not args.checkpoint_every > 0:
        raise ParameterError(f"--checkpoint-every must be a positive number of seconds, got {args.checkpoint_every}")
    if args.no_checkpoints and args.checkpoints is not None:
        raise ParameterError("give --checkpoints DIR or --no-checkpoints, not both")
    checkpointing = None if args.no_checkpoints else Checkpointing(args.checkpoints or f"{args.db}.ckpt",
                                                                    args.checkpoint_every)
    exp = validate(load_experiment(args.experiment))
    if args.worlds is not None:
        exp = exp.only_worlds(args.worlds)
    report_path = None if args.no_report or args.check else check_output_file(
        args.report or default_report_path(exp.name), "--report")
    for note in exp.skipped:
        message("note", note, "yellow")
    with Store(args.db) as store:
        check_replaces(exp, store.experiment(exp.name), args.replace)
        if args.check:
            work, skipped = pending_work(exp, store)
            console.print(f"{exp.name}: {exp.n_runs()} runs in {len(exp.cells())} units over "
                          f"{len(exp.all_worlds())} worlds; {skipped} already stored, "
                          f"{sum(len(s) for _, s in work)} to run in {len(work)} units", highlight=False)
            for title, (units, runs) in pending_by_title(work).items():
                console.print(f"  {title}: {runs} runs in {units} unit{'s' if units > 1 else ''}", highlight=False)
            return 0
        with terminate_as_interrupt():
            summary = run_experiment(exp, store, jobs=args.jobs, executor=args.executor, scheduler=args.scheduler,
                                     show_progress=not args.quiet, console=err_console, checkpointing=checkpointing)
        console.print(f"{exp.name}: {summary.done_runs} runs done, {summary.skipped_runs} already stored, "
                      f"{summary.error_runs} failed ({summary.failed_cells} cells) in {summary.elapsed_s:.1f} s "
                      f"→ {args.db}", highlight=False)
        for e in summary.errors:
            message("failed", str(e), "red")
        if not args.no_report:
            from ..report import write_report

            write_report(store, exp.name, report_path)
            console.print(f"report → {report_path}", highlight=False)
    return 1 if summary.error_runs else 0
