"""The grid MDP of the paper's DQN experiments as a gymnasium environment.

The agent sits on a free cell of a :class:`~worldgen.world.World` and picks one of the 8 moves of
:data:`worldgen.grid.MOVES` (paper order). A move that leaves the map, lands on an obstacle or
cuts a corner (the grid's move rule) is a crash. The observation is the normalised position
``[x, y] = [2 (col + 0.5) / W - 1, 2 (row + 0.5) / H - 1]`` (in (-1, 1)), the paper's DQN input.

Rewards come from :mod:`learned.rewards` (``build_grid_reward(world, RewardConfig)``, traditional
or cumulative, literal or potential reading, region segmentation none/hard/soft). Any object with
the interface's vectorised ``step_reward(prev_flat, next_flat, crashed, reached, entry=None)`` can
be passed instead (the tests do), where flat index = ``row * W + col``.

An episode ends (``terminated``) on reaching the goal or on a crash; with ``crash="refuse"`` a
crash instead leaves the agent where it was, pays the crash reward and the episode goes on. The
step cap ends an episode with ``truncated`` (the value of the last state is still bootstrapped).
When a move crashes, the transition's next state is the state it started from.

The dynamics (:class:`GridDynamics`) are vectorised over any number of agents and shared with
:mod:`learned.batched_env` and the greedy evaluation rollout (:func:`greedy_rollout`), whose
trap test is "the deterministic greedy policy revisits a state", so the same rule scores every
grid agent.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worldgen.errors import ParameterError
from worldgen.grid import MOVES
from worldgen.planning import Outcome
from worldgen.world import World

ENV_ID = "trapbench/GridNav-v0"

#: The 8 moves as an (8, 2) int array of (d_row, d_col), paper order.
MOVE_ARRAY = np.array(MOVES, dtype=np.int64)
#: Unit step of each move in the continuous frame, (dx, dy) = (d_col, d_row) — the action input
#: of the paper's 4-in/1-out Q network (diagonals are (±1, ±1), not normalised).
MOVE_DXDY = np.array([(dc, dr) for dr, dc in MOVES], dtype=np.float32)

CrashMode = Literal["end", "refuse"]


def default_step_cap(world: World) -> int:
    """Default episode step cap: 2 × (H + W).

    The paper gives no cap. Twice the sum of the sides is 2.6–3.4× the optimal number of moves
    on fig13 (32 moves, cap 80) and env1 (31 moves, cap 104), room for the detours around the
    trap obstacles, while a hovering or looping agent (the literal cumulative reading) costs at
    most that many steps per episode: the cap bounds the training time of a cell.
    """
    h, w = world.shape
    return 2 * (h + w)


@dataclass(frozen=True)
class GridDynamics:
    """The grid's move rule on flat cell indices, vectorised over agents."""

    occ: np.ndarray
    start_flat: int
    goal_flat: int

    @classmethod
    def from_world(cls, world: World) -> "GridDynamics":
        w = world.shape[1]
        return cls(world.occ, world.start[0] * w + world.start[1], world.goal[0] * w + world.goal[1])

    @property
    def shape(self) -> tuple[int, int]:
        return self.occ.shape  # type: ignore[return-value]

    @property
    def num_cells(self) -> int:
        return int(self.occ.size)

    def step(self, flat: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply ``actions`` (ints in 0..7) at cells ``flat``.

        Returns ``(next_flat, crashed, reached)``; a crashed move leaves ``next_flat`` at ``flat``.
        """
        h, w = self.occ.shape
        flat = np.asarray(flat, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.int64)
        r, c = np.divmod(flat, w)
        d = MOVE_ARRAY[actions]
        nr, nc = r + d[..., 0], c + d[..., 1]
        inside = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
        nrc, ncc = np.clip(nr, 0, h - 1), np.clip(nc, 0, w - 1)
        occ = self.occ
        blocked = occ[nrc, ncc]
        diag = (d[..., 0] != 0) & (d[..., 1] != 0)
        # When the destination is inside the map both orthogonal cells are too.
        corner = diag & (occ[nrc, np.clip(c, 0, w - 1)] | occ[np.clip(r, 0, h - 1), ncc])
        crashed = ~inside | blocked | corner
        nxt = np.where(crashed, flat, nrc * w + ncc)
        return nxt, crashed, nxt == self.goal_flat


def position_table(shape: tuple[int, int]) -> np.ndarray:
    """(H·W, 2) float32 table of normalised positions ``[x, y]`` in (−1, 1), indexed by flat cell.

    Centred (``2 (col + 0.5) / W − 1``) rather than in (0, 1): with ReLU layers initialised
    around the origin, centred inputs make neighbouring cells far easier to tell apart, and
    the Q fit to the value-iteration optimum on exhaustive data converges instead of drifting
    (docs/dqn.md, "Why it did not learn")."""
    h, w = shape
    rows, cols = np.divmod(np.arange(h * w), w)
    return np.column_stack([2.0 * (cols + 0.5) / w - 1.0, 2.0 * (rows + 0.5) / h - 1.0]).astype(np.float32)


def make_grid_reward(world: World, config: Any) -> Any:
    """``learned.rewards.build_grid_reward(world, config)`` (imported here so the env module loads alone)."""
    from learned.rewards import build_grid_reward

    if getattr(config, "rs", "none") != "none" and getattr(config, "rs_reading", "markov") == "entry":
        raise ParameterError("the grid environment implements the Markov RS reading only; "
                             "the 'entry' reading (entry border part in the observation) is not available")
    return build_grid_reward(world, config)


def env_setup(world: World, reward: Any, reward_config: Any, step_cap: int | None,
              crash: str) -> tuple[Any, GridDynamics, int]:
    """Validate the settings shared by the single and batched envs; (reward, dynamics, step cap).

    ``reward`` None builds it from ``reward_config`` (None = ``RewardConfig()`` defaults).
    """
    if crash not in ("end", "refuse"):
        raise ParameterError(f"crash mode must be 'end' or 'refuse', got {crash!r}")
    if step_cap is not None and int(step_cap) < 1:
        raise ParameterError(f"step cap must be a positive integer, got {step_cap!r}")
    if reward is None:
        if reward_config is None:
            from learned.rewards import RewardConfig

            reward_config = RewardConfig()
        reward = make_grid_reward(world, reward_config)
    cap = default_step_cap(world) if step_cap is None else int(step_cap)
    return reward, GridDynamics.from_world(world), cap


class GridNavEnv(gym.Env):
    """One agent on the grid MDP (see the module docstring).

    ``world`` is a :class:`World` or a registered world name; ``reward`` an object with
    ``step_reward`` or None to build it from ``reward_config`` (a ``learned.rewards.RewardConfig``;
    None = that class's defaults).
    """

    metadata = {"render_modes": []}

    def __init__(self, world: World | str, reward_config: Any = None, reward: Any = None,
                 step_cap: int | None = None, crash: CrashMode = "end") -> None:
        if isinstance(world, str):
            from worldgen.registry import load_world

            world = load_world(world)
        self.world = world
        self.reward, self.dynamics, self.step_cap = env_setup(world, reward, reward_config, step_cap, crash)
        self.crash_mode: CrashMode = crash
        self._pos = position_table(world.shape)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.action_space = spaces.Discrete(8)
        self._flat = self.dynamics.start_flat
        self._t = 0

    def _obs(self) -> np.ndarray:
        return self._pos[self._flat].copy()

    def _info(self, **extra: Any) -> dict[str, Any]:
        w = self.world.shape[1]
        return {"cell": divmod(int(self._flat), w), "steps": self._t, **extra}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._flat = self.dynamics.start_flat
        self._t = 0
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < 8:
            raise ParameterError(f"action must be in 0..7, got {action!r}")
        prev = self._flat
        nxt, crashed, reached = self.dynamics.step(np.array([prev]), np.array([a]))
        r = float(np.asarray(self.reward.step_reward(np.array([prev]), nxt, crashed, reached,
                                                     crash_ends=self.crash_mode == "end")).reshape(-1)[0])
        self._flat = int(nxt[0])
        self._t += 1
        crash = bool(crashed[0])
        terminated = bool(reached[0]) or (crash and self.crash_mode == "end")
        truncated = not terminated and self._t >= self.step_cap
        return self._obs(), r, terminated, truncated, self._info(crashed=crash, reached=bool(reached[0]))


@dataclass
class RolloutResult:
    """Greedy rollouts of K agents: outcome per agent and the visited cell path of each."""

    outcomes: list[Outcome]
    paths: list[np.ndarray]  # each (L, 2) int (row, col), start included; a crash's last cell is where it stood


def greedy_rollout(dynamics: GridDynamics, policy: Callable[[np.ndarray], np.ndarray], agents: int,
                   max_steps: int) -> RolloutResult:
    """Roll out ``agents`` deterministic policies from the start at once.

    ``policy(flat)`` maps an (agents,) array of flat cells to an (agents,) array of actions (agent
    k's action at ``flat[k]``; finished agents' entries are ignored). Outcome: ``reached`` on
    arriving at the goal, ``crashed`` on an illegal move, ``trapped`` when a state is revisited (a
    deterministic policy then loops forever) or after ``max_steps`` moves.
    """
    n = dynamics.num_cells
    w = dynamics.shape[1]
    flat = np.full(agents, dynamics.start_flat, dtype=np.int64)
    visited = np.zeros((agents, n), dtype=bool)
    visited[:, dynamics.start_flat] = True
    outcome = np.full(agents, -1, dtype=np.int8)  # -1 running, 0 reached, 1 trapped, 2 crashed
    history = [flat.copy()]
    lengths = np.ones(agents, dtype=np.int64)
    rows = np.arange(agents)
    if dynamics.start_flat == dynamics.goal_flat:
        outcome[:] = 0
    for _ in range(max_steps):
        live = outcome < 0
        if not live.any():
            break
        act = np.asarray(policy(flat), dtype=np.int64)
        nxt, crashed, reached = dynamics.step(flat, act)
        revisit = visited[rows, nxt] & ~crashed & ~reached
        outcome[live & crashed] = 2
        outcome[live & reached] = 0
        outcome[live & revisit] = 1
        moved = live & ~crashed
        flat = np.where(moved, nxt, flat)
        visited[rows[moved], flat[moved]] = True
        lengths += moved
        history.append(flat.copy())
    outcome[outcome < 0] = 1
    hist = np.stack(history, axis=1)
    names = {0: Outcome.REACHED, 1: Outcome.TRAPPED, 2: Outcome.CRASHED}
    paths = []
    for k in range(agents):
        cells = hist[k, : lengths[k]]
        paths.append(np.column_stack(np.divmod(cells, w)))
    return RolloutResult([names[int(o)] for o in outcome], paths)


def register_env() -> None:
    """Register :data:`ENV_ID` with gymnasium (idempotent; done on import)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="learned.gridenv:GridNavEnv")


register_env()
