"""``trapbench plan WORLD --planner NAME [--param k=v ...] [--budget S] [--steps N] [--seed N] [-o PNG] [--json]``.

Runs one registered planner on one world through the common planner interface and prints the
outcome (a rich summary, or with ``--json`` one JSON object: ``PlanResult.to_json``, which holds
``outcome``, ``length_m``, ``time_s``, ``stats``, ``trajectory`` and ``world``). ``-o`` draws the
world with the trajectory. ``--planners`` lists the planners and their parameters. Exit codes: 0
for any finished run (whatever its outcome), 2 for bad input.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from rich.markup import escape
from rich.table import Table

from worldgen.errors import ParameterError
from worldgen.planning import Budget
from worldgen.registry import resolve

from evaluation.timing import format_seconds, split_time

from .console import console, print_json, say
from .outputs import check_output_file


def _parse_params(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ParameterError(f"--param {item!r}: expected KEY=VALUE")
        if key in out:
            raise ParameterError(f"--param {key} given twice")
        out[key] = value.strip()
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="run one planner on one world",
                       description="Run a planner (A*, OMPL sampling planners, APF, APF-RS) on a world.")
    p.add_argument("world", nargs="?", help="world name (fig13, env1, trap:..., movingai:PATH, ...)")
    p.add_argument("--planner", "-p", default=None, help="planner name (see --planners)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="planner parameter (repeatable); lengths in cells")
    p.add_argument("--budget", type=str, default=None, metavar="S", help="time budget in seconds")
    p.add_argument("--steps", type=str, default=None, metavar="N",
                   help="step budget (APF steps, OMPL collision checks, A* expansions)")
    p.add_argument("--seed", type=str, default="0", help="random seed (default 0)")
    p.add_argument("-o", "--output", default=None, metavar="PNG", help="draw the world and trajectory to PNG")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--planners", action="store_true", help="list the planners and their parameters")
    p.set_defaults(handler=cmd_plan)


def _list_planners() -> int:
    from evaluation.planner_registry import planner_names, planner_spec

    table = Table(title="trapbench planners")
    table.add_column("name", style="bold cyan", no_wrap=True)
    table.add_column("summary", overflow="fold")
    table.add_column("parameters (default)", overflow="fold")
    for name in planner_names():
        spec = planner_spec(name)
        params = ", ".join(f"{q.name}={q.default}" for q in spec.params)
        summary = spec.summary if spec.available else f"{spec.summary} [unavailable: {spec.unavailable_reason}]"
        table.add_row(name, summary, params)
    console.print(table)
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from evaluation.planner_registry import make_planner
    from worldgen.params import parse_float, parse_int

    if args.planners:
        return _list_planners()
    if not args.world:
        raise ParameterError("plan: give a WORLD (or --planners to list the planners)")
    if not args.planner:
        raise ParameterError("plan: give --planner NAME (see trapbench plan --planners)")
    params = _parse_params(args.param)
    budget_s = None if args.budget is None else parse_float("--budget", args.budget, min_value=0.0, open_min=True)
    steps = None if args.steps is None else parse_int("--steps", args.steps, min_value=1)
    seed = parse_int("--seed", args.seed, min_value=0)
    planner = make_planner(args.planner, params)
    out_path = None
    if args.output:
        out_path = Path(args.output)
        if out_path.suffix.lower() != ".png":
            raise ParameterError(f"-o {args.output}: the image is written as PNG; give a .png file name")
        check_output_file(out_path)
    world = resolve(args.world).world
    result = planner.plan(world, Budget(time_s=budget_s, steps=steps), seed)
    if out_path is not None:
        from worldgen.render import render_world

        paths = [result.trajectory] if len(result.trajectory) else []
        render_world(world, out_path, paths=paths, labels=[f"{result.planner}: {result.outcome.value}"] if paths else None,
                     title=f"{world.name}: {result.planner}", continuous=True)
    if args.json:
        print_json(result.to_json(world))
        return 0
    length = f"{result.length_m:.2f} m" if math.isfinite(result.length_m) else "-"
    setup_s, solve_s = split_time(result.time_s, result.stats)
    timing = (f"setup {format_seconds(setup_s)}, solve {format_seconds(solve_s)}" if "setup_time_s" in result.stats
              else f"solve {format_seconds(solve_s)} (no separate setup)")
    console.print(f"[bold]{escape(result.planner)}[/] on [bold]{escape(world.name)}[/] {world.shape[0]}x{world.shape[1]}: "
                  f"[bold]{result.outcome.value}[/], length {length}, {timing}, {len(result.trajectory)} points", highlight=False)
    if result.outcome.value != "reached" and result.stats.get("reason"):
        say(f"reason: {result.stats['reason']}")
    table = Table(show_header=False, box=None)
    for k, v in result.stats.items():
        if k != "reason":
            table.add_row(escape(str(k)), escape(f"{v:.4g}" if isinstance(v, float) else str(v)))
    console.print(table)
    if out_path is not None:
        say(f"wrote {out_path}")
    return 0
