"""``trapbench report --db results.db [--preset NAME | --config FILE] [-o PATH]``: the markdown report of a stored experiment
(or of the runs an experiment file plans).

Every output location (``-o``, ``--csv``, ``--arena``) is checked before anything is written.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

from .console import console
from .outputs import OUTPUT_DIR, check_output_file, default_report_path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write the markdown report (and exports) of an experiment in a results store",
                       description="Write the generated markdown report, with PNG figures beside it, of an "
                                   "experiment stored in a results database; optionally export its runs.")
    p.add_argument("--db", action="append", default=None, metavar="DB",
                   help="results store (default results.db); give it again to report on the runs of several "
                        "stores together (read merged, as `trapbench store merge` would, into a temporary store)")
    p.add_argument("--preset", "--experiment", dest="experiment", default=None, metavar="NAME",
                   help="experiment name in the store (default: the one run last)")
    p.add_argument("-o", "--output", default=None, metavar="PATH",
                   help=f"report path (default {OUTPUT_DIR}/NAME.md; figures go beside it)")
    p.add_argument("--csv", default=None, metavar="PATH", help="also export the runs as CSV")
    p.add_argument("--arena", default=None, metavar="PATH",
                   help="also export the runs as an SQLite file in OMPL's Planner Arena schema")
    p.add_argument("--config", metavar="FILE", default=None,
                   help="report the runs an experiment file (or preset) plans, read from the store, without running "
                        "or registering it (runs are found by run key, whichever experiment stored them)")
    p.add_argument("--list", action="store_true", help="list the experiments in the store and exit")
    p.set_defaults(handler=_report)


class ConfigOverlay:
    """A read-only store seen with one more experiment record: an experiment file's, as
    ``trapbench run`` would store it (its world hashes computed now), so a report can be made of
    the runs a file plans without running or registering it."""

    def __init__(self, store: Any, config: str) -> None:
        from ..experiment import load_experiment, validate
        from ..store import portable_origin

        exp = validate(load_experiment(config))
        self._store, self.name, self.path = store, exp.name, store.path
        self._rec = {"name": exp.name, "source": exp.source, "origin": portable_origin(exp.path or config),
                     "notes": list(exp.skipped), "world_hashes": dict(exp.world_hashes)}

    def experiment(self, name: str) -> dict[str, Any] | None:
        return dict(self._rec) if name == self.name else self._store.experiment(name)

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._store, attr)


def _report(args: argparse.Namespace) -> int:
    dbs = args.db or ["results.db"]
    for db in dbs:
        if not Path(db).is_file():
            from worldgen.errors import FileFormatError
            raise FileFormatError(db, None, "results store not found (run `trapbench run` first)")
    if len(dbs) == 1:
        return _report_store(args, dbs[0], [Path(dbs[0]).name])
    from ..store_merge import merge

    with tempfile.TemporaryDirectory(prefix="trapbench-report-") as tmp:
        union = Path(tmp) / "union.db"
        merge(union, dbs)   # inputs are opened read-only; a conflicting run key is an error naming it
        return _report_store(args, str(union), [Path(db).name for db in dbs])


def _report_store(args: argparse.Namespace, db: str, sources: list[str]) -> int:
    from worldgen.errors import ParameterError, UnknownNameError

    from ..planned import experiment_run_keys
    from ..report import write_report
    from ..store import Store

    where = " + ".join(sources)
    with Store(db, read_only=True) as store:   # a report never writes (nor migrates) its store
        exps = store.experiments()
        if args.list:
            for e in exps:
                console.print(f"{e['name']}\t{e['origin']}", highlight=False)
            return 0
        if args.config is not None:
            if args.experiment is not None:
                raise ParameterError("give --config FILE or --experiment NAME, not both")
            store = ConfigOverlay(store, args.config)
            name = store.name
        elif not exps:
            raise UnknownNameError(f"{where}: no experiments stored yet")
        else:
            name = args.experiment or exps[0]["name"]
        if store.experiment(name) is None:
            raise UnknownNameError(f"{where}: no experiment {name!r}; stored: {', '.join(e['name'] for e in exps)}")
        out = check_output_file(args.output or default_report_path(name))
        if args.csv:
            check_output_file(args.csv, "--csv")
        if args.arena:
            check_output_file(args.arena, "--arena")
        write_report(store, name, out, sources)
        console.print(f"report → {out}", highlight=False)
        keys = experiment_run_keys(store, name)
        if args.csv:
            n = store.export_csv(args.csv, keys)
            console.print(f"{n} runs → {args.csv}", highlight=False)
        if args.arena:
            n = store.export_planner_arena(args.arena, keys, experiment=name)
            console.print(f"{n} runs → {args.arena} (Planner Arena schema)", highlight=False)
    return 0
