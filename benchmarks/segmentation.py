"""Speed of region segmentation and of the cumulative reward map (issue 3's targets).

Run: ``python benchmarks/segmentation.py [--reference-rows R] [--full-reference]``. Prints:

* London_0_1024 with N = 6, λ = 2: the full segmentation (regions, all connectivity tables, the
  border graph and the Markov multiplier map) — target ≤ 0.5 s — and the speed-up over the direct
  reference implementation of Algorithm 1 (``tests/reference_segmentation.py``) measured in the
  same run — target ≥ 20×; and the same with ``nodes = "components"`` (border pieces) — target
  ≤ 1.5× the ``paper`` time measured in the same run. The reference is a Python flood fill per border and per cell, so by
  default it runs on the map's first ``--reference-rows`` rows (all columns), the fast one on the
  same crop, and the ratio is taken there; its full-map time is extrapolated by region count
  (``--full-reference`` runs it on the whole map instead: minutes).
* The cumulative reward map (eq. 8–9, box filter) of the 1024×1024 world — target ≤ 50 ms.
* A sweep over map sizes 64² … 2048² (London_0_1024 cropped, or tiled 2×2 for 2048²) printing
  the time per cell of both, which stays flat: cost linear in cells.

Times are the best of several repeats (wall clock, ``time.perf_counter``); on a shared machine
they are noisy.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from reference_segmentation import reference_segment  # noqa: E402

from learned.rewards import RewardConfig, build_grid_reward, cumulative_map  # noqa: E402
from worldgen.data import movingai_path  # noqa: E402
from worldgen.segmentation import SegmentationParams, segment  # noqa: E402
from worldgen.world import World  # noqa: E402


def load_london() -> np.ndarray:
    try:
        from worldgen.movingai import read_map
    except ImportError:
        lines = movingai_path("London_0_1024.map").read_text().splitlines()
        rows = lines[lines.index("map") + 1:]
        return np.array([[ch != "." for ch in row] for row in rows if row], dtype=bool)
    return read_map(movingai_path("London_0_1024.map"))


def last_free(occ: np.ndarray) -> tuple[int, int]:
    free = np.argwhere(~occ)
    return (int(free[-1][0]), int(free[-1][1]))


def timeit(fn, repeat: int) -> tuple[float, float]:
    """(best, median) seconds over ``repeat`` runs."""
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts), statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reference-rows", type=int, default=64, help="rows of London the reference runs on (default 64)")
    ap.add_argument("--full-reference", action="store_true", help="run the reference on the whole map")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    params = SegmentationParams(6, 2)
    occ = load_london()
    H, W = occ.shape
    goal = last_free(occ)
    print(f"London_0_1024: {H}x{W}, {occ.mean():.1%} obstacles, goal {goal}, N={params.region}, λ={params.parts}")

    segment(occ, params, goal=goal)     # warm-up (imports, allocator)
    best, med = timeit(lambda: segment(occ, params, goal=goal), args.repeat)
    seg = segment(occ, params, goal=goal)
    print(f"fast segmentation, full map: best {best * 1e3:.0f} ms, median {med * 1e3:.0f} ms "
          f"({seg.num_regions} regions, {seg.num_nodes} border parts, {seg.border_graph.nnz // 2} graph edges) "
          f"[target ≤ 500 ms: {'met' if best <= 0.5 else 'MISSED'}]")

    cparams = SegmentationParams(params.region, params.parts, "components")
    segment(occ, cparams, goal=goal)
    cbest, cmed = timeit(lambda: segment(occ, cparams, goal=goal), args.repeat)
    cseg = segment(occ, cparams, goal=goal)
    print(f"nodes=components, full map: best {cbest * 1e3:.0f} ms, median {cmed * 1e3:.0f} ms "
          f"({cseg.num_nodes} pieces, {cseg.border_graph.nnz // 2} graph edges); {cbest / best:.2f}x paper "
          f"[target ≤ 1.5x: {'met' if cbest <= 1.5 * best else 'MISSED'}]")

    crop = occ if args.full_reference else occ[:args.reference_rows]
    cgoal = last_free(crop)
    fb, _ = timeit(lambda: segment(crop, params, goal=cgoal), args.repeat)
    t = time.perf_counter()
    ref = reference_segment(crop, params.region, params.parts, cgoal)
    rt = time.perf_counter() - t
    fast = segment(crop, params, goal=cgoal)
    same = (np.array_equal(fast.table, np.stack(ref["tables"])) and np.array_equal(fast.multiplier(cgoal), ref["multiplier"]))
    print(f"reference on {crop.shape[0]}x{crop.shape[1]} ({len(ref['regions'])} regions): {rt:.2f} s; fast {fb * 1e3:.1f} ms; "
          f"speed-up {rt / fb:.0f}x [target ≥ 20x: {'met' if rt / fb >= 20 else 'MISSED'}]; tables and multiplier identical: {same}")
    if not args.full_reference:
        est = rt * seg.num_regions / len(ref["regions"])
        print(f"reference on the full map, extrapolated by region count: ~{est:.0f} s "
              f"(~{est / best:.0f}x the fast full-map time)")

    world = World(occ, tuple(int(x) for x in np.argwhere(~occ)[0]), goal)
    cfg = RewardConfig()
    cumulative_map(occ, goal, cfg)
    cb, cm = timeit(lambda: cumulative_map(occ, goal, cfg), max(args.repeat, 10))
    gb, _ = timeit(lambda: build_grid_reward(world, cfg), args.repeat)
    print(f"cumulative reward map 1024x1024: best {cb * 1e3:.1f} ms, median {cm * 1e3:.1f} ms "
          f"[target ≤ 50 ms: {'met' if cb <= 0.05 else 'MISSED'}]; whole GridReward (arrive, phi) {gb * 1e3:.1f} ms")

    print("\nsize sweep (London_0_1024 cropped; 2048² = 2x2 tiles):")
    print(f"{'size':>6} {'cells':>9} {'segment ms':>11} {'ns/cell':>8} {'reward ms':>10} {'ns/cell':>8}")
    for n in (64, 128, 256, 512, 1024, 2048):
        m = occ[:n, :n] if n <= H else np.tile(occ, (n // H, n // W))
        g = last_free(m)
        rep = args.repeat if n <= 1024 else 3
        sb, _ = timeit(lambda: segment(m, params, goal=g), rep)
        rb, _ = timeit(lambda: cumulative_map(m, g, cfg), rep)
        cells = n * n
        print(f"{n:>6} {cells:>9} {sb * 1e3:>11.1f} {sb / cells * 1e9:>8.0f} {rb * 1e3:>10.2f} {rb / cells * 1e9:>8.1f}")


if __name__ == "__main__":
    main()
