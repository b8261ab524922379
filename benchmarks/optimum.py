"""Benchmark the exact optimum (learned.optimum) and the random-walk reach probability (learned.reach).

Run ``PYTHONPATH=. python benchmarks/optimum.py`` from the repository root (options: ``--help``).
In one run it times, on a trap world of side ``--size`` (default 1024) and per reading
(traditional, cumulative literal and potential):

- building the transition table from the env's dynamics and step reward (``transition_table``);
- the numba solver (policy iteration with Gauss–Seidel sweeps) to the default tolerance;
- the greedy rollout;

and, as the reference measured in the same run, plain vectorised-numpy Jacobi value iteration on
the same table, timed per sweep and run to the same tolerance on a ``--ref-size`` world (its sweep
count grows with γ^-sweeps, hundreds for the literal reading's hovering loops). Each timing is the
minimum of ``--repeat`` runs. The machine is shared: read the figures as upper bounds.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from learned.gridenv import greedy_rollout, grid_dynamics
from learned.optimum import transition_table, value_iteration
from learned.reach import reach_probability
from learned.rewards import RewardConfig, build_grid_reward
from worldgen.registry import load_world

console = Console(width=150)
READINGS = {"traditional": RewardConfig(model="traditional"),
            "literal": RewardConfig(model="cumulative", reading="literal"),
            "potential": RewardConfig(model="cumulative", reading="potential", goal_phi="map")}


def best_of(repeat: int, fn):  # type: ignore[no-untyped-def]
    out, best = None, np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def jacobi(table, gamma: float, tol: float, max_sweeps: int) -> tuple[np.ndarray, int]:  # type: ignore[no-untyped-def]
    """Plain value iteration in numpy, same stopping rule as plain VI (change <= tol (1 − γ) / γ)."""
    v = np.zeros(table.active.shape[0])
    cont = ~table.terminal
    for k in range(1, max_sweeps + 1):
        new = np.where(table.active, (table.reward + gamma * np.where(cont, v[table.next_state], 0.0)).max(1), 0.0)
        delta = np.abs(new - v).max()
        v = new
        if delta <= tol * (1 - gamma) / gamma:
            return v, k
    return v, max_sweeps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--ref-size", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    world = load_world(f"trap:size={args.size},seed=1")
    small = load_world(f"trap:size={args.ref_size},seed=1")
    warm = load_world("fig13")
    value_iteration(transition_table(grid_dynamics(warm), build_grid_reward(warm, READINGS["literal"]), True),
                    grid_dynamics(warm), 0.95)
    tab = Table(title=f"exact optimum, trap:size={args.size} ({args.size ** 2} cells), best of {args.repeat}")
    for col in ("reading", "table s", "solve s", "rounds/sweeps", "rollout s", "outcome",
                f"numpy Jacobi {args.ref_size}²: sweeps, s", f"ours {args.ref_size}² s"):
        tab.add_column(col)
    for name, cfg in READINGS.items():
        reward = build_grid_reward(world, cfg)
        dyn = grid_dynamics(world, reward)
        table, t_table = best_of(args.repeat, lambda: transition_table(dyn, reward, True))
        vi, t_solve = best_of(args.repeat, lambda: value_iteration(table, dyn, cfg.gamma))
        policy = vi.q.argmax(1)
        roll, t_roll = best_of(1, lambda: greedy_rollout(dyn, lambda s: policy[s], 1, 2 * sum(world.shape)))
        r_small = build_grid_reward(small, cfg)
        d_small = grid_dynamics(small, r_small)
        t_small = transition_table(d_small, r_small, True)
        (vj, sweeps), t_jac = best_of(1, lambda: jacobi(t_small, cfg.gamma, 1e-9, 20_000))
        vs, t_ours = best_of(args.repeat, lambda: value_iteration(t_small, d_small, cfg.gamma))
        assert np.abs(vj - vs.values).max() < 1e-7
        tab.add_row(name, f"{t_table:.2f}", f"{t_solve:.2f}", f"{vi.evaluations}/{vi.sweeps}", f"{t_roll:.2f}",
                    roll.outcomes[0].value, f"{sweeps}, {t_jac:.2f}", f"{t_ours:.3f}")
    console.print(tab)
    for crash, cap in (("end", None), ("refuse", "HW")):
        w = load_world("env1")
        r, t = best_of(args.repeat, lambda: reach_probability(w, crash, cap))
        console.print(f"reach env1 crash={crash} cap={r.step_cap}: {r.probability:.3g} in {t * 1e3:.1f} ms")
    w = load_world(f"trap:size={args.ref_size},seed=1")
    r, t = best_of(1, lambda: reach_probability(w, "refuse", "HW"))
    console.print(f"reach trap:size={args.ref_size} crash=refuse cap={r.step_cap} ({r.steps} steps): "
                  f"{r.probability:.3g} in {t:.2f} s")


if __name__ == "__main__":
    main()
