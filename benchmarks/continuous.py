"""Speed of the continuous world (issue 15's targets), each figure beside a reference from the same run.

Run: ``nice -n 10 python benchmarks/continuous.py [--agents 100] [--steps 200] [--repeat 3]``. Prints:

* the batched step of ``--agents`` UAVs with 36 rays on env1 (26×26) and the London block, map
  known and observed (RS hard, potential reading): ms per step for all agents — target ≤ 1 ms on
  one core — beside the same agents stepped as single gymnasium envs (the per-agent Python loop
  the batched form replaces; 10 envs stepped, scaled to all agents);
* the ray casting alone (agents × 36 rays) beside sampled ray marching in numpy at a 0.05-cell step
  (the inexact alternative the exact traversal replaces);
* single-env gymnasium steps per second on fig13, env1 and london;
* the observed-map update: µs per recomputed region (target ≤ 1 ms) beside one full segmentation of
  the same observed map.

Actions are uniform random per agent (seeded), so agents crash and restart often: resets are
included. Times are the best of ``--repeat`` runs in CPU time of this process
(``time.process_time``: on a machine shared with other work wall time mostly measures the queue;
everything here is single-threaded); still noisy on a shared machine, read them as upper bounds.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the checkout this script lives in

from learned.batched_uav import BatchedUAVEnv  # noqa: E402
from learned.rewards import RewardConfig  # noqa: E402
from learned.uavenv import UAVConfig, UAVNavEnv  # noqa: E402
from worldgen.segmentation import segment  # noqa: E402

RS_CFG = RewardConfig(reading="potential", rs="hard")
REF_ENVS = 10  # single envs actually stepped for the per-agent-loop reference (scaled to all agents)


def best(fn, repeat: int) -> float:
    """Best CPU time of this process over ``repeat`` runs (seconds; everything here is single-threaded)."""
    ts = []
    for _ in range(repeat):
        t = time.process_time()
        fn()
        ts.append(time.process_time() - t)
    return min(ts)


def marching(occ: np.ndarray, xy: np.ndarray, angles: np.ndarray, cap: float, step: float = 0.05) -> np.ndarray:
    """Reference: sample every ray at ``step`` cells until an obstacle cell or the frame (cell units)."""
    H, W = occ.shape
    t = np.arange(0.0, cap + step, step)
    px = xy[:, None, None, 0] + np.cos(angles)[None, :, None] * t
    py = xy[:, None, None, 1] + np.sin(angles)[None, :, None] * t
    out = (px < 0) | (py < 0) | (px >= W) | (py >= H)
    r = np.clip(py.astype(np.int64), 0, H - 1)
    c = np.clip(px.astype(np.int64), 0, W - 1)
    hit = out | occ[r, c]
    first = np.where(hit.any(axis=2), hit.argmax(axis=2), len(t) - 1)
    return t[first]


def batched(name: str, mp: str, agents: int, steps: int, repeat: int) -> tuple[float, float]:
    env = BatchedUAVEnv(name, agents, UAVConfig(map=mp, reward=RS_CFG), seeds=range(agents))
    env.reset()
    acts = [env.sample_actions() for _ in range(steps)]

    def run() -> None:
        for a in acts:
            env.step(a)

    run()
    ms = best(run, repeat) / steps * 1e3
    k = min(agents, REF_ENVS)
    singles = [UAVNavEnv(name, config=UAVConfig(map=mp, reward=RS_CFG)) for _ in range(k)]
    for e in singles:
        e.reset()
    n_ref = max(5, steps // 4)

    def run_ref() -> None:
        for a in acts[:n_ref]:
            for e, act in zip(singles, a):
                _, _, term, trunc, _ = e.step(act)
                if term or trunc:
                    e.reset()

    ref = best(run_ref, 1) / n_ref * 1e3 * agents / k
    return ms, ref


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--agents", type=int, default=100)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    M = a.agents

    print(f"batched step, {M} agents x 36 rays (ms per step for all agents; target <= 1 ms)")
    for name in ("env1", "london"):
        for mp in ("known", "observed"):
            ms, ref = batched(name, mp, M, a.steps, a.repeat)
            print(f"  {name:7s} map={mp:8s} {ms:7.3f} ms   ({M} single envs, scaled from {min(M, REF_ENVS)}: "
                  f"{ref:7.2f} ms, {ref / ms:5.1f}x)", flush=True)

    print(f"ray casting alone, {M} positions x 36 rays (ms)")
    for name in ("env1", "london"):
        env = UAVNavEnv(name)
        core = env.core
        rng = np.random.default_rng(0)
        free = np.argwhere(~core.world.occ)
        cells = free[rng.integers(len(free), size=M)]
        xy = (cells[:, ::-1] + 0.5) * core.world.cell_size
        t = best(lambda: [core.rays.cast(xy) for _ in range(100)], a.repeat) / 100 * 1e3
        s = core.world.cell_size
        ref = best(lambda: marching(core.world.occ, xy / s, core.rays.angles, core.sensor_range / s), a.repeat) * 1e3
        kind = "exact traversal" if core.cw.from_cells else "exact bucketed edges"
        print(f"  {name:7s} {kind:21s} {t:7.3f} ms   (sampled marching at 0.05 cell on the raster: {ref:7.2f} ms)",
              flush=True)

    print("single gymnasium env (steps per second, random actions, resets included)")
    for name in ("fig13", "env1", "london"):
        env = UAVNavEnv(name)
        env.reset(seed=0)
        env.action_space.seed(0)
        acts = [env.action_space.sample() for _ in range(2000)]

        def run() -> None:
            for act in acts:
                _, _, term, trunc, _ = env.step(act)
                if term or trunc:
                    env.reset()

        print(f"  {name:7s} {len(acts) / best(run, a.repeat):8.0f} steps/s", flush=True)

    print("observed-map update (us per recomputed region; target <= 1000 us)")
    for name in ("env1", "london"):
        env = BatchedUAVEnv(name, M, UAVConfig(map="observed", reward=RS_CFG), seeds=range(M))
        env.reset()
        core, om = env.core, env.core.observed
        rng = np.random.default_rng(1)
        free = np.argwhere(~core.world.occ)
        batches = []
        for _ in range(20):
            cells = free[rng.integers(len(free), size=M)]
            batches.append(core.rays.cast((cells[:, ::-1] + 0.5) * core.world.cell_size)[1])
        om.reset(np.ones(M, dtype=bool))
        om.observe(batches[0])
        om.reset(np.ones(M, dtype=bool))
        t0 = time.process_time()
        redone = sum(om.observe(h) for h in batches)
        dt = time.process_time() - t0
        full = best(lambda: segment(om.occ[0], RS_CFG.segmentation, goal=core.world.goal).multiplier(core.world.goal),
                    a.repeat)
        K = om.table.shape[1]
        print(f"  {name:7s} {dt / max(redone, 1) * 1e6:7.2f} us/region over {redone} regions "
              f"(one full segmentation of a {K}-region observed map: {full * 1e3:6.2f} ms)", flush=True)


if __name__ == "__main__":
    main()
