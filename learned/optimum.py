"""The exact optimum of the grid MDP under a reward configuration (value iteration).

What a learned row's reward asks for, computed exactly: the optimal values ``V*`` of every state,
the greedy policy ``π*(s) = argmax_a Q*(s, a)``, and the outcome of rolling ``π*`` out from the
world's start, scored like every grid agent (:func:`learned.gridenv.greedy_rollout`: ``reached``,
``crashed``, or ``trapped`` on a revisited state or the step cap; the evaluation harness rechecks
the same path). If the optimum is trapped, the reward itself makes the trap; no learner that
maximises it can do better.

The MDP is the env's own: states are :class:`learned.gridenv.GridDynamics` state ids (the cell, and
the entry border under the entry RS reading), the 8 moves with the move rule, and the reward of
every (state, action) is :func:`learned.gridenv.transition_reward` of the env's own transition —
the step reward has one implementation, in :mod:`learned.rewards`. Reaching the goal is terminal,
a crash too with ``crash="end"``; with ``crash="refuse"`` a crash leaves the agent where it was.
The discount is the reward config's γ (the harness gives the agent the same γ).

The step cap is not part of the values: the trainers bootstrap at the cap (a truncation, not a
terminal), so the fixed point they learn toward is the infinite-horizon ``Q*`` solved here. The
cap is applied, as for the agents, to the greedy rollout.

Solver (numba): policy iteration accelerated by Gauss–Seidel sweeps. A deterministic policy on a
deterministic MDP is a functional graph, so its values are computed exactly in O(S) (chains to a
terminal, a valued state or a cycle, whose value is its discounted reward over ``1 − γ^L``). Each
round evaluates the current greedy policy exactly, then runs four Gauss–Seidel sweeps (row-major and
column-major, each forward and backward, so values travel along any direction within a round) and
takes the greedy policy again. Starting from a policy's own values, ``T V ≥ V`` holds throughout, so
the values rise monotonically to ``V*``; it stops when the Bellman residual ``max(T V − V)`` is at
most ``tol (1 − γ)``, which bounds ``V* − V`` by ``tol``. Hovering rewards (the literal reading)
make plain value iteration converge only at rate γ per sweep (hundreds of sweeps); the exact
evaluation values a hovering cycle at once. With γ = 1 a reward that pays for loops has no finite
optimum: the solver is then plain Gauss–Seidel and stops at ``max_sweeps`` with
``converged = False``.

Precision: values are float64. Far from the goal of a large world the reach reward's share of the
value, ``γ^k R_reach``, falls below the rounding of the potential term (k ≳ 700 moves for γ = 0.95),
and the potential reading's Q values of different moves then tie numerically; the rollout reports
what the float64 argmax does there, as any float learner would face.
Ties between actions go to the first in the paper's move order (``np.argmax``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from worldgen.distance import distance_field
from worldgen.errors import ParameterError
from worldgen.grid import path_length
from worldgen.planning import Outcome
from worldgen.world import World

from .gridenv import GridDynamics, greedy_rollout, grid_dynamics, resolve_step_cap, transition_reward
from .modes import check_crash
from .rewards import RewardConfig, build_grid_reward

__all__ = ["TransitionTable", "Optimum", "transition_table", "value_iteration", "solve"]


@dataclass(frozen=True)
class TransitionTable:
    """Every (state, action) of the grid MDP: next state, reward, whether it ends the episode.

    ``active`` marks the states an agent can act in (free, non-goal cells); the others keep value 0.
    """

    next_state: np.ndarray   # (S, 8) int64
    reward: np.ndarray       # (S, 8) float64
    terminal: np.ndarray     # (S, 8) bool
    active: np.ndarray       # (S,) bool


def transition_table(dynamics: GridDynamics, reward: Any, crash_ends: bool) -> TransitionTable:
    """The table from the env's own dynamics and step reward, one action at a time (memory O(S))."""
    s = dynamics.num_states
    states = np.arange(s, dtype=np.int64)
    nxt = np.empty((s, 8), dtype=np.int64)
    rew = np.empty((s, 8), dtype=np.float64)
    term = np.empty((s, 8), dtype=bool)
    for a in range(8):
        tr = dynamics.transition(states, np.full(s, a, dtype=np.int64))
        nxt[:, a] = tr.next_state
        rew[:, a] = transition_reward(reward, tr, crash_ends).reshape(s)
        term[:, a] = tr.reached | (tr.crashed & crash_ends)
    cells = dynamics.cells(states)
    active = ~dynamics.occ.reshape(-1)[cells] & (cells != dynamics.goal_flat)
    return TransitionTable(nxt, rew, term, active)


