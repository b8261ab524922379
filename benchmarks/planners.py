"""Benchmark the classical planners on the paper's worlds and London_0_256, all in one run.

Run ``python benchmarks/planners.py`` (options: ``--help``). For each world (fig13, env1-env4 and
the MovingAI map London_0_256) and each planner (RRT, RRT*, RRTConnect, PRM, APF, APF-RS; plus
APF-RS without its fine-segmentation refinement, for comparison) it runs ``--seeds`` seeds through the
planner registry and prints, per (world, planner): success rate (outcome ``reached``, after the
shared validator), the outcome counts, median planning time, and median length ratio to the A*
optimum of the same start and goal (continuous paths may beat the 8-connected grid: ratio < 1).
On London_0_256, seed i plans the i-th longest scenario of its ``.scen`` file; the other worlds
have fixed endpoints (seeds then vary only the sampling planners' RNG; APF is deterministic).
The OMPL planners get the time budget ``--budget``; APF and APF-RS run to their step cap.

It then measures the Python validity callback of OMPL, raster versus FCL: (a) raw calls per
second of ``point_free`` / ``segment_free`` on random queries (same answers required), and
(b) collision checks per second inside OMPL (RRTConnect and RRT* on London_0_256 with a fixed
collision-check budget). Finally it prints the issue's target: APF trapped on every one of fig13
and env1-env4, APF-RS reaching the goal on every one. Exit status 0 (figures are reported, not
asserted; the machine is shared, so timings are noisy).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import Counter

import numpy as np
from rich.console import Console
from rich.table import Table

from baselines.astar import astar
from evaluation.planner_registry import make_planner
from worldgen.continuous import FclChecker, continuous_world
from worldgen.data import movingai_path
from worldgen.movingai import read_scen
from worldgen.planning import Budget, Outcome
from worldgen.registry import load_world
from worldgen.world import World

PAPER_WORLDS = ("fig13", "env1", "env2", "env3", "env4")
LONDON = "London_0_256"
PLANNERS: tuple[tuple[str, str, dict[str, str]], ...] = (
    ("rrt", "rrt", {}),
    ("rrtstar", "rrtstar", {}),
    ("rrtconnect", "rrtconnect", {}),
    ("prm", "prm", {}),
    ("apf", "apf", {}),
    ("apf-rs", "apf-rs", {}),
    ("apf-rs no refine", "apf-rs", {"refine": "no"}),
)

console = Console(width=150)


def london_problems(n: int) -> tuple[World, list[tuple[tuple[int, int], tuple[int, int], float]]]:
    """London_0_256 and its ``n`` longest scenarios (start, goal, optimal length in cells)."""
    path = movingai_path(f"{LONDON}.map")
    world = load_world(f"movingai:{path}")
    scens = sorted(read_scen(movingai_path(f"{LONDON}.map.scen")), key=lambda s: -s.optimal)
    return world, [(s.start, s.goal, s.optimal) for s in scens[:n]]


def run_planners(seeds: int, budget_s: float) -> dict[tuple[str, str], list]:
    problems: dict[str, list[tuple[World, float]]] = {}
    for name in PAPER_WORLDS:
        w = load_world(name)
        opt = astar(w.occ, w.start, w.goal).length * w.cell_size
        problems[name] = [(w, opt)] * seeds
    lw, scen = london_problems(seeds)
    problems[LONDON] = [(lw.with_endpoints(s, g), astar(lw.occ, s, g).length * lw.cell_size) for s, g, _ in scen]
    results: dict[tuple[str, str], list] = {}
    for wname, plist in problems.items():
        for label, pname, params in PLANNERS:
            planner = make_planner(pname, params)
            budget = Budget(time_s=budget_s)
            rows = []
            t0 = time.perf_counter()
            for seed, (w, opt) in enumerate(plist):
                res = planner.plan(w, budget if pname not in ("apf", "apf-rs") else Budget(), seed)
                rows.append((res.outcome, res.time_s, res.length_m / opt if res.reached else None,
                             res.stats.get("trap", "")))
            results[(wname, label)] = rows
            ok = sum(r[0] is Outcome.REACHED for r in rows)
            console.print(f"  {wname:>13} {label:<16} {ok:>2}/{len(rows)} reached  ({time.perf_counter() - t0:.1f} s)",
                          highlight=False)
    return results


def print_results(results: dict[tuple[str, str], list], seeds: int, budget_s: float) -> None:
    table = Table(title=f"planners: {seeds} seeds per world, time budget {budget_s:g} s")
    for col in ("world", "planner", "success", "outcomes", "median time (s)", "median length / A*"):
        table.add_column(col, justify="right" if col.startswith(("success", "median")) else "left")
    last = None
    for (wname, label), rows in results.items():
        if last is not None and wname != last:
            table.add_section()
        last = wname
        n = len(rows)
        ok = [r for r in rows if r[0] is Outcome.REACHED]
        counts = Counter(r[0].value for r in rows)
        traps = Counter(r[3] for r in rows if r[0] is Outcome.TRAPPED)
        outc = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        if traps:
            outc += " (" + ", ".join(f"{k} {v}" for k, v in sorted(traps.items())) + ")"
        ratio = f"{statistics.median(r[2] for r in ok):.3f}" if ok else "-"
        table.add_row(wname, label, f"{100 * len(ok) / n:.0f}%", outc, f"{statistics.median(r[1] for r in rows):.4f}",
                      ratio)
    console.print(table)


def callback_rates(n: int) -> None:
    """Validity checks per second, raster versus FCL, raw and inside OMPL."""
    from baselines.sampling import OmplPlanner

    lw, scen = london_problems(1)
    world = lw.with_endpoints(scen[0][0], scen[0][1])
    cw = continuous_world(world, 0.25)
    fc = FclChecker(cw)
    rng = np.random.default_rng(0)
    wm, hm = cw.width, cw.height
    pts = rng.random((n, 2)) * [wm, hm]
    a = rng.random((n // 4, 2)) * [wm, hm]
    b = np.clip(a + rng.normal(scale=5 * world.cell_size, size=a.shape), 0, [wm, hm])
    table = Table(title=f"collision callbacks on {LONDON} (disc radius 0.25 cell)")
    for col in ("query", "raster /s", "FCL /s", "raster / FCL", "answers agree"):
        table.add_column(col, justify="right" if col != "query" else "left")
    for label, fn_r, fn_f, args in (("point (state validity)", cw.point_free, fc.point_free, pts),
                                    ("segment (motion)", cw.segment_free, fc.segment_free, np.hstack([a, b]))):
        rates, answers = [], []
        for fn in (fn_r, fn_f):
            rows = args.tolist()
            t0 = time.perf_counter()
            out = [fn(*q) for q in rows]
            rates.append(len(rows) / (time.perf_counter() - t0))
            answers.append(np.array(out))
        ex = (cw.points_free_exact(pts) if args is pts else cw.segments_free_exact(a, b))
        agree = f"{(answers[0] == ex).mean():.4f} / {(answers[1] == ex).mean():.4f}"
        table.add_row(label, f"{rates[0]:,.0f}", f"{rates[1]:,.0f}", f"{rates[0] / rates[1]:.1f}x", agree)
    for key in ("rrtconnect", "rrtstar"):
        for checker in ("raster", "fcl"):
            res = OmplPlanner(key, checker=checker, simplify=False).plan(world, Budget(steps=40000), seed=1)
            st = res.stats
            checks = st["validity_checks"] + st["motion_checks"]
            table.add_row(f"OMPL {key}, {checker}: {st['ompl_status']}",
                          f"{checks / st['solve_time_s']:,.0f}" if checker == "raster" else "",
                          f"{checks / st['solve_time_s']:,.0f}" if checker == "fcl" else "", "",
                          f"{checks} checks in {st['solve_time_s']:.2f} s")
    console.print(table)


def print_target(results: dict[tuple[str, str], list]) -> bool:
    apf_ok = {w: all(r[0] is Outcome.TRAPPED for r in results[(w, "apf")]) for w in PAPER_WORLDS}
    rs_ok = {w: all(r[0] is Outcome.REACHED for r in results[(w, "apf-rs")]) for w in PAPER_WORLDS}
    fine_ok = {w: all(r[0] is Outcome.REACHED for r in results[(w, "apf-rs no refine")]) for w in PAPER_WORLDS}
    console.print("[bold]target[/]: APF trapped on every paper world: "
                  + " ".join(f"{w}={'yes' if v else 'NO'}" for w, v in apf_ok.items()), highlight=False)
    console.print("        APF-RS reaches on every one: "
                  + " ".join(f"{w}={'yes' if v else 'NO'}" for w, v in rs_ok.items()), highlight=False)
    console.print("        (APF-RS without refinement reaches on every one: "
                  + " ".join(f"{w}={'yes' if v else 'NO'}" for w, v in fine_ok.items()) + ")", highlight=False)
    met = all(apf_ok.values()) and all(rs_ok.values())
    console.print(f"        target {'MET' if met else 'NOT MET'}")
    return met


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds (London: scenarios) per world")
    ap.add_argument("--budget", type=float, default=1.0, help="time budget per run (s)")
    ap.add_argument("--checks", type=int, default=20000, help="random queries for the raw callback rates")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    results = run_planners(args.seeds, args.budget)
    print_results(results, args.seeds, args.budget)
    callback_rates(args.checks)
    print_target(results)
    console.print(f"total {time.perf_counter() - t0:.0f} s (shared machine: timings are noisy)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
