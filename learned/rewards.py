"""Reward models (paper §II–III): traditional, cumulative (eq. 8–9), region segmentation (eq. 10–11).

* ``traditional``: ``R_crash`` on hitting an obstacle or leaving the map, ``R_reach`` on reaching the
  goal, 0 otherwise.
* ``cumulative``: for a free cell ``(x, y)``, ``R = C / (d · D)`` with ``D = (1 + Obs) / S``, where
  ``d`` is the Euclidean distance from the cell's centre to the goal's centre **in cell units**
  (so values do not depend on the cell size), floored at ``d_floor`` so it stays finite; the
  *l-square* of a cell is the ``(2l + 1) × (2l + 1)`` block of cells centred on it, ``S = (2l + 1)²``
  and ``Obs`` the number of obstacle cells in it, **cells outside the map counting as obstacles**.
  In the continuous world (POMDP, :func:`cumulative_at`) the l-square is the axis-aligned square of
  side ``2l + 1`` cells centred on the position, ``S`` its area and ``Obs`` the exact obstacle area
  inside it (outside the map is obstacle), from the integral image of the raster: the integral of a
  piecewise-constant grid over ``[0, Y] × [0, X]`` is the bilinear interpolation of its summed-area
  table, so fractional overlaps at the square's edges are exact. At cell centres both agree.
  Crash and reach keep their traditional values.
* Region segmentation on top of the cumulative model (``rs``): ``hard`` (eq. 10) ``R · m``;
  ``soft`` (eq. 11) ``R`` where ``m = 1`` and ``ω · R · ρ^R`` where ``m = 0``; ``m`` is the
  multiplier of :mod:`worldgen.segmentation` (``rs_reading='markov'``: a function of the cell;
  ``'entry'``: of the cell and the border part the agent entered its region through), on the
  segmentation's ``rs_nodes`` (``paper``, Algorithm 1, the default; or ``components``, parts split
  into their connected pieces, Markov reading only).

Three readings turn the reward map into a per-step reward (DESIGN.md):

* ``literal``: the step ``s → s'`` earns ``R(s')`` (after RS), ``R_crash`` on a crash, ``R_reach``
  on reaching the goal.
* ``potential``: ``Φ = R`` (after RS) is a potential and a step earns ``γ Φ(s') − Φ(s)`` (Ng,
  Harada & Russell 1999). A crash that ends the episode ends at ``Φ = 0`` and earns
  ``R_crash − Φ(s)``; reaching the goal earns ``R_reach + γ Φ(goal) − Φ(s)``, where ``goal_phi``
  sets the goal's potential: ``zero`` (the textbook terminal ``Φ = 0``) or ``map`` (the goal's own
  map value ``R(goal)``). The discounted shaped return of an episode ``s_0 … s_T`` telescopes to
  its unshaped return plus ``γ^T Φ(s_T) − Φ(s_0)``, so with ``goal_phi = map`` every episode that
  ends at the goal or in a crash earns exactly what the traditional reward with
  ``R_reach' = R_reach + γ Φ(goal)`` pays, minus the constant ``Φ(s_0)``: the same optimal policy
  (the goal bonus only grows, and the grid is deterministic) and no loop can earn reward. With
  ``zero`` the step into the goal pays ``R_reach − Φ(s) ≈ 1 − 4.5`` in open space: Q starts as if
  at ``Φ`` beside the goal (Wiewiora 2003), where the true value is ≤ ``R_reach``, and learning
  stalls (measured, docs/rewards.md). A crash that does *not* end the episode (the env's
  ``refuse`` mode, ``crash_ends=False``) leaves the agent in ``s`` and earns ``R_crash + γΦ(s) − Φ(s)``.
* ``increment``: the map is read as "the cumulative value of all rewards from the start to the
  current position", so a step earns the increment ``Φ(s') − Φ(s)`` without γ; reaching the goal
  earns ``R_reach + Φ(goal) − Φ(s)`` (``goal_phi``, default ``map`` here), a crash that ends the
  episode ``R_crash − Φ(s)`` and a refused crash ``R_crash``. Undiscounted it telescopes like the
  potential reading, but an agent with ``γ < 1`` values the early gains of climbing Φ more than the
  later losses of leaving a high-Φ pocket, so its optimum can be trapped (fig13).

``goal_phi`` defaults to the reading's own default (``zero`` for ``potential``, the stored runs'
behaviour; ``map`` for ``increment``) and means nothing under ``literal``; a reading other than
``literal`` needs the cumulative model (the traditional model has no map to read).

Defaults and why: ``R_reach = 1``, ``R_crash = −1`` (the usual unit scale); ``C = 0.5`` (the paper:
"half or less of the reward value for arriving"); ``l = 1`` (the 3×3 block the 8 moves reach);
``d_floor = 1`` cell (the smallest distance between distinct cells, so only the goal cell itself,
which is terminal, is floored); ``γ = 0.95`` (paper Table 4); ``ω = ρ = 0.5`` (both inside (0, 1);
the soft value ``ω R ρ^R`` is then at most a quarter of ``R`` at ``R ≥ 2``). Note the literal
cumulative reward of a free cell next to the goal in open space is ``C · S / d = 4.5`` with these
defaults, more than ``R_reach``: under the literal reading hovering near the goal can pay more
than arriving, which is one of the traps the ``potential`` reading removes.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass, fields
from typing import Literal

import cv2
import numpy as np

from worldgen.errors import ParameterError
from worldgen.segmentation import SegmentationParams, segment
from worldgen.world import World

Model = Literal["traditional", "cumulative"]
Reading = Literal["literal", "potential", "increment"]
GoalPhi = Literal["zero", "map"]
RS = Literal["none", "hard", "soft"]
RSReading = Literal["markov", "entry"]


@dataclass(frozen=True)
class RewardConfig:
    """Reward model parameters (validated; see the module docstring for meanings and defaults)."""

    model: Model = "cumulative"
    reading: Reading = "literal"
    goal_phi: GoalPhi | None = None   # None: the reading's default (module docstring)
    rs: RS = "none"
    rs_reading: RSReading = "markov"
    r_reach: float = 1.0
    r_crash: float = -1.0
    C: float = 0.5
    l: int = 1  # noqa: E741 - the paper's name
    d_floor: float = 1.0
    gamma: float = 0.95
    omega: float = 0.5
    rho: float = 0.5
    region: int = 6
    parts: int = 2
    rs_nodes: str = "paper"

    def __post_init__(self) -> None:
        if self.goal_phi is None:
            object.__setattr__(self, "goal_phi", "map" if self.reading == "increment" else "zero")
        choices = {"model": ("traditional", "cumulative"), "reading": ("literal", "potential", "increment"),
                   "goal_phi": ("zero", "map"),
                   "rs": ("none", "hard", "soft"), "rs_reading": ("markov", "entry"),
                   "rs_nodes": ("paper", "components")}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ParameterError(f"reward {name}={getattr(self, name)!r}: expected one of {', '.join(allowed)}")
        for f in fields(self):
            if f.name in choices:
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
                raise ParameterError(f"reward parameter {f.name}={v!r}: expected a finite number")
        if self.l != int(self.l) or self.l < 0:
            raise ParameterError(f"reward parameter l={self.l}: the safety range must be a non-negative integer")
        object.__setattr__(self, "l", int(self.l))
        if self.r_reach <= 0:
            raise ParameterError(f"reward parameter r_reach={self.r_reach}: must be > 0")
        if self.r_crash >= 0:
            raise ParameterError(f"reward parameter r_crash={self.r_crash}: must be < 0")
        if not 0 < self.C <= self.r_reach / 2:
            raise ParameterError(f"reward parameter C={self.C}: must be in (0, R_reach/2] = (0, {self.r_reach / 2}]")
        if self.d_floor <= 0:
            raise ParameterError(f"reward parameter d_floor={self.d_floor}: must be > 0")
        if not 0 < self.gamma <= 1:
            raise ParameterError(f"reward parameter gamma={self.gamma}: must be in (0, 1]")
        for name in ("omega", "rho"):
            if not 0 < getattr(self, name) < 1:
                raise ParameterError(f"reward parameter {name}={getattr(self, name)}: must be in the open interval (0, 1)")
        if self.model == "traditional" and self.rs != "none":
            raise ParameterError(f"region segmentation (rs={self.rs}) applies to the cumulative model, not the traditional one")
        if self.rs == "none" and self.rs_reading != "markov":
            raise ParameterError(f"rs_reading={self.rs_reading!r} chooses how region segmentation is read; "
                                 "it needs rs = hard or soft")
        if self.rs_reading == "entry" and self.rs_nodes != "paper":
            raise ParameterError("rs_reading='entry' is defined on Algorithm 1's parts: it needs rs_nodes='paper'")
        if self.rs == "none" and self.rs_nodes != "paper":
            raise ParameterError(f"rs_nodes={self.rs_nodes!r} chooses the segmentation's nodes; it needs rs = hard or soft")
        if self.reading != "literal" and self.model != "cumulative":
            raise ParameterError(f"reading={self.reading!r} reads the cumulative map; the {self.model} model has "
                                 "none (use reading = literal)")
        if self.goal_phi != "zero" and self.reading == "literal":
            raise ParameterError(f"goal_phi={self.goal_phi!r} is the goal's potential; it needs reading = potential "
                                 "or increment")
        SegmentationParams(self.region, self.parts, self.rs_nodes)

    @property
    def segmentation(self) -> SegmentationParams:
        return SegmentationParams(self.region, self.parts, self.rs_nodes)


def _free_sat(occ: np.ndarray) -> np.ndarray:
    """Summed-area table of the free cells, shape (H+1, W+1): ``P[i, j] = #free in [:i, :j]``."""
    return cv2.integral((~occ).astype(np.uint8), sdepth=cv2.CV_32S)


