"""The step reward of the continuous world, through the one reward module (:mod:`learned.rewards`).

The value of a position is the POMDP cumulative reward of :class:`learned.rewards.ContinuousReward`
(its summed-area table, evaluated by a numba loop of the same formula: ``ContinuousReward.at``
costs about a millisecond per call in numpy overhead, the whole budget of a batched step; the
tests check the two agree) (eq. 8–9 with areas: ``S`` the l-square's area, ``Obs`` the exact obstacle area of the *true* map
in it; zero under the traditional model), after region segmentation (eq. 10 hard / eq. 11 soft,
the formula of :func:`learned.rewards._apply_rs`) with the Markov multiplier of the cell holding the
position: that of the true map (``map = known``) or the agent's own observed map
(``map = observed``, :mod:`learned.observed_map`), passed per position.

The per-step readings are the grid env's (``learned.rewards.GridReward.step_reward``), dispatched
on ``RewardConfig.reading`` through :data:`READINGS` so a new reading plugs in as one function:

* ``literal``: ``R(s')``; ``R_crash`` on a crash, ``R_reach`` on reaching the goal.
* ``potential``: ``γ Φ(s') − Φ(s)`` with ``Φ`` the value; reaching earns ``R_reach + γ Φ(goal) − Φ(s)``
  with ``Φ(goal)`` set by ``RewardConfig.goal_phi`` (``zero``: the textbook terminal potential;
  ``map``: the value at the goal centre, the fix of issue 13: with ``zero`` the step into the goal
  pays ``R_reach − Φ(s) ≈ 1 − 4.5`` in open space and the goal looks like a penalty); a crash that
  ends the episode ``R_crash − Φ(s)``, a refused crash (the UAV stays at ``s``)
  ``R_crash + (γ − 1) Φ(s)``.
* ``increment``: the map read as the running total of the reward, so a step earns ``Φ(s') − Φ(s)``
  without γ; reaching earns ``R_reach + Φ(goal) − Φ(s)`` (``goal_phi`` default ``map``), a crash that
  ends the episode ``R_crash − Φ(s)``, a refused crash ``R_crash``.

``Φ(s)`` is passed in, not recomputed: the env keeps each agent's potential from the step that
reached ``s``. With a known map that is the same number; with an observed map it is the potential
under the map the agent had then, which makes the shaped return telescope exactly even while the
map grows (Σ γ^t (γΦ_{t+1} − Φ_t) = γ^T Φ_T − Φ_0).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable

import numpy as np
from numba import njit

from worldgen.errors import ParameterError
from worldgen.world import World

from .rewards import ContinuousReward, RewardConfig, _apply_rs, literal_step_reward, shaped_step_reward

@njit(cache=True, inline="always")
def _sat_at(P, Y, X) -> float:
    H = P.shape[0] - 1
    W = P.shape[1] - 1
    Y = min(max(Y, 0.0), float(H))
    X = min(max(X, 0.0), float(W))
    i = min(int(math.floor(Y)), H - 1)
    j = min(int(math.floor(X)), W - 1)
    fy = Y - i
    fx = X - j
    return ((1 - fy) * ((1 - fx) * P[i, j] + fx * P[i, j + 1])
            + fy * ((1 - fx) * P[i + 1, j] + fx * P[i + 1, j + 1]))


@njit(cache=True)
def _cumulative(P, xy, cs, hs, C, d_floor, gx, gy, out):
    """The formula of ``ContinuousReward.at`` without RS, one position at a time (cell units inside)."""
    S = (2 * hs) ** 2
    for m in range(xy.shape[0]):
        X = xy[m, 0] / cs
        Y = xy[m, 1] / cs
        free = (_sat_at(P, Y + hs, X + hs) - _sat_at(P, Y - hs, X + hs)
                - _sat_at(P, Y + hs, X - hs) + _sat_at(P, Y - hs, X - hs))
        obs = max(S - free, 0.0)
        d = max(math.hypot(X - gx, Y - gy), d_floor)
        out[m] = C * S / (d * (1.0 + obs))


@njit(cache=True)
def _multiplier_at(maps, per_position, xy, cs, out):
    """``out[m]`` = the RS multiplier of the cell holding position ``xy[m]`` (metres; clipped to the
    map) in ``maps[m]`` (one map per position) or ``maps[0]`` (one map for all)."""
    H = maps.shape[1]
    W = maps.shape[2]
    for m in range(xy.shape[0]):
        r = min(max(int(xy[m, 1] / cs), 0), H - 1)  # truncation = floor once clipped
        c = min(max(int(xy[m, 0] / cs), 0), W - 1)
        out[m] = maps[m if per_position else 0, r, c]


Reading = Callable[[RewardConfig, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool, float], np.ndarray]


def _literal(cfg: RewardConfig, phi_prev: np.ndarray, value_next: np.ndarray, crashed: np.ndarray,
             reached: np.ndarray, crash_ends: bool, phi_goal: float) -> np.ndarray:
    return literal_step_reward(cfg, value_next, crashed, reached)


def _shaped(cfg: RewardConfig, phi_prev: np.ndarray, value_next: np.ndarray, crashed: np.ndarray,
            reached: np.ndarray, crash_ends: bool, phi_goal: float) -> np.ndarray:
    """The potential and increment readings: the grid's formula (``shaped_step_reward``)."""
    return shaped_step_reward(cfg, phi_prev, value_next, crashed, reached, crash_ends, phi_goal)


