"""The grid MDP of the paper's DQN experiments as a gymnasium environment.

The agent sits on a free cell of a :class:`~worldgen.world.World` and picks one of the 8 moves of
:data:`worldgen.grid.MOVES` (paper order). A move that leaves the map, lands on an obstacle or
cuts a corner (the grid's move rule) is a crash. The observation is the normalised position
``[x, y] = [2 (col + 0.5) / W - 1, 2 (row + 0.5) / H - 1]`` (in (-1, 1)), the paper's DQN input.

Rewards come from :mod:`learned.rewards` (``build_grid_reward(world, RewardConfig)``, traditional
or cumulative, literal or potential reading, region segmentation none/hard/soft, Markov or entry
RS reading). Any object with the interface's vectorised ``step_reward(prev_flat, next_flat,
crashed, reached)`` can be passed instead (the tests do), where flat index = ``row * W + col``.

The ``entry`` RS reading (region segmentation with ``rs_reading="entry"``; DESIGN.md: "j is the
border the agent entered the region through in this episode, then j is part of the
observation"). The agent's region is :meth:`~worldgen.segmentation.Segmentation.region_of` of its
cell (the unique owner of a cell on a shared row or column). When a move takes the agent from
region A to a different region B, its entry border ``j`` becomes the border index of B holding
the landing cell if that cell is on B's perimeter, else the one holding the cell it came from (a
move changes row and column by at most one, so one of the two is on B's perimeter; checked when
the table of moves is built). Within a region ``j`` stays; re-entering a region sets it anew (the
most recent entry counts); a crashed move changes nothing; at the episode start there is no entry
(``j = -1``, and the reward falls back to the Markov multiplier). The reward gets the global node
``node_of[B, j]`` (``entry``/``prev_entry`` of ``step_reward``). So that the state stays Markov,
the MDP state is a *state id* ``cell + H·W·(j + 1)`` and the observation ``[x, y, j_norm]`` with
``j_norm = 2 (j + 0.5) / (4λ) - 1`` (``-1`` for no entry); under the Markov reading (or without
RS) the state id is the flat cell and the observation ``[x, y]``, as before.
:meth:`GridDynamics.observations` is the observation table indexed by state id.

An episode ends (``terminated``) on reaching the goal or on a crash; with ``crash="refuse"`` a
crash instead leaves the agent where it was, pays the crash reward and the episode goes on. The
step cap ends an episode with ``truncated`` (the value of the last state is still bootstrapped);
:func:`resolve_step_cap` is the one rule every env, trainer and rollout uses (None: 2 (H + W),
``"HW"``: H·W, or a number). When a move crashes, the transition's next state is the state it
started from.

Exploring starts (``start="random"``, :class:`ExploringStarts`): training episode n of an agent
starts on a free non-goal cell drawn by draw n of the agent's own ``START`` stream
(:mod:`learned.rng`), so an agent trained in a batch starts its episodes where it would alone.
``start="fixed"`` (the default) starts every episode at the world's start; greedy evaluation
always starts there.

The dynamics (:class:`GridDynamics`, with the entry tracking) are vectorised over any number of
agents and shared with :mod:`learned.batched_env` and the greedy evaluation rollout
(:func:`greedy_rollout`), whose trap test is "the deterministic greedy policy revisits a state"
(a state id), so the same rule scores every grid agent.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, is_dataclass
from typing import TYPE_CHECKING, Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from worldgen.errors import ParameterError
from worldgen.grid import MOVES
from worldgen.planning import Outcome
from worldgen.world import World

from .modes import INPUT_MODES, CrashMode, InputMode, StartMode, check_choice, check_crash, check_start

if TYPE_CHECKING:
    from worldgen.segmentation import Segmentation

ENV_ID = "trapbench/GridNav-v0"

#: The 8 moves as an (8, 2) int array of (d_row, d_col), paper order.
MOVE_ARRAY = np.array(MOVES, dtype=np.int64)
#: Unit step of each move in the continuous frame, (dx, dy) = (d_col, d_row) — the action input
#: of the paper's 4-in/1-out Q network (diagonals are (±1, ±1), not normalised).
MOVE_DXDY = np.array([(dc, dr) for dr, dc in MOVES], dtype=np.float32)


def default_step_cap(world: World) -> int:
    """Default episode step cap: 2 × (H + W).

    The paper gives no cap. Twice the sum of the sides is 2.6–3.4× the optimal number of moves
    on fig13 (32 moves, cap 80) and env1 (31 moves, cap 104), room for the detours around the
    trap obstacles, while a hovering or looping agent (the literal cumulative reading) costs at
    most that many steps per episode: the cap bounds the training time of a cell.
    """
    h, w = world.shape
    return 2 * (h + w)


def check_step_cap(step_cap: Any) -> None:
    """Raise ParameterError unless ``step_cap`` is None, ``"HW"`` or a positive integer."""
    if step_cap is None or (isinstance(step_cap, str) and step_cap.upper() == "HW"):
        return
    if isinstance(step_cap, bool) or not isinstance(step_cap, (int, np.integer)) or int(step_cap) < 1:
        raise ParameterError(f"step cap must be a positive integer or 'HW' (H·W), got {step_cap!r}")


def resolve_step_cap(world: World, step_cap: Any) -> int:
    """The step cap of an episode on ``world``: None -> :func:`default_step_cap` (2 (H + W)),
    ``"HW"`` -> H·W (room for a random walker to find the goal), a number -> itself."""
    check_step_cap(step_cap)
    if step_cap is None:
        return default_step_cap(world)
    if isinstance(step_cap, str):
        return int(world.shape[0] * world.shape[1])
    return int(step_cap)


def position_table(shape: tuple[int, int]) -> np.ndarray:
    """(H·W, 2) float32 table of normalised positions ``[x, y]`` in (−1, 1), indexed by flat cell.

    Centred (``2 (col + 0.5) / W − 1``) rather than in (0, 1): with ReLU layers initialised
    around the origin, centred inputs make neighbouring cells far easier to tell apart, and
    the Q fit to the value-iteration optimum on exhaustive data converges instead of drifting
    (docs/dqn.md, "Why it did not learn")."""
    h, w = shape
    rows, cols = np.divmod(np.arange(h * w), w)
    return np.column_stack([2.0 * (cols + 0.5) / w - 1.0, 2.0 * (rows + 0.5) / h - 1.0]).astype(np.float32)


def input_table(shape: tuple[int, int], inputs: str = "position") -> np.ndarray:
    """(H·W, width) float32 table of the agent's position input, indexed by flat cell.

    ``position``: :func:`position_table`. ``rowcol``: a one-hot row (H values) after a one-hot
    column (W values). With it the first layer adds a learned vector per row and per column, so
    the network can carve a wall's edge between two neighbouring cells, which a 2-input ReLU net
    fits poorly (measured: DDQN, traditional reward, env1, competent setting, 10 agents: 10/10
    reached with ``rowcol``, against 11/50 with ``position``; docs/dqn.md). Still no map
    information: a row and a column index, the position in another code."""
    if inputs == "position":
        return position_table(shape)
    check_choice("inputs", inputs, INPUT_MODES)
    h, w = shape
    rows, cols = np.divmod(np.arange(h * w), w)
    out = np.zeros((h * w, w + h), dtype=np.float32)
    out[np.arange(h * w), cols] = 1.0
    out[np.arange(h * w), w + rows] = 1.0
    return out


def input_width(shape: tuple[int, int], inputs: str = "position") -> int:
    """Width of :func:`input_table` (2, or H + W for ``rowcol``)."""
    return 2 if inputs == "position" else int(shape[0]) + int(shape[1])


@dataclass(frozen=True)
class EntryTracking:
    """The entry border of the ``entry`` RS reading as tables over cells and moves (module docstring).

    ``moves[cell, a]`` is the local entry border after move ``a`` from ``cell`` when that move
    (if legal) enters another region, else -1 (the entry stays); ``node[state]`` the global
    border-part node of the entry of each state id (-1: no entry yet). Built once per world.
    """

    borders: int           # 4λ, borders per region
    moves: np.ndarray      # (cells, 8) int64
    node: np.ndarray       # (cells · (borders + 1),) int64

    @classmethod
    def from_segmentation(cls, seg: Segmentation) -> EntryTracking:
        """Tables of a :class:`worldgen.segmentation.Segmentation` (geometry only, no goal needed)."""
        h, w = seg.shape
        n = h * w
        owner = seg.owner_map().reshape(-1)
        r, c = np.divmod(np.arange(n), w)
        nr, nc = r[:, None] + MOVE_ARRAY[None, :, 0], c[:, None] + MOVE_ARRAY[None, :, 1]
        inside = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
        dest = np.clip(nr, 0, h - 1) * w + np.clip(nc, 0, w - 1)
        region = owner[dest]
        changes = inside & (region != owner[:, None])
        k_land = seg.border_index(region, nr, nc)
        k_from = seg.border_index(region, r[:, None], c[:, None])
        k = np.where(k_land >= 0, k_land, k_from)
        if (k[changes] < 0).any():
            raise RuntimeError("entry tracking: a move into another region touches none of its borders "
                               "(segmentation geometry broken)")
        borders = int(seg.node_of.shape[1])
        j = np.repeat(np.arange(-1, borders), n)
        cell = np.tile(np.arange(n), borders + 1)
        node = np.where(j >= 0, seg.node_of[owner[cell], np.maximum(j, 0)], -1)
        return cls(borders, np.where(changes, k, -1).astype(np.int64), node.astype(np.int64))


@dataclass
class Transition:
    """One vectorised step: state ids and flat cells before and after, the move's result, and the
    global entry nodes in force before and after (None under the Markov reading)."""

    prev_state: np.ndarray
    next_state: np.ndarray
    prev_flat: np.ndarray
    next_flat: np.ndarray
    crashed: np.ndarray
    reached: np.ndarray
    prev_entry: np.ndarray | None = None
    entry: np.ndarray | None = None


@dataclass(frozen=True)
class GridDynamics:
    """The grid's move rule on flat cell indices, vectorised over agents; with ``entry`` the MDP
    state is the state id ``cell + H·W·(j + 1)`` of the entry RS reading (module docstring)."""

    occ: np.ndarray
    start_flat: int
    goal_flat: int
    entry: EntryTracking | None = None

    @classmethod
    def from_world(cls, world: World, entry: EntryTracking | None = None) -> "GridDynamics":
        w = world.shape[1]
        return cls(world.occ, world.start[0] * w + world.start[1], world.goal[0] * w + world.goal[1], entry)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occ.shape  # type: ignore[return-value]

    @property
    def num_cells(self) -> int:
        return int(self.occ.size)

    @property
    def num_states(self) -> int:
        """Number of state ids: the cells, times 4λ + 1 entry values under the entry reading."""
        return self.num_cells * (1 if self.entry is None else self.entry.borders + 1)

    @property
    def obs_dim(self) -> int:
        """Observation width: 2 (``[x, y]``), 3 with the entry border (``[x, y, j_norm]``)."""
        return self.observation_width()

    def observation_width(self, inputs: str = "position") -> int:
        """Observation width with the position input ``inputs``, plus 1 under the entry reading."""
        return input_width(self.shape, inputs) + (0 if self.entry is None else 1)

    @property
    def start_state(self) -> int:
        """State id at the episode start (no entry yet, so the start cell's flat index)."""
        return self.start_flat

    def cells(self, states: np.ndarray) -> np.ndarray:
        """Flat cells of state ids."""
        states = np.asarray(states, dtype=np.int64)
        return states if self.entry is None else states % self.num_cells

    def observations(self, inputs: str = "position") -> np.ndarray:
        """(num_states, observation_width) float32 observation table indexed by state id (module
        docstring); ``inputs`` is the position input (:func:`input_table`)."""
        pos = input_table(self.shape, inputs)
        if self.entry is None:
            return pos
        nb = self.entry.borders
        jn = np.concatenate([[-1.0], 2.0 * (np.arange(nb) + 0.5) / nb - 1.0])
        return np.column_stack([np.tile(pos, (nb + 1, 1)), np.repeat(jn, self.num_cells)]).astype(np.float32)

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
        # np.minimum/np.maximum: np.clip's scalar-bound overhead is several times theirs (per step)
        nrc, ncc = np.minimum(np.maximum(nr, 0), h - 1), np.minimum(np.maximum(nc, 0), w - 1)
        occ = self.occ
        blocked = occ[nrc, ncc]
        diag = (d[..., 0] != 0) & (d[..., 1] != 0)
        # When the destination is inside the map both orthogonal cells are too.
        corner = diag & (occ[nrc, c] | occ[r, ncc])
        crashed = ~inside | blocked | corner
        nxt = np.where(crashed, flat, nrc * w + ncc)
        return nxt, crashed, nxt == self.goal_flat

    def transition(self, states: np.ndarray, actions: np.ndarray) -> Transition:
        """Apply ``actions`` at state ids ``states``: the move, then the entry update (vectorised)."""
        states = np.asarray(states, dtype=np.int64)
        flat = self.cells(states)
        nxt, crashed, reached = self.step(flat, actions)
        if self.entry is None:
            return Transition(states, nxt, flat, nxt, crashed, reached)
        n = self.num_cells
        entered = self.entry.moves[flat, np.asarray(actions, dtype=np.int64)]
        j = np.where(crashed | (entered < 0), states // n - 1, entered)
        nstate = nxt + n * (j + 1)
        node = self.entry.node
        return Transition(states, nstate, flat, nxt, crashed, reached, node[states], node[nstate])


class ExploringStarts:
    """Seeded exploring starts (module docstring): the start state of episode n of each agent."""

    def __init__(self, dynamics: GridDynamics, seeds: Any) -> None:
        from learned.rng import START, stream_key

        free = np.flatnonzero(~dynamics.occ.reshape(-1))
        self.cells = free[free != dynamics.goal_flat]
        if self.cells.size == 0:
            raise ParameterError("exploring starts need a free cell other than the goal")
        self.keys = stream_key(np.atleast_1d(np.asarray(seeds, dtype=np.uint64)), START)

    def select(self, keep: np.ndarray) -> None:
        """Keep only the agents where ``keep`` is True."""
        self.keys = self.keys[keep]

    def draw(self, rows: np.ndarray, episode: np.ndarray) -> np.ndarray:
        """Start state ids (free non-goal cells, no entry yet) of episode ``episode`` of agents ``rows``."""
        from learned.rng import uniform_at

        u = uniform_at(self.keys[rows], episode)
        return self.cells[np.minimum((u * self.cells.size).astype(np.int64), self.cells.size - 1)]


def uses_entry_reading(reward_config: Any) -> bool:
    """Whether a reward config (RewardConfig, its dict, or None) asks for the entry RS reading
    (region segmentation on and ``rs_reading="entry"``; without RS the reading has no effect)."""
    if reward_config is None:
        return False
    get = reward_config.get if isinstance(reward_config, dict) else (lambda k, d: getattr(reward_config, k, d))
    return get("rs", "none") != "none" and get("rs_reading", "markov") == "entry"


def observation_width(reward_config: Any, shape: tuple[int, int] = (0, 0), inputs: str = "position") -> int:
    """Observation width of the grid env under a reward config and position input (on a world
    of ``shape``): the input's width, plus 1 for the entry reading."""
    return input_width(shape, inputs) + (1 if uses_entry_reading(reward_config) else 0)


def grid_dynamics(world: World, reward: Any = None, reward_config: Any = None) -> GridDynamics:
    """The dynamics of ``world``'s grid MDP, tracking the entry border when the reward (a
    :class:`learned.rewards.GridReward` with an entry multiplier) or else ``reward_config`` (a
    RewardConfig or its dict) uses the entry RS reading."""
    seg = None
    if reward is not None:
        em = getattr(reward, "entry", None)
        seg = None if em is None else em.seg
    elif uses_entry_reading(reward_config):
        from learned.rewards import RewardConfig
        from worldgen.segmentation import segment

        cfg = reward_config if isinstance(reward_config, RewardConfig) else RewardConfig(**reward_config)
        seg = segment(world.occ, cfg.segmentation)
    return GridDynamics.from_world(world, None if seg is None else EntryTracking.from_segmentation(seg))


def reward_config_dict(reward_config: Any, reward: Any = None) -> dict[str, Any] | None:
    """The reward config as a plain dict for results and agent files: ``reward_config`` (a
    dataclass or mapping), else the config of a built ``reward`` (a GridReward's ``cfg``), else
    None. Agent files need it to rebuild the observation (entry RS reading) when planning."""
    rc = reward_config if reward_config is not None else getattr(reward, "cfg", None)
    if rc is None:
        return None
    return asdict(rc) if is_dataclass(rc) else dict(rc)


def transition_reward(reward: Any, tr: Transition, crash_ends: bool) -> np.ndarray:
    """``reward.step_reward`` of a transition (float64), given the entry nodes under the entry reading."""
    kw = {} if tr.entry is None else {"entry": tr.entry, "prev_entry": tr.prev_entry}
    return np.asarray(reward.step_reward(tr.prev_flat, tr.next_flat, tr.crashed, tr.reached,
                                         crash_ends=crash_ends, **kw), dtype=np.float64)


def make_grid_reward(world: World, config: Any) -> Any:
    """``learned.rewards.build_grid_reward(world, config)`` (imported here so the env module loads alone)."""
    from learned.rewards import build_grid_reward

    return build_grid_reward(world, config)


def env_setup(world: World, reward: Any, reward_config: Any, step_cap: Any, crash: str,
              start: str = "fixed") -> tuple[Any, GridDynamics, int]:
    """Validate the settings shared by the single and batched envs; (reward, dynamics, step cap).

    ``reward`` None builds it from ``reward_config`` (None = ``RewardConfig()`` defaults). The
    dynamics track the entry border when the reward uses the entry RS reading.
    """
    check_crash(crash)
    check_step_cap(step_cap)
    check_start(start)
    if reward is None:
        if reward_config is None:
            from learned.rewards import RewardConfig

            reward_config = RewardConfig()
        reward = make_grid_reward(world, reward_config)
    return reward, grid_dynamics(world, reward), resolve_step_cap(world, step_cap)


class GridNavEnv(gym.Env):
    """One agent on the grid MDP (see the module docstring).

    ``world`` is a :class:`World` or a registered world name; ``reward`` an object with
    ``step_reward`` or None to build it from ``reward_config`` (a ``learned.rewards.RewardConfig``;
    None = that class's defaults). The observation is ``[x, y]`` (or the one-hot row and column
    with ``inputs="rowcol"``), followed by ``j_norm`` under the entry RS reading; ``info`` has the ``cell``, the ``state`` id and the ``steps`` taken. With
    ``start="random"`` the n-th :meth:`reset` starts episode n on the exploring start of
    ``start_seed`` (the agent's seed: the batched env's start for that agent and episode).
    """

    metadata = {"render_modes": []}

    def __init__(self, world: World | str, reward_config: Any = None, reward: Any = None,
                 step_cap: Any = None, crash: CrashMode = "end", start: StartMode = "fixed",
                 start_seed: int = 0, inputs: InputMode = "position") -> None:
        if isinstance(world, str):
            from worldgen.registry import load_world

            world = load_world(world)
        self.world = world
        self.reward, self.dynamics, self.step_cap = env_setup(world, reward, reward_config, step_cap, crash, start)
        self.crash_mode: CrashMode = crash
        self.starts = ExploringStarts(self.dynamics, [start_seed]) if start == "random" else None
        self._episode = 0
        self._obs_table = self.dynamics.observations(inputs)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(self._obs_table.shape[1],), dtype=np.float32)
        self.action_space = spaces.Discrete(8)
        self._state = self.dynamics.start_state
        self._t = 0

    def _obs(self) -> np.ndarray:
        return self._obs_table[self._state].copy()

    def _info(self, **extra: Any) -> dict[str, Any]:
        w = self.world.shape[1]
        flat = int(self.dynamics.cells(np.array(self._state)))
        return {"cell": divmod(flat, w), "state": int(self._state), "steps": self._t, **extra}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._state = self.dynamics.start_state
        if self.starts is not None:
            self._state = int(self.starts.draw(np.zeros(1, dtype=np.int64), np.array([self._episode]))[0])
        self._episode += 1
        self._t = 0
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < 8:
            raise ParameterError(f"action must be in 0..7, got {action!r}")
        tr = self.dynamics.transition(np.array([self._state]), np.array([a]))
        r = float(transition_reward(self.reward, tr, self.crash_mode == "end").reshape(-1)[0])
        self._state = int(tr.next_state[0])
        self._t += 1
        crash, reached = bool(tr.crashed[0]), bool(tr.reached[0])
        terminated = reached or (crash and self.crash_mode == "end")
        truncated = not terminated and self._t >= self.step_cap
        return self._obs(), r, terminated, truncated, self._info(crashed=crash, reached=reached)


@dataclass
class RolloutResult:
    """Greedy rollouts of K agents: outcome per agent and the visited cell path of each."""

    outcomes: list[Outcome]
    paths: list[np.ndarray]  # each (L, 2) int (row, col), start included; a crash's last cell is where it stood


def greedy_rollout(dynamics: GridDynamics, policy: Callable[[np.ndarray], np.ndarray], agents: int,
                   max_steps: int) -> RolloutResult:
    """Roll out ``agents`` deterministic policies from the start at once.

    ``policy(states)`` maps an (agents,) array of state ids (the flat cells under the Markov
    reading) to an (agents,) array of actions (agent k's action at ``states[k]``; finished agents'
    entries are ignored). Outcome: ``reached`` on arriving at the goal, ``crashed`` on an illegal
    move, ``trapped`` when a state is revisited (a deterministic policy then loops forever) or
    after ``max_steps`` moves.
    """
    w = dynamics.shape[1]
    state = np.full(agents, dynamics.start_state, dtype=np.int64)
    visited = np.zeros((agents, dynamics.num_states), dtype=bool)
    visited[:, dynamics.start_state] = True
    outcome = np.full(agents, -1, dtype=np.int8)  # -1 running, 0 reached, 1 trapped, 2 crashed
    history = [state.copy()]
    lengths = np.ones(agents, dtype=np.int64)
    rows = np.arange(agents)
    if dynamics.start_flat == dynamics.goal_flat:
        outcome[:] = 0
    for _ in range(max_steps):
        live = outcome < 0
        if not live.any():
            break
        act = np.asarray(policy(state), dtype=np.int64)
        tr = dynamics.transition(state, act)
        nxt, crashed, reached = tr.next_state, tr.crashed, tr.reached
        revisit = visited[rows, nxt] & ~crashed & ~reached
        outcome[live & crashed] = 2
        outcome[live & reached] = 0
        outcome[live & revisit] = 1
        moved = live & ~crashed
        state = np.where(moved, nxt, state)
        visited[rows[moved], state[moved]] = True
        lengths += moved
        history.append(state.copy())
    outcome[outcome < 0] = 1
    hist = dynamics.cells(np.stack(history, axis=1))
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
