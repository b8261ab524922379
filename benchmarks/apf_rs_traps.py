"""APF-RS on 50 seeded worlds of the parametric ``trap:`` family (issue 18's acceptance measurement).

Run: ``python benchmarks/apf_rs_traps.py [--nodes components paper] [--refine on off] [--limit K]``.
For each world of :data:`SPECS` (mixed sizes 20–64, 1–3 U-traps, 0 or 2 extra walls, clutter
0–0.15, seeds fixed) it runs A* and APF-RS with each requested ``nodes`` setting (and refinement), prints
each world's outcomes and the failures with their reasons, and the share of A*-reachable worlds
APF-RS reaches (target for ``components`` with refinement: ≥ 95 %). Deterministic: APF and the
worlds take no randomness beyond the seeds in the specs.
"""
from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from evaluation.planner_registry import make_planner
from worldgen.planning import Budget, Outcome
from worldgen.registry import resolve


def _specs() -> list[str]:
    """The 50 world specs: 50 distinct (size, traps, walls, clutter) combinations of 96, drawn with
    a fixed seed, world seed = position in the list."""
    combos = list(itertools.product((20, 32, 48, 64), (1, 2, 3), (0, 2), (0.0, 0.05, 0.1, 0.15)))
    pick = np.random.default_rng(18).choice(len(combos), size=50, replace=False)
    return [f"trap:size={s},traps={t},walls={w},clutter={c},seed={i}"
            for i, (s, t, w, c) in enumerate(combos[j] for j in sorted(pick.tolist()))]


SPECS = _specs()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nodes", nargs="+", default=["components", "paper"], choices=("components", "paper"))
    ap.add_argument("--refine", nargs="+", default=["on"], choices=("on", "off"))
    ap.add_argument("--limit", type=int, default=len(SPECS), help="run only the first K worlds")
    args = ap.parse_args()
    variants = [(n, r) for n in args.nodes for r in args.refine]
    astar = make_planner("astar")
    planners = {v: make_planner("apf-rs", {"nodes": v[0], "refine": v[1] == "on"}) for v in variants}
    reached = {v: 0 for v in variants}
    failures: dict = {v: [] for v in variants}
    solvable = 0
    t0 = time.perf_counter()
    for spec in SPECS[:args.limit]:
        world = resolve(spec).world
        a = astar.plan(world, Budget(), 0)
        ok = a.outcome is Outcome.REACHED
        solvable += ok
        row = [f"{spec:<52} A* {a.outcome.value:<8}"]
        for v, planner in planners.items():
            r = planner.plan(world, Budget(), 0)
            row.append(f"{v[0][:4]}/{v[1]} {r.outcome.value:<8}")
            if ok and r.outcome is Outcome.REACHED:
                reached[v] += 1
            elif ok:
                why = r.stats.get("trap", "") + (": " if r.stats.get("trap") else "") + str(r.stats.get("reason", ""))
                failures[v].append((spec, r.outcome.value, why, r.stats.get("refinements")))
        print("  ".join(row), flush=True)
    print(f"\n{solvable} of {min(args.limit, len(SPECS))} worlds reachable by A*; wall time {time.perf_counter() - t0:.0f} s")
    for v in variants:
        share = reached[v] / solvable if solvable else float("nan")
        print(f"APF-RS nodes={v[0]} refine={v[1]}: reached {reached[v]}/{solvable} = {share:.1%}")
        for spec, out, why, refs in failures[v]:
            print(f"    {spec}: {out} ({why}; refinements {refs})")


if __name__ == "__main__":
    main()
