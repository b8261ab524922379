"""``trapbench scen MAP.map SCEN.scen``: solve every problem of a MovingAI scenario file and check it.

For each scenario the planner's length (cell units) is compared with the file's optimal length:
it matches when the relative error is at most 1e-6 or the absolute error is within the file's
printed precision (half a unit in the last printed decimal place, :meth:`Scenario.matches`).
The report gives the number of matches, the worst absolute error, the median time per query (the
first-call compile / cache load is done before timing) and the first mismatches with their line
numbers. Exit status 0 when every scenario matches, 1 otherwise, 2 on bad input.

A scenario whose map field names another file than MAP is a warning (the file may have been
renamed), not an error; a declared map size that differs from MAP, or a start or goal outside the
map or on an impassable cell, is an error naming the scenario file and line.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from baselines.astar import astar, warmup
from worldgen.errors import TrapbenchError, UnknownNameError
from worldgen.movingai import Scenario, check_scenarios, read_map, read_scen

from .console import console, err_console, print_json

#: Planners ``scen`` accepts: name -> (occ, start, goal) -> length in cell units (inf when none).
SCEN_PLANNERS: dict[str, Callable[[np.ndarray, tuple[int, int], tuple[int, int]], float]] = {
    "astar": lambda occ, start, goal: astar(occ, start, goal).length,
}
#: How many mismatches the report lists.
MAX_LISTED = 10


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scen", help="solve every problem of a MovingAI .scen file and check the optimal lengths",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("map", metavar="MAP.map", type=Path, help="MovingAI map file")
    p.add_argument("scen", metavar="SCEN.scen", type=Path, help="MovingAI scenario file for that map")
    p.add_argument("--planner", default="astar", metavar="NAME",
                   help=f"planner to run (one of: {', '.join(SCEN_PLANNERS)}; default astar)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.set_defaults(handler=cmd_scen)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def cmd_scen(args: argparse.Namespace) -> int:
    solve = SCEN_PLANNERS.get(args.planner)
    if solve is None:
        raise UnknownNameError(f"unknown planner {args.planner!r} for scen: choose one of {', '.join(SCEN_PLANNERS)}")
    occ = read_map(args.map)
    scens = read_scen(args.scen)
    if not scens:
        raise TrapbenchError(f"{args.scen}: the file holds no scenarios")
    warnings = []
    others = sorted({s.map_name for s in scens} - {args.map.name})
    if others:
        warnings.append(f"{args.scen} names map {', '.join(map(repr, others))}, not {args.map.name!r}; "
                        f"solving on {args.map} anyway")
    for w in warnings:
        err_console.print(f"[yellow]warning:[/] {w}", highlight=False, soft_wrap=True)
    check_scenarios(occ, scens, args.scen)

    warmup()
    lengths, times = _solve_all(solve, occ, scens)
    errors = np.abs(lengths - np.array([s.optimal for s in scens]))
    matched = np.array([s.matches(length) for s, length in zip(scens, lengths)])
    mismatches = [
        {"line": s.line, "start": list(s.start), "goal": list(s.goal), "optimal": s.optimal,
         "length": _finite(lengths[i]), "abs_error": _finite(errors[i])}
        for i, s in enumerate(scens) if not matched[i]
    ]
    summary: dict[str, Any] = {
        "map": str(args.map),
        "scen": str(args.scen),
        "planner": args.planner,
        "scenarios": len(scens),
        "matched": int(matched.sum()),
        "unreachable": int(np.isinf(lengths).sum()),
        "max_abs_error": _finite(float(errors.max())),
        "median_ms": float(np.median(times) * 1e3),
        "total_s": float(times.sum()),
        "mismatches": mismatches[:MAX_LISTED],
        "warnings": warnings,
    }
    if args.json:
        print_json(summary)
    else:
        _print_report(summary, len(mismatches))
    return 0 if summary["matched"] == summary["scenarios"] else 1


def _solve_all(solve: Callable[[np.ndarray, tuple[int, int], tuple[int, int]], float], occ: np.ndarray,
               scens: list[Scenario]) -> tuple[np.ndarray, np.ndarray]:
    """Lengths and per-query seconds; a progress bar (on stderr) appears once the run passes one second."""
    lengths = np.empty(len(scens))
    times = np.empty(len(scens))
    progress: Progress | None = None
    task = None
    t_begin = time.perf_counter()
    try:
        for i, s in enumerate(scens):
            t0 = time.perf_counter()
            lengths[i] = solve(occ, s.start, s.goal)
            t1 = time.perf_counter()
            times[i] = t1 - t0
            if progress is not None:
                progress.advance(task)
            elif t1 - t_begin > 1.0 and i + 1 < len(scens):
                progress = Progress(TextColumn("solving scenarios"), BarColumn(), MofNCompleteColumn(),
                                    TimeRemainingColumn(), console=err_console, transient=True)
                progress.start()
                task = progress.add_task("scen", total=len(scens), completed=i + 1)
    finally:
        if progress is not None:
            progress.stop()
    return lengths, times


def _print_report(summary: dict[str, Any], n_mismatches: int) -> None:
    table = Table(title=f"{summary['scen']} on {summary['map']} ({summary['planner']})")
    table.add_column("scenarios", justify="right")
    table.add_column("matched", justify="right")
    table.add_column("unreachable", justify="right")
    table.add_column("max abs error", justify="right")
    table.add_column("median ms / query", justify="right")
    table.add_column("total s", justify="right")
    err = summary["max_abs_error"]
    table.add_row(str(summary["scenarios"]), str(summary["matched"]), str(summary["unreachable"]),
                  "inf" if err is None else f"{err:.3g}", f"{summary['median_ms']:.3f}", f"{summary['total_s']:.2f}")
    console.print(table)
    if n_mismatches:
        mt = Table(title=f"first {len(summary['mismatches'])} of {n_mismatches} mismatches")
        for col in ("line", "start (row, col)", "goal (row, col)", "optimal", "length", "abs error"):
            mt.add_column(col, justify="right")
        for m in summary["mismatches"]:
            mt.add_row(str(m["line"]), str(tuple(m["start"])), str(tuple(m["goal"])), f"{m['optimal']:.8g}",
                       "inf" if m["length"] is None else f"{m['length']:.8g}",
                       "inf" if m["abs_error"] is None else f"{m['abs_error']:.3g}")
        console.print(mt)
        console.print(f"[bold red]{n_mismatches} of {summary['scenarios']} scenarios do not match[/]")
    else:
        console.print(f"[green]all {summary['scenarios']} scenarios match their optimal length[/]")
