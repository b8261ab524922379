"""``trapbench store merge OUT IN... [--experiment PATTERN]`` and ``trapbench store info DB``."""
from __future__ import annotations

import argparse
import json

from .console import console


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("store", help="merge results stores by run key, or show what a store holds",
                       description="Work on results stores: merge stores made on different machines, "
                                   "or list a store's experiments, run counts and size.")
    ss = p.add_subparsers(dest="store_command", metavar="ACTION", parser_class=sub._parser_class)
    ss.required = True
    m = ss.add_parser("merge", help="combine stores by run key into OUT (idempotent; a conflicting result is an "
                                    "error and nothing is written)")
    m.add_argument("output", metavar="OUT", help="the store to merge into (created if missing)")
    m.add_argument("inputs", metavar="IN", nargs="+", help="stores to read (opened read-only, never changed)")
    m.add_argument("--experiment", default=None, metavar="PATTERN",
                   help="only experiments whose name matches this shell pattern (e.g. 'table6*'), and the runs "
                        "their configs expand to (default: everything)")
    m.set_defaults(handler=_merge)
    i = ss.add_parser("info", help="experiments, run counts (stored, errors, missing) and size of a store")
    i.add_argument("db", metavar="DB", help="results store")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(handler=_info)


def _merge(args: argparse.Namespace) -> int:
    from ..store_merge import merge

    s = merge(args.output, args.inputs, args.experiment)
    console.print(f"{args.output}: {s.added} runs added, {s.replaced_errors} error rows replaced, "
                  f"{s.identical} identical skipped, {s.kept_ok_over_error} errors not taken over ok rows "
                  f"({len(s.experiments)} experiments)", highlight=False)
    return 0


def _info(args: argparse.Namespace) -> int:
    from rich.table import Table

    from ..store_merge import info

    d = info(args.db)
    if args.json:
        console.print_json(json.dumps(d))
        return 0
    t = Table(title=f"{d['path']} (schema {d['schema_version']})")
    for col in ("experiment", "origin", "planned", "ok", "error", "missing"):
        t.add_column(col, justify="right" if col in ("planned", "ok", "error", "missing") else "left")
    for e in d["experiments"]:
        t.add_row(e["name"], e["origin"] or "", *(str(e[c]) for c in ("planned", "ok", "error", "missing")))
    console.print(t)
    console.print(f"{d['file_bytes'] / 1e6:.1f} MB; {d['runs']} runs, {d['curves']} learning curves "
                  f"({d['curve_bytes'] / 1e6:.1f} MB packed); {d['unplanned_runs']} runs no stored experiment "
                  f"expands to", highlight=False)
    return 0