@njit(cache=True)
def _sweep(nxt, rew, order, v, gamma):  # type: ignore[no-untyped-def]
    """One Gauss–Seidel sweep over ``order`` in place; returns the largest change."""
    delta = 0.0
    for i in range(order.shape[0]):
        s = order[i]
        best = -np.inf
        for a in range(8):
            q = rew[s, a] + gamma * v[nxt[s, a]]
            if q > best:
                best = q
        d = abs(best - v[s])
        if d > delta:
            delta = d
        v[s] = best
    return delta


@njit(cache=True)
def _greedy(nxt, rew, ids, v, gamma, policy):  # type: ignore[no-untyped-def]
    """Greedy policy of ``v`` at ``ids`` (first best action) in place; returns max(T v − v)."""
    residual = -np.inf
    for i in range(ids.shape[0]):
        s = ids[i]
        best = -np.inf
        arg = 0
        for a in range(8):
            q = rew[s, a] + gamma * v[nxt[s, a]]
            if q > best:
                best = q
                arg = a
        policy[s] = arg
        if best - v[s] > residual:
            residual = best - v[s]
    return residual


@njit(cache=True)
def _evaluate(nxt, rew, policy, ids, active, v, gamma):  # type: ignore[no-untyped-def]
    """Exact value of a deterministic policy (γ < 1) in place, O(S).

    Each state has one successor, so following successors ends at a terminal (the sink), a state
    already valued, or a cycle, whose first state's value is the cycle's discounted reward over
    (1 − γ^L); the chain is then valued backwards."""
    n = active.shape[0]
    status = np.zeros(n + 1, dtype=np.int8)   # 0 unvalued, 1 on the chain, 2 valued
    status[n] = 2
    for s in range(n):
        if not active[s]:
            status[s] = 2
    pos = np.zeros(n, dtype=np.int64)
    chain = np.empty(n, dtype=np.int64)
    for i in range(ids.shape[0]):
        s = ids[i]
        top = 0
        while status[s] == 0:
            status[s] = 1
            pos[s] = top
            chain[top] = s
            top += 1
            s = nxt[s, policy[s]]
        if status[s] == 1:
            p = pos[s]
            total = 0.0
            g = 1.0
            for k in range(p, top):
                c = chain[k]
                total += g * rew[c, policy[c]]
                g *= gamma
            v[s] = total / (1.0 - g)
            status[s] = 2
            for k in range(top - 1, p, -1):
                c = chain[k]
                v[c] = rew[c, policy[c]] + gamma * v[nxt[c, policy[c]]]
                status[c] = 2
            top = p
        for k in range(top - 1, -1, -1):
            c = chain[k]
            v[c] = rew[c, policy[c]] + gamma * v[nxt[c, policy[c]]]
            status[c] = 2


def _sweep_orders(dynamics: GridDynamics, active: np.ndarray) -> np.ndarray:
    """(4, K) active states in row-major and column-major order, each forward and backward."""
    h, w = dynamics.shape
    ids = np.flatnonzero(active)
    cells = dynamics.cells(ids)
    r, c = np.divmod(cells, w)
    row_major = ids[np.argsort(cells, kind="stable")]
    col_major = ids[np.argsort(c * h + r, kind="stable")]
    return np.ascontiguousarray(np.stack([row_major, row_major[::-1], col_major, col_major[::-1]]))


@dataclass(frozen=True)
class ValueIteration:
    """``values`` V* (S,), ``q`` Q* (S, 8), the sweeps and policy evaluations it took, the final
    Bellman residual max(T V − V) and whether it met the tolerance."""

    values: np.ndarray
    q: np.ndarray
    sweeps: int
    evaluations: int
    residual: float
    converged: bool


