"""Time building the default ``london`` world: cold (no cache at all), warm (disk cache), memo.

Target (issue 7): load + project + extrude + cut + rasterise in at most 3 s uncached. Prints the
stages of a cold build, the cold total, the disk-cache load and the in-process memo hit, and for
reference the same grid from the footprint filter (no mesh), which must be identical.

    python benchmarks/london.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np


def _t(fn, *a, **kw):
    t0 = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    os.environ["TRAPBENCH_CACHE"] = tempfile.mkdtemp(prefix="trapbench-bench-")

    t0 = time.perf_counter()
    from worldgen import london, scene3d
    from worldgen.footprints import load_geojson, resolve_heights
    t_import = time.perf_counter() - t0
    print(f"import worldgen.london (trimesh, shapely): {t_import:.3f} s")

    p = london.BlockParams().validated()
    path = p.source_path()
    cold, warm, memo, stages = [], [], [], []
    for _ in range(args.repeat):
        london.clear_memo()
        for f in (london.cache_dir()).glob("*.npz"):
            f.unlink()
        block, t_cold = _t(london.build_block, p)  # reads, hashes, parses the file, builds, writes the cache
        cold.append(t_cold)
        london.clear_memo()
        b2, t_warm = _t(london.build_block, p)
        warm.append(t_warm)
        assert np.array_equal(b2.world.occ, block.world.occ)
        _, t_memo = _t(london.build_block, p)
        memo.append(t_memo)
        fps, t_load = _t(load_geojson, path)
        _, t_heights = _t(resolve_heights, fps)
        b3 = london.Block(block.world, p, block.footprints, block.heights, block.sources, block.ids, [], block.origin)
        meshes, t_extrude = _t(b3.meshes)
        secs, t_section = _t(scene3d.section_meshes, meshes, p.altitude)
        cut = [b3.enu_to_frame(s) for s in secs if s is not None]
        _, t_raster = _t(scene3d.rasterise, cut, block.world.shape, block.world.cell_size)
        _, t_cons = _t(scene3d.rasterise, cut, block.world.shape, block.world.cell_size, True)
        stages.append((t_load, t_heights, t_extrude, t_section, t_raster, t_cons))
    # Reference: the footprint filter, no mesh.
    foot = scene3d.footprint_cut(block.footprints, block.heights, p.altitude)
    ref, t_ref = _t(scene3d.rasterise, [block.enu_to_frame(f) for f in foot if f is not None],
                    block.world.shape, block.world.cell_size)
    same = int((ref != block.world.occ).sum())

    med = statistics.median
    s = np.median(np.array(stages), axis=0)
    w = block.world
    print(f"world: {w.shape[0]}x{w.shape[1]} cells of {w.cell_size:g} m, {w.metadata['buildings']} buildings, "
          f"{len(block.cut)} cut polygons, obstacle fraction {w.occ.mean():.3f}")
    print(f"stages (median of {args.repeat}): load+parse GeoJSON {s[0]:.3f} s, heights {s[1]:.3f} s, "
          f"extrude {s[2]:.3f} s, section {s[3]:.3f} s, raster {s[4]:.3f} s (conservative {s[5]:.3f} s)")
    print(f"cold build, no cache (target <= 3 s): median {med(cold):.3f} s  (runs: "
          + ", ".join(f"{v:.3f}" for v in cold) + ")")
    print(f"warm, from the disk cache:           median {med(warm):.3f} s")
    print(f"in-process memo:                     median {med(memo) * 1e3:.3f} ms")
    print(f"reference raster from the footprint filter (no mesh): {t_ref:.3f} s; cells differing from the "
          f"mesh cut: {same}")


if __name__ == "__main__":
    main()