def cumulative_map(occ: np.ndarray, goal: tuple[int, int], cfg: RewardConfig) -> np.ndarray:
    """Eq. (8)–(9) at every cell (H×W float64; obstacle cells get the formula's value too)."""
    H, W = occ.shape
    l = cfg.l  # noqa: E741
    side = 2 * l + 1
    padded = cv2.copyMakeBorder((~occ).astype(np.uint8), l, l, l, l, cv2.BORDER_CONSTANT, value=0)
    P = cv2.integral(padded, sdepth=cv2.CV_32S)
    free = P[side:, side:] - P[:-side, side:] - P[side:, :-side] + P[:-side, :-side]
    S = side * side
    obs = S - free
    dr = (np.arange(H, dtype=np.float64) - goal[0])[:, None]
    dc = (np.arange(W, dtype=np.float64) - goal[1])[None, :]
    d = np.maximum(np.sqrt(dr * dr + dc * dc), cfg.d_floor)
    return (cfg.C * S) / (d * (1.0 + obs))


def _apply_rs(base: np.ndarray, m: np.ndarray, cfg: RewardConfig) -> np.ndarray:
    """Eq. (10) (hard) or (11) (soft) with multiplier ``m`` (0/1)."""
    if cfg.rs == "hard":
        return base * m
    if cfg.rs == "soft":
        return np.where(m > 0, base, cfg.omega * base * np.power(cfg.rho, base))
    return base


