"""The shared no-progress (trap) detector, used alike by APF, APF-RS, the evaluation harness and agents.

It takes a geodesic cost-to-go field (H×W, inf where unreachable, e.g. from
``worldgen.distance.distance_field``) as input and never computes it, so every caller judges
progress against the same field. A run is *trapped* (DESIGN.md "Evaluation") when:

- ``stall``: over the last ``window`` steps the best cost-to-go reached did not improve on the best
  before them by at least ``min_gain`` (cell units);
- ``revisit``: the policy came back to a state it was in at least ``min_gap`` steps earlier: a
  position within ``revisit_tol`` metres of an earlier one, with the same ``key`` (the part of the
  policy's state that is not the position, e.g. APF-RS's current target; default: none). A
  deterministic policy that revisits a state loops forever;
- ``step_cap``: the step cap was hit before reaching the goal.

A point's cost-to-go is the field value of the cell holding it. :class:`ProgressMonitor` is
incremental (one ``update`` per step); :func:`detect` judges a whole recorded trajectory with the
same rules and gives the same verdict.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

__all__ = ["ProgressMonitor", "ProgressParams", "Verdict", "detect", "cost_at"]


@dataclass(frozen=True)
class ProgressParams:
    """Trap-test settings. ``window`` and ``min_gap`` in steps, ``min_gain`` in cells, ``revisit_tol`` in metres.

    ``revisit_tol=None`` means a quarter of the cell size; ``revisit_tol=0`` disables the revisit test.
    """

    window: int = 200
    min_gain: float = 0.5
    revisit_tol: float | None = None
    min_gap: int = 4

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ParameterError(f"progress window must be >= 1 step, got {self.window}")
        if not (np.isfinite(self.min_gain) and self.min_gain >= 0):
            raise ParameterError(f"progress min_gain must be >= 0 cells, got {self.min_gain}")
        if self.revisit_tol is not None and not (np.isfinite(self.revisit_tol) and self.revisit_tol >= 0):
            raise ParameterError(f"revisit tolerance must be >= 0 m, got {self.revisit_tol}")
        if self.min_gap < 1:
            raise ParameterError(f"revisit min_gap must be >= 1 step, got {self.min_gap}")


@dataclass(frozen=True)
class Verdict:
    """Why a run is trapped: ``reason`` in {"stall", "revisit", "step_cap"} and the step it was decided at."""

    reason: str
    step: int
    detail: str = ""


def cost_at(field: np.ndarray, cell_size: float, xy: np.ndarray) -> np.ndarray:
    """Cost-to-go (cells) of points (K,2) metres: the field value of the holding cell (inf outside)."""
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    r = np.floor(p[:, 1] / cell_size).astype(np.int64)
    c = np.floor(p[:, 0] / cell_size).astype(np.int64)
    h, w = field.shape
    ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
    out = np.full(len(p), np.inf)
    out[ok] = field[r[ok], c[ok]]
    return out


class ProgressMonitor:
    """Incremental trap test. Call :meth:`update` with each new position (the start first).

    Returns a :class:`Verdict` as soon as the run is trapped, else None.
    """

    def __init__(self, field: np.ndarray, cell_size: float, params: ProgressParams = ProgressParams(),
                 step_cap: int | None = None) -> None:
        self.field = np.asarray(field, dtype=float)
        self.cell_size = float(cell_size)
        self.params = params
        self.step_cap = step_cap
        self.tol = 0.25 * self.cell_size if params.revisit_tol is None else float(params.revisit_tol)
        self._arr = np.empty((1024, 2))
        self._keys = np.empty(1024, dtype=np.int64)
        self._best: list[float] = []  # best cost-to-go up to and including each step

    @property
    def steps(self) -> int:
        """Number of moves so far (positions recorded minus one)."""
        return max(len(self._best) - 1, 0)

    def update(self, x: float, y: float, key: int = 0) -> Verdict | None:
        n = len(self._best)
        if n == self._arr.shape[0]:
            self._arr = np.concatenate([self._arr, np.empty_like(self._arr)])
            self._keys = np.concatenate([self._keys, np.empty_like(self._keys)])
        self._arr[n] = (x, y)
        self._keys[n] = key
        cost = float(cost_at(self.field, self.cell_size, np.array([x, y]))[0])
        self._best.append(min(cost, self._best[-1]) if self._best else cost)
        step = n  # moves made so far
        p = self.params
        if self.tol > 0 and n - p.min_gap >= 0:
            old = self._arr[: n - p.min_gap + 1]
            d2 = ((old - (x, y)) ** 2).sum(axis=1)
            hits = np.flatnonzero((d2 <= self.tol * self.tol) & (self._keys[: n - p.min_gap + 1] == key))
            if len(hits):
                return Verdict("revisit", step, f"step {step} returns within {self.tol:.3g} m of step {int(hits[0])}")
        if step >= p.window:
            before = self._best[step - p.window]
            now = self._best[step]
            if not (before - now >= p.min_gain):
                return Verdict("stall", step, f"best cost-to-go improved by {before - now:.3g} cells over the last "
                                              f"{p.window} steps (< {p.min_gain})")
        if self.step_cap is not None and step >= self.step_cap:
            return Verdict("step_cap", step, f"step cap {self.step_cap} hit")
        return None


def detect(field: np.ndarray, cell_size: float, trajectory: np.ndarray, params: ProgressParams = ProgressParams(),
           keys: np.ndarray | None = None, step_cap: int | None = None) -> Verdict | None:
    """Judge a recorded trajectory (K,2 metres, one point per step) with the :class:`ProgressMonitor` rules.

    Returns the first trap verdict, or None when the trajectory shows no trap.
    """
    t = np.asarray(trajectory, dtype=float).reshape(-1, 2)
    k = np.zeros(len(t), dtype=np.int64) if keys is None else np.asarray(keys, dtype=np.int64).reshape(-1)
    if len(k) != len(t):
        raise ParameterError(f"keys has {len(k)} entries for {len(t)} trajectory points")
    mon = ProgressMonitor(field, cell_size, params, step_cap)
    for (x, y), kk in zip(t.tolist(), k.tolist()):
        v = mon.update(x, y, kk)
        if v is not None:
            return v
    return None