#: Step-reward formula of each ``RewardConfig.reading`` the continuous world implements.
READINGS: dict[str, Reading] = {"literal": _literal, "potential": _shaped, "increment": _shaped}


class UAVReward:
    """Values of positions and step rewards of the continuous world under one :class:`RewardConfig`."""

    def __init__(self, world: World, cfg: RewardConfig = RewardConfig(), crash_ends: bool = True) -> None:
        if not isinstance(cfg, RewardConfig):
            raise ParameterError(f"reward config must be a learned.rewards.RewardConfig, got {type(cfg).__name__}")
        if cfg.reading not in READINGS:
            raise ParameterError(f"reward reading {cfg.reading!r} is not implemented in the continuous world "
                                 f"(implemented: {', '.join(READINGS)})")
        if cfg.rs != "none" and cfg.rs_reading != "markov":
            raise ParameterError("the continuous world implements the markov RS reading only, "
                                 f"got rs_reading={cfg.rs_reading!r}")
        self.world = world
        self.cfg = cfg
        self.crash_ends = bool(crash_ends)
        self._formula = READINGS[cfg.reading]
        self._base = ContinuousReward(world, replace(cfg, rs="none")) if cfg.model == "cumulative" else None
        self.known_multiplier: np.ndarray | None = None
        if cfg.rs != "none":
            self.known_multiplier = ContinuousReward(world, cfg).multiplier
        #: Φ(goal) of the shaped readings: the value at the goal centre (``goal_phi = map``) or 0.
        self.phi_goal = 0.0
        if cfg.goal_phi == "map":
            self.phi_goal = float(self.value(np.asarray(world.cell_to_xy(world.goal), dtype=np.float64))[0])

    @property
    def uses_rs(self) -> bool:
        return self.cfg.rs != "none"

    def value(self, xy: np.ndarray, multiplier: np.ndarray | None = None) -> np.ndarray:
        """R after RS at positions (K, 2) metres; ``multiplier`` the per-position RS multiplier (K,)
        (None: the known map's)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self._base is None:
            return np.zeros(len(p))
        base = np.empty(len(p))
        gr, gc = self.world.goal
        _cumulative(self._base.sat, np.ascontiguousarray(p), self.world.cell_size, self.cfg.l + 0.5, self.cfg.C,
                    self.cfg.d_floor, gc + 0.5, gr + 0.5, base)
        if not self.uses_rs:
            return base
        if multiplier is None:
            multiplier = self.multiplier_at(self.known_multiplier, p)
        return _apply_rs(base, np.asarray(multiplier), self.cfg)

    def multiplier_at(self, maps: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """The multiplier of the cell holding each position ``xy`` (K, 2) metres: in ``maps`` (H, W),
        one map for all, or ``maps[k]`` of ``maps`` (K, H, W), one map per position."""
        p = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        per_position = maps.ndim == 3
        out = np.empty(len(p), dtype=maps.dtype)
        _multiplier_at(maps if per_position else maps[None], per_position, p, self.world.cell_size, out)
        return out

    def step(self, phi_prev: np.ndarray, value_next: np.ndarray, crashed: np.ndarray,
             reached: np.ndarray) -> np.ndarray:
        """Reward of each transition: ``phi_prev`` = Φ(s), ``value_next`` = R(s') (ignored on a crash
        or a reach)."""
        return np.asarray(self._formula(self.cfg, np.asarray(phi_prev, dtype=np.float64),
                                        np.asarray(value_next, dtype=np.float64), np.asarray(crashed, dtype=bool),
                                        np.asarray(reached, dtype=bool), self.crash_ends, self.phi_goal),
                          dtype=np.float64)