class GridReward:
    """The grid (MDP) reward of one world: the arrive map, the potential and a vectorised step reward.

    ``base`` is the cumulative map before RS (zeros for ``traditional``), ``multiplier`` the Markov
    RS multiplier (None without RS), ``arrive`` the value of arriving in each cell (the heat map:
    ``R_reach`` at the goal, ``R_crash`` on obstacles, ``R`` after RS elsewhere; for the ``entry``
    RS reading it uses the Markov multiplier), ``phi`` the potential (``arrive`` on free non-goal
    cells, 0 on obstacle cells, ``phi_goal`` at the goal: 0 for ``goal_phi = zero``, the goal's map
    value for ``map``). ``segmentation`` is kept when RS is used.
    """

    def __init__(self, world: World, cfg: RewardConfig) -> None:
        self.world = world
        self.cfg = cfg
        H, W = world.shape
        self.shape = (H, W)
        occ = world.occ
        if cfg.model == "cumulative":
            base = cumulative_map(occ, world.goal, cfg)
        else:
            base = np.zeros((H, W), dtype=np.float64)
        base[occ] = 0.0
        self.base = base
        self.segmentation = None
        self.multiplier = None
        self.entry = None
        value = base
        if cfg.rs != "none":
            self.segmentation = segment(occ, cfg.segmentation, goal=world.goal)
            self.multiplier = self.segmentation.multiplier(world.goal)
            value = _apply_rs(base, self.multiplier, cfg)
            if cfg.rs_reading == "entry":
                self.entry = self.segmentation.entry_multiplier(world.goal)
        gr, gc = world.goal
        self.phi_goal = float(value[gr, gc]) if cfg.goal_phi == "map" else 0.0
        phi = np.where(occ, 0.0, value)
        phi[gr, gc] = self.phi_goal
        self.phi = phi
        arrive = np.where(occ, cfg.r_crash, value)
        arrive[gr, gc] = cfg.r_reach
        self.arrive = arrive
        self._phi_flat = phi.reshape(-1)
        self._val_flat = value.reshape(-1)
        self._base_flat = base.reshape(-1)
        terminal = occ.copy()
        terminal[gr, gc] = True
        self._terminal_flat = terminal.reshape(-1)

    def _value(self, flat: np.ndarray, entry: np.ndarray | None) -> np.ndarray:
        """R after RS at ``flat`` cells (entry reading: given the entry parts)."""
        if self.entry is None or entry is None:
            return self._val_flat[flat]
        m = self.entry.lookup(flat, entry)
        return _apply_rs(self._base_flat[flat], m, self.cfg)

    def step_reward(self, prev_flat, next_flat, crashed, reached, entry=None, prev_entry=None,
                    crash_ends: bool = True) -> np.ndarray:
        """Reward of each transition (float64; scalars give a 0-d array), under the config's reading.

        ``prev_flat``/``next_flat`` are flat cell indices ``row * W + col`` (``next_flat`` is ignored
        on a crash); ``crashed``/``reached`` booleans; ``entry`` the global entry border-part node
        in force on landing (``entry`` RS reading only; < 0 = none yet) and ``prev_entry`` the one
        in force at ``prev`` (defaults to ``entry``); ``crash_ends`` whether a crash ends the episode
        (potential reading only, see the module docstring).
        """
        n = self.shape[0] * self.shape[1]
        prev = np.minimum(np.maximum(np.asarray(prev_flat, dtype=np.int64), 0), n - 1)
        nxt = np.minimum(np.maximum(np.asarray(next_flat, dtype=np.int64), 0), n - 1)
        crashed = np.asarray(crashed, dtype=bool)
        reached = np.asarray(reached, dtype=bool)
        cfg = self.cfg
        ent = None if entry is None else np.asarray(entry, dtype=np.int64)
        pent = ent if prev_entry is None else np.asarray(prev_entry, dtype=np.int64)
        if cfg.reading == "literal":
            r = literal_step_reward(cfg, self._value(nxt, ent), crashed, reached)
        else:
            r = shaped_step_reward(cfg, self._potential(prev, pent), self._potential(nxt, ent), crashed, reached,
                                   crash_ends, self.phi_goal)
        return np.asarray(r, dtype=np.float64)

    def _potential(self, flat: np.ndarray, entry: np.ndarray | None) -> np.ndarray:
        if self.entry is None or entry is None:
            return self._phi_flat[flat]
        return np.where(self._terminal_flat[flat], 0.0, self._value(flat, entry))