def value_iteration(table: TransitionTable, dynamics: GridDynamics, gamma: float, tol: float = 1e-9,
                    max_sweeps: int = 100_000) -> ValueIteration:
    """V* and Q* of ``table`` to within ``tol`` (module docstring: the solver, γ = 1)."""
    if not 0 < gamma <= 1:
        raise ParameterError(f"discount gamma={gamma}: must be in (0, 1]")
    if not tol > 0:
        raise ParameterError(f"value-iteration tolerance must be > 0, got {tol}")
    n = table.active.shape[0]
    sink = np.int64(n)
    nxt = np.where(table.terminal, sink, table.next_state).astype(np.int64)
    rew = np.ascontiguousarray(table.reward)
    active = np.ascontiguousarray(table.active)
    orders = _sweep_orders(dynamics, active)
    ids = orders[0]
    v = np.zeros(n + 1, dtype=np.float64)
    policy = np.zeros(n, dtype=np.int64)
    sweeps = evaluations = 0
    if gamma < 1:
        thresh = tol * (1.0 - gamma)
        _greedy(nxt, rew, ids, v, gamma, policy)
        residual = np.inf
        while sweeps < max_sweeps:
            _evaluate(nxt, rew, policy, ids, active, v, gamma)
            evaluations += 1
            residual = _greedy(nxt, rew, ids, v, gamma, policy)
            if residual <= thresh:
                break
            for o in orders:
                _sweep(nxt, rew, o, v, gamma)
            sweeps += len(orders)
            _greedy(nxt, rew, ids, v, gamma, policy)
    else:
        thresh = tol
        residual = np.inf
        while sweeps < max_sweeps and residual > thresh:
            residual = _sweep(nxt, rew, orders[sweeps % len(orders)], v, gamma)
            sweeps += 1
    values = v[:n]
    q = rew + gamma * v[nxt]
    return ValueIteration(values, q, int(sweeps), int(evaluations), float(residual), bool(residual <= thresh))


@dataclass(frozen=True)
class Optimum:
    """The exact optimum of one (world, reward, crash mode) and its greedy rollout from the start.

    ``values``/``policy`` are indexed by state id (under the Markov reading, the flat cell);
    ``cell_values`` is V* of each cell with no entry border yet (H×W, NaN on obstacles, 0 at the
    goal). ``start_gap`` is Q* of the best action at the start minus that of the best action
    more than ``tol`` below it (the action gap that a learner's error must stay under; 0 when all
    8 actions tie). ``moves`` and ``length_cells`` describe the rolled-out
    path (start included in ``path``), ``astar_cells`` the geodesic optimum from the start.
    """

    outcome: Outcome
    path: np.ndarray
    moves: int
    length_cells: float
    astar_cells: float
    start_value: float
    start_gap: float
    values: np.ndarray
    policy: np.ndarray
    cell_values: np.ndarray
    sweeps: int
    evaluations: int
    residual: float
    converged: bool
    step_cap: int
    crash: str

    def summary(self) -> dict[str, Any]:
        """The scalar results as a JSON-ready dict."""
        return {"outcome": self.outcome.value, "moves": self.moves, "length_cells": self.length_cells,
                "astar_cells": self.astar_cells, "start_value": self.start_value, "start_gap": self.start_gap,
                "sweeps": self.sweeps, "evaluations": self.evaluations, "residual": self.residual,
                "converged": self.converged, "step_cap": self.step_cap, "crash": self.crash}


def solve(world: World, reward_config: RewardConfig = RewardConfig(), crash: str = "end",
          step_cap: int | str | None = None, tol: float = 1e-9, max_sweeps: int = 100_000,
          reward: Any = None) -> Optimum:
    """The optimum of ``world``'s grid MDP under ``reward_config`` (or a built ``reward``) and ``crash``.

    ``step_cap`` (None, ``"HW"`` or an int; :func:`learned.gridenv.resolve_step_cap`) caps the greedy rollout only
    (module docstring).
    """
    check_crash(crash)
    cap = resolve_step_cap(world, step_cap)
    if reward is None:
        reward = build_grid_reward(world, reward_config)
    cfg = getattr(reward, "cfg", reward_config)
    dyn = grid_dynamics(world, reward)
    table = transition_table(dyn, reward, crash == "end")
    vi = value_iteration(table, dyn, float(cfg.gamma), tol, max_sweeps)
    policy = vi.q.argmax(axis=1).astype(np.int64)
    roll = greedy_rollout(dyn, lambda st: policy[st], 1, cap)
    path = np.asarray(roll.paths[0], dtype=np.int64).reshape(-1, 2)
    h, w = world.shape
    cell_values = vi.values[: h * w].reshape(h, w).copy()
    cell_values[world.occ] = np.nan
    qs = vi.q[dyn.start_state]
    worse = qs[qs < qs.max() - tol]
    gap = float(qs.max() - worse.max()) if worse.size else 0.0
    field = distance_field(world.occ, world.goal)
    return Optimum(outcome=Outcome(roll.outcomes[0]), path=path, moves=len(path) - 1,
                   length_cells=path_length(path), astar_cells=float(field[world.start]),
                   start_value=float(vi.values[dyn.start_state]), start_gap=gap, values=vi.values,
                   policy=policy, cell_values=cell_values, sweeps=vi.sweeps, evaluations=vi.evaluations, residual=vi.residual, converged=vi.converged, step_cap=cap, crash=crash)
