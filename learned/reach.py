"""The exact probability that the ε = 1 behaviour finds the goal in one episode.

A learner can only learn to reach a goal its exploration finds. With ε = 1 the behaviour is the
uniform random walker: each step one of the 8 moves with probability 1/8. This module computes,
without sampling, the probability that it reaches the goal within one episode under the env's
exploration settings:

- ``crash``: ``end`` (a crash ends the episode, the walker fails) or ``refuse`` (the walker stays);
- ``step_cap``: the episode's step cap (None = the env's 2 (H + W), ``"HW"`` = H·W, or a number);
- ``start``: ``fixed`` (the world's start) or ``random`` (exploring starts: the average over the
  cells :class:`learned.gridenv.ExploringStarts` draws from uniformly, the free non-goal cells).

Backward dynamic programming over the steps left: with ``h_t(s)`` the probability of reaching the
goal within ``t`` steps from cell ``s``, ``h_0 = 0`` and
``h_t(s) = 1/8 Σ_a [1 if a reaches the goal; 0 if a crashes and crashes end; h_{t−1}(s') else]``
(``s' = s`` for a refused crash), the moves and their outcomes taken from the env's own
:meth:`learned.gridenv.GridDynamics.step`. One step costs O(8 · cells), so all start cells come at
once. Beside it runs ``u_t(s)``, the probability of still walking after ``t`` steps: the answer for
any cap ``T ≥ t`` lies in ``[h_t, h_t + u_t]``, so the recursion stops early once that bracket is
within ``rtol`` of ``h_t`` (a crash-ending walk dies within a few hundred steps) and is otherwise
exact at the cap. The cost is O(8 · cells · steps): with refused crashes and a cap of H·W that is
O(cells²), seconds at 64², minutes at 256².
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from worldgen.errors import ParameterError
from worldgen.world import World

from .gridenv import ExploringStarts, GridDynamics, resolve_step_cap
from .modes import check_crash, check_start

__all__ = ["Reach", "reach_probability", "random_walk_tables"]

_CONTINUE, _REACH, _DEAD = 0, 1, 2


def random_walk_tables(dyn: GridDynamics, crash_ends: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(next cell (n, 8), kind (n, 8): continue / reach / dead, active (n,)) from the env's dynamics."""
    n = dyn.num_cells
    cells = np.arange(n, dtype=np.int64)
    nxt = np.empty((n, 8), dtype=np.int64)
    kind = np.full((n, 8), _CONTINUE, dtype=np.int8)
    for a in range(8):
        s2, crashed, reached = dyn.step(cells, np.full(n, a, dtype=np.int64))
        nxt[:, a] = s2
        kind[reached, a] = _REACH
        if crash_ends:
            kind[crashed & ~reached, a] = _DEAD
    active = ~dyn.occ.reshape(-1) & (cells != dyn.goal_flat)
    return nxt, kind, active


@njit(cache=True)
def _walk(nxt, kind, active, weight, cap, rtol):  # type: ignore[no-untyped-def]
    """Backward recursion (module docstring); returns (p, still walking, steps done)."""
    n = active.shape[0]
    h = np.zeros(n)
    u = np.zeros(n)
    for s in range(n):
        if active[s]:
            u[s] = 1.0
    h2 = np.zeros(n)
    u2 = np.zeros(n)
    p = 0.0
    rest = 1.0
    t = 0
    while t < cap:
        for s in range(n):
            if not active[s]:
                continue
            hs = 0.0
            us = 0.0
            for a in range(8):
                k = kind[s, a]
                if k == 1:
                    hs += 1.0
                elif k == 0:
                    hs += h[nxt[s, a]]
                    us += u[nxt[s, a]]
            h2[s] = hs * 0.125
            u2[s] = us * 0.125
        h, h2 = h2, h
        u, u2 = u2, u
        t += 1
        p = 0.0
        rest = 0.0
        for s in range(n):
            p += weight[s] * h[s]
            rest += weight[s] * u[s]
        if rest <= rtol * p:
            break
    return p, rest, t


@dataclass(frozen=True)
class Reach:
    """``probability`` of finding the goal in one ε = 1 episode; ``bound`` the most the exact value at
    the cap can exceed it (0 when the recursion ran to the cap); ``steps`` the steps computed."""

    probability: float
    bound: float
    steps: int
    step_cap: int
    crash: str
    start: str

    def summary(self) -> dict[str, Any]:
        return {"probability": self.probability, "bound": self.bound, "steps": self.steps,
                "step_cap": self.step_cap, "crash": self.crash, "start": self.start}


def reach_probability(world: World, crash: str = "end", step_cap: Any = None, start: str = "fixed",
                      rtol: float = 1e-9) -> Reach:
    """The exact probability that a uniform random walker reaches the goal in one episode (module docstring)."""
    check_crash(crash)
    check_start(start)
    if not rtol >= 0:
        raise ParameterError(f"reach tolerance must be >= 0, got {rtol}")
    cap = resolve_step_cap(world, step_cap)
    dyn = GridDynamics.from_world(world)
    nxt, kind, active = random_walk_tables(dyn, crash == "end")
    weight = np.zeros(dyn.num_cells)
    if start == "fixed":
        if dyn.start_flat == dyn.goal_flat:
            return Reach(1.0, 0.0, 0, cap, crash, start)
        weight[dyn.start_flat] = 1.0
    else:
        cells = ExploringStarts(dyn, [0]).cells
        weight[cells] = 1.0 / cells.size
    p, rest, steps = _walk(nxt, kind, active, weight, int(cap), float(rtol))
    return Reach(float(p), 0.0 if steps >= cap else float(rest), int(steps), cap, crash, start)