def literal_step_reward(cfg: RewardConfig, value_next: np.ndarray, crashed: np.ndarray,
                        reached: np.ndarray) -> np.ndarray:
    """The literal reading's step reward (module docstring): ``R(s')``, ``R_crash``, ``R_reach``."""
    return np.where(crashed, cfg.r_crash, np.where(reached, cfg.r_reach, value_next))


def shaped_step_reward(cfg: RewardConfig, phi_prev: np.ndarray, phi_next: np.ndarray, crashed: np.ndarray,
                       reached: np.ndarray, crash_ends: bool, phi_goal: float) -> np.ndarray:
    """The potential / increment readings' step reward (module docstring): ``g Φ(s') − Φ(s)`` with
    g = γ (potential) or 1 (increment); reaching ``R_reach + g Φ(goal) − Φ(s)``; a crash that ends
    the episode ``R_crash − Φ(s)``, a refused one ``R_crash + (g − 1) Φ(s)``. Shared by the grid and
    the continuous world (:mod:`learned.uav_reward`)."""
    g = cfg.gamma if cfg.reading == "potential" else 1.0
    crash_r = cfg.r_crash - phi_prev if crash_ends else cfg.r_crash + (g - 1.0) * phi_prev
    return np.where(crashed, crash_r, np.where(reached, cfg.r_reach + g * phi_goal - phi_prev, g * phi_next - phi_prev))


