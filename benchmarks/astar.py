"""Benchmark trapbench's A* and distance field against pyastar2d, a plain-Python A* and scipy.

Run ``python benchmarks/astar.py`` (options: ``--help``). In one run, on the 200 longest scenarios
of London_0_512 (MovingAI), it times per query:

- trapbench's numba A* (``baselines.astar.astar``), warm (compile / cache-load time reported apart);
- ``pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)`` (compiled C++), weights 1 on
  free cells and inf on obstacles; it allows corner cutting and prices diagonals like straight
  steps, so it solves an easier problem and its lengths differ: it is a speed reference only;
- a plain-Python heapq A* with the same move rule (on an evenly spaced subset by default, it takes
  about a second per query).

Each query is run ``--repeat`` times per compiled method (interleaved) and its minimum kept, which
damps the noise of a shared machine; the table gives median / mean / p90 over queries and the
ratio to pyastar2d. It then checks every trapbench length against the scenario's optimal length
(and the plain-Python lengths against trapbench's), and times the full distance field of
London_0_1024 (median of ``--field-runs``) against ``scipy.sparse.csgraph.dijkstra`` on the same
move graph, comparing the two fields. Targets (issue 2): per-query median <= 1.5x pyastar2d,
1024x1024 field <= 1 s. Exit status 1 when any length or field value is wrong.
"""
from __future__ import annotations

import argparse
import heapq
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from baselines.astar import astar, distance_field, warmup
from worldgen.data import movingai_path
from worldgen.grid import MOVES, SQRT2, is_valid_path, path_length
from worldgen.movingai import Scenario, read_map, read_scen

console = Console()