def build_grid_reward(world: World, cfg: RewardConfig = RewardConfig()) -> GridReward:
    """The grid reward of ``world`` under ``cfg``, computed once (O(cells))."""
    return GridReward(world, cfg)


class ContinuousReward:
    """Eq. (8)–(9) at continuous positions (POMDP) for one world, exact obstacle area (module doc)."""

    def __init__(self, world: World, cfg: RewardConfig) -> None:
        self.world = world
        self.cfg = cfg
        self.sat = _free_sat(world.occ).astype(np.float64)
        self.multiplier = None
        if cfg.rs != "none":
            self.multiplier = segment(world.occ, cfg.segmentation, goal=world.goal).multiplier(world.goal)

    def _free_integral(self, Y: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Free area in [0, Y] × [0, X] (cell units): bilinear interpolation of the summed-area table."""
        P = self.sat
        H, W = P.shape[0] - 1, P.shape[1] - 1
        Y = np.clip(Y, 0.0, H)
        X = np.clip(X, 0.0, W)
        i = np.minimum(np.floor(Y).astype(np.int64), H - 1)
        j = np.minimum(np.floor(X).astype(np.int64), W - 1)
        fy, fx = Y - i, X - j
        return ((1 - fy) * ((1 - fx) * P[i, j] + fx * P[i, j + 1])
                + fy * ((1 - fx) * P[i + 1, j] + fx * P[i + 1, j + 1]))

    def at(self, xy: np.ndarray) -> np.ndarray:
        """Cumulative reward (after RS, with the containing cell's Markov multiplier) at (K, 2) metres."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        cs = self.world.cell_size
        X, Y = xy[:, 0] / cs, xy[:, 1] / cs
        hs = self.cfg.l + 0.5
        F = self._free_integral
        free = F(Y + hs, X + hs) - F(Y - hs, X + hs) - F(Y + hs, X - hs) + F(Y - hs, X - hs)
        S = (2 * hs) ** 2
        obs = np.maximum(S - free, 0.0)
        gr, gc = self.world.goal
        d = np.maximum(np.hypot(X - (gc + 0.5), Y - (gr + 0.5)), self.cfg.d_floor)
        R = self.cfg.C * S / (d * (1.0 + obs))
        if self.multiplier is not None:
            H, W = self.world.shape
            r = np.floor(Y).astype(np.int64)
            c = np.floor(X).astype(np.int64)
            inside = (r >= 0) & (r < H) & (c >= 0) & (c < W)
            m = np.zeros(len(R), dtype=np.uint8)
            m[inside] = self.multiplier[r[inside], c[inside]]
            R = _apply_rs(R, m, self.cfg)
        return R


_CONT_CACHE: "weakref.WeakKeyDictionary[World, dict[RewardConfig, ContinuousReward]]" = weakref.WeakKeyDictionary()


def cumulative_at(world: World, xy: np.ndarray, cfg: RewardConfig = RewardConfig()) -> np.ndarray:
    """The continuous (POMDP) cumulative reward at positions ``xy`` (K, 2) in metres (x east, y south).

    The integral image (and the RS multiplier) of a world are cached per (world, cfg), so repeated
    calls cost O(K).
    """
    per_world = _CONT_CACHE.setdefault(world, {})
    if cfg not in per_world:
        per_world[cfg] = ContinuousReward(world, cfg)
    return per_world[cfg].at(xy)