def python_astar(occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Plain-Python heapq A* (octile heuristic, no corner cutting); returns the optimal length (inf if none)."""
    h, w = occ.shape
    free = (~occ).tolist()
    gr, gc = goal

    def heur(r: int, c: int) -> float:
        a, b = abs(r - gr), abs(c - gc)
        return abs(a - b) + SQRT2 * min(a, b)

    best = {start: 0.0}
    closed: set[tuple[int, int]] = set()
    heap = [(heur(*start), 0.0, start)]
    while heap:
        _, g, u = heapq.heappop(heap)
        if u in closed:
            continue
        if u == goal:
            return g
        closed.add(u)
        r, c = u
        for dr, dc in MOVES:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < h and 0 <= nc < w) or not free[nr][nc]:
                continue
            if dr and dc:
                if not (free[nr][c] and free[r][nc]):
                    continue
                ng = g + SQRT2
            else:
                ng = g + 1.0
            v = (nr, nc)
            if v not in closed and ng < best.get(v, math.inf):
                best[v] = ng
                heapq.heappush(heap, (ng + heur(nr, nc), ng, v))
    return math.inf


def scipy_field(occ: np.ndarray, goal: tuple[int, int]) -> tuple[np.ndarray, float, float]:
    """Reference field with scipy's Dijkstra on the move graph; returns (field, build s, search s)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    t0 = time.perf_counter()
    h, w = occ.shape
    free = ~occ
    idx = np.arange(h * w).reshape(h, w)
    src, dst, wts = [], [], []
    for dr, dc in MOVES:
        r0, r1, c0, c1 = max(0, -dr), h - max(0, dr), max(0, -dc), w - max(0, dc)
        ok = free[r0:r1, c0:c1] & free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        if dr and dc:
            ok &= free[r0 + dr:r1 + dr, c0:c1] & free[r0:r1, c0 + dc:c1 + dc]
        s = idx[r0:r1, c0:c1][ok]
        src.append(s)
        dst.append(s + dr * w + dc)
        wts.append(np.full(s.size, SQRT2 if dr and dc else 1.0))
    graph = csr_matrix((np.concatenate(wts), (np.concatenate(src), np.concatenate(dst))), shape=(h * w, h * w))
    t1 = time.perf_counter()
    d = dijkstra(graph, directed=True, indices=goal[0] * w + goal[1])
    t2 = time.perf_counter()
    return d.reshape(h, w), t1 - t0, t2 - t1


def cold_compile_seconds() -> float | None:
    """First-call time in a fresh process with an empty numba cache (the true compile time)."""
    code = "import time; t=time.perf_counter(); from baselines.astar import warmup; warmup(); print(time.perf_counter()-t)"
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp)
        try:
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600, check=True)
        except (subprocess.SubprocessError, OSError):
            return None
    try:
        return float(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return None


def stats_ms(times: list[float]) -> tuple[float, float, float]:
    a = np.asarray(times) * 1e3
    return float(np.median(a)), float(a.mean()), float(np.percentile(a, 90))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--queries", type=int, default=200, help="number of longest London_0_512 scenarios (default 200)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per query for the compiled planners; the minimum is kept")
    ap.add_argument("--python-queries", type=int, default=20,
                    help="how many of the queries (evenly spaced) the plain-Python A* runs; 0 = none, -1 = all")
    ap.add_argument("--field-runs", type=int, default=5, help="runs of the 1024x1024 distance field (median reported)")
    ap.add_argument("--no-cold-compile", action="store_true", help="skip measuring the compile time in a fresh process")
    args = ap.parse_args(argv)
    import pyastar2d

    ok = True
    cold = None if args.no_cold_compile else cold_compile_seconds()
    first_call = warmup()

    occ = read_map(movingai_path("London_0_512.map"))
    scens: list[Scenario] = sorted(read_scen(movingai_path("London_0_512.map.scen")), key=lambda s: -s.optimal)[: args.queries]
    weights = np.where(occ, np.inf, 1.0).astype(np.float32)
    console.print(f"London_0_512: {len(scens)} longest scenarios, optimal lengths "
                  f"{scens[-1].optimal:.1f} … {scens[0].optimal:.1f} cells; {args.repeat} runs per query (min kept)")

    t_ours: list[float] = []
    t_pya: list[float] = []
    expanded: list[int] = []
    wrong: list[str] = []
    pya_cuts = pya_differs = 0
    ours_len: list[float] = []
    for s in scens:
        best_o = best_p = math.inf
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            res = astar(occ, s.start, s.goal)
            t1 = time.perf_counter()
            p = pyastar2d.astar_path(weights, s.start, s.goal, allow_diagonal=True)
            t2 = time.perf_counter()
            best_o, best_p = min(best_o, t1 - t0), min(best_p, t2 - t1)
        t_ours.append(best_o)
        t_pya.append(best_p)
        expanded.append(res.expanded)
        ours_len.append(res.length)
        if not s.matches(res.length) or res.cells is None or not is_valid_path(occ, res.cells) \
                or path_length(res.cells) != res.length:
            wrong.append(f"line {s.line}: trapbench {res.length!r}, optimal {s.optimal!r}")
        if p is not None:
            pya_cuts += not is_valid_path(occ, p)
            pya_differs += abs(path_length(p) - s.optimal) > 1e-6

    n_py = len(scens) if args.python_queries < 0 else min(args.python_queries, len(scens))
    picks = np.unique(np.linspace(0, len(scens) - 1, n_py).round().astype(int)) if n_py else np.array([], dtype=int)
    t_py: list[float] = []
    for i in picks:
        s = scens[i]
        t0 = time.perf_counter()
        length = python_astar(occ, s.start, s.goal)
        t_py.append(time.perf_counter() - t0)
        if abs(length - ours_len[i]) > 1e-9:
            wrong.append(f"line {s.line}: plain-Python A* {length!r} differs from trapbench {ours_len[i]!r}")

    med_p = stats_ms(t_pya)[0]
    table = Table(title="A* per query on London_0_512 (ms)")
    for col in ("planner", "queries", "median", "mean", "p90", "median / pyastar2d"):
        table.add_column(col, justify="right" if col != "planner" else "left")
    rows = [("trapbench (numba)", t_ours, len(t_ours)), ("pyastar2d (C++)", t_pya, len(t_pya))]
    if t_py:
        rows.append(("plain-Python heapq", t_py, len(t_py)))
    for name, ts, n in rows:
        med, mean, p90 = stats_ms(ts)
        table.add_row(name, str(n), f"{med:.3f}", f"{mean:.3f}", f"{p90:.3f}", f"{med / med_p:.2f}x")
    console.print(table)
    if t_py and len(t_py) < len(scens):
        # the same subset for the compiled planners, so the plain-Python ratio is like for like
        sub_o = stats_ms([t_ours[i] for i in picks])[0]
        sub_p = stats_ms([t_pya[i] for i in picks])[0]
        console.print(f"on the plain-Python subset ({len(t_py)} queries): trapbench median {sub_o:.3f} ms, "
                      f"pyastar2d {sub_p:.3f} ms, plain Python {stats_ms(t_py)[0]:.1f} ms "
                      f"({stats_ms(t_py)[0] / sub_o:.0f}x trapbench)")
    ratio = stats_ms(t_ours)[0] / med_p
    console.print(f"trapbench median / pyastar2d median = {ratio:.2f} (target <= 1.5): "
                  + ("[green]met[/]" if ratio <= 1.5 else "[yellow]not met on this run[/]"))
    console.print(f"median nodes expanded by trapbench: {int(np.median(expanded))}")
    first = f"first call in this process (numba cache load): {first_call:.2f} s"
    if cold is not None:
        first += f"; cold compile with an empty cache: {cold:.2f} s"
    console.print(first + " (not counted in the per-query figures)")
    console.print(f"note: pyastar2d allows corner cutting and prices a diagonal like a straight step: "
                  f"{pya_cuts} of its {len(scens)} paths cut a corner and {pya_differs} have an octile length "
                  f"other than the MovingAI optimum; it is a speed reference only")
    if wrong:
        ok = False
        console.print(f"[bold red]{len(wrong)} wrong lengths:[/]")
        for line in wrong[:10]:
            console.print(f"  {line}")
    else:
        console.print(f"[green]correct:[/] all {len(scens)} trapbench lengths match the .scen optimal lengths "
                      f"(and the {len(t_py)} plain-Python ones match trapbench); every path is valid")

    occ_big = read_map(movingai_path("London_0_1024.map"))
    goal = max(read_scen(movingai_path("London_0_1024.map.scen")), key=lambda s: s.optimal).goal
    field_times = []
    for _ in range(max(1, args.field_runs)):
        t0 = time.perf_counter()
        field = distance_field(occ_big, goal)
        field_times.append(time.perf_counter() - t0)
    ref, t_build, t_search = scipy_field(occ_big, goal)
    same_inf = bool(np.array_equal(np.isinf(field), np.isinf(ref)))
    fin = np.isfinite(ref)
    max_diff = float(np.abs(field[fin] - ref[fin]).max()) if fin.any() else 0.0
    ftable = Table(title=f"distance field of London_0_1024 (goal {goal}, {int(fin.sum())} reachable cells)")
    ftable.add_column("method")
    ftable.add_column("seconds", justify="right")
    ftable.add_row(f"trapbench (numba), median of {len(field_times)}", f"{np.median(field_times):.3f}")
    ftable.add_row("scipy csgraph.dijkstra: build graph", f"{t_build:.3f}")
    ftable.add_row("scipy csgraph.dijkstra: search", f"{t_search:.3f}")
    console.print(ftable)
    med_f = float(np.median(field_times))
    console.print("field target <= 1 s: " + ("[green]met[/]" if med_f <= 1.0 else "[yellow]not met on this run[/]")
                  + f"; speed-up over scipy search alone {t_search / med_f:.1f}x")
    if same_inf and max_diff <= 1e-9:
        console.print(f"[green]correct:[/] field equals scipy's (max abs difference {max_diff:.2e}, same unreachable cells)")
    else:
        ok = False
        console.print(f"[bold red]field differs from scipy:[/] max abs difference {max_diff:.3e}, same unreachable cells: {same_inf}")
    console.print(f"[dim]python {sys.version.split()[0]}, numpy {np.__version__}, on {os.cpu_count()} CPUs; "
                  f"figures from a shared machine are noisy[/]")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
