"""The continuous POMDP world (paper §II, eq. 6): a UAV disc with 36 range sensors, as a gymnasium env.

State: the disc centre (x, y) in metres in the continuous frame of DESIGN.md (x east, y south),
at the world's flight altitude z, and its speed. Action ``[v, ϑ]``: speed in ``[0, v_max]`` and
heading in ``[−π, π]`` (from +x toward +y, i.e. *south* on the map), both clipped to the box;
kinematics eq. (6): ``x += v cos ϑ Δt``, ``y += v sin ϑ Δt``.

Defaults (:class:`UAVConfig`; lengths in cells of the world, converted to metres): ``Δt = 1 s``,
``v_max = 1 cell/s`` (so one step moves at most one cell, like one grid move: the disc cannot
jump over a one-cell wall, the sensors see every cell it can reach next step, and a policy's
resolution matches the grid MDP's); sensor range 6 cells (the region side of fig13's
segmentation, so the sensors see about one region ahead); goal radius 0.5 cell (arriving means
entering the goal cell's inscribed disc); disc radius a quarter cell (worldgen.continuous);
step cap ``2 (H + W)`` (the grid env's).

Observation (the paper's 40 inputs, float32 in [0, 1]): the 36 readings of
:class:`learned.uav_geometry.RayCaster` divided by the sensor range (ray ``k`` at ``10°·k`` in the
world frame), then speed / v_max, x / W, y / H, z / z_max with z_max the flight altitude (z is
fixed, so that input is 1; it is kept for the paper's layout).

Outcomes of a step, in order: the motion segment is cut at its first point within the goal radius
of the goal centre (if any); the disc moving along the (cut) segment is checked with the exact
test that validates planner paths (raster sphere tracing with the exact fallback of
:class:`worldgen.continuous.ContinuousWorld`): touching an obstacle or leaving the map is a crash.
Otherwise the UAV moves, and it has reached the goal when the segment was cut. A crash ends the
episode (``crash="end"``) or is refused (``"refuse"``: the UAV stays, speed 0, the crash reward is
paid, the episode goes on). ``terminated`` = reached or an ending crash; ``truncated`` = the step
cap without termination (gymnasium's two flags, not merged).

Rewards: :class:`learned.uav_reward.UAVReward` (traditional or cumulative, literal or potential
reading, RS none/hard/soft). ``map = "known"`` segments the true map; ``"observed"`` gives every
agent its own map (:class:`learned.observed_map.ObservedMaps`), updated from its rays before the
reward of the step is computed (the reward of arriving at s' uses what the agent sees at s').

The dynamics are vectorised over any number of agents (:class:`UAVCore`); :class:`UAVNavEnv` is
the one-agent gymnasium view and :class:`learned.batched_uav.BatchedUAVEnv` the M-agent view, so
both step through the same code.

Starts (``start``): ``"fixed"`` (the default) starts every episode at the world's start, whose
readings, potential and observed map are computed once and copied. ``"random"`` (exploring
starts, the grid env's ``start = random``) puts episode n of an agent at the centre of a free cell
drawn by draw n of the agent's own ``START`` stream (:mod:`learned.rng`, keyed by its seed), so an
agent starts where it would alone whatever its batch-mates do. The candidate cells are the free
cells whose centre lies outside the goal radius with the disc clear of obstacles there (exact
clearance); a random reset casts the agent's rays there, computes its Φ there and (``map =
observed``) gives it the unknown map plus its own first rays. Otherwise the environment is
deterministic; the agents' randomness lives in their own streams. Evaluation rollouts always start
at the world's start (:class:`learned.uav_planner.ContinuousAgentPlanner`, the trainers' greedy
rollouts).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit

from worldgen.continuous import ContinuousWorld, _trace
from worldgen.errors import ParameterError
from worldgen.world import World

from .modes import CrashMode, InputMode, MapMode, StartMode, check_uav_modes
from .rewards import RewardConfig
from .uav_geometry import RayCaster, segment_clear_edges
from .uav_reward import UAVReward

ENV_ID = "trapbench/UAVNav-v0"
OBS_DIM_EXTRA = 4  # speed, x, y, z


@dataclass(frozen=True)
class UAVConfig:
    """Settings of the continuous world; lengths in cells of the world (see the module docstring)."""

    dt: float = 1.0
    v_max: float = 1.0
    sensor_range: float = 6.0
    goal_radius: float = 0.5
    radius: float = 0.25
    rays: int = 36
    step_cap: int | None = None
    crash: CrashMode = "end"
    map: MapMode = "known"
    start: StartMode = "fixed"
    inputs: InputMode = "position"
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        for name, what in (("dt", "the time step Δt (s)"), ("v_max", "the top speed v_max (cells per second)"),
                           ("sensor_range", "the sensor range (cells)"), ("goal_radius", "the goal radius (cells)")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"{what} must be a positive number, got {name}={v!r}")
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and 0 < self.radius <= 0.5):
            raise ParameterError(f"disc radius must be in (0, 0.5] cells, got radius={self.radius!r}")
        if isinstance(self.rays, bool) or int(self.rays) != self.rays or self.rays < 1:
            raise ParameterError(f"number of rays must be a positive integer, got rays={self.rays!r}")
        if self.step_cap is not None and (isinstance(self.step_cap, bool) or int(self.step_cap) != self.step_cap
                                          or self.step_cap < 1):
            raise ParameterError(f"step cap must be a positive integer, got step_cap={self.step_cap!r}")
        check_uav_modes(self.crash, self.map, self.start, self.inputs)
        if not isinstance(self.reward, RewardConfig):
            raise ParameterError(f"reward must be a learned.rewards.RewardConfig, got {type(self.reward).__name__}")


def random_start_cells(world: World, cw: ContinuousWorld, goal_xy: np.ndarray,
                       goal_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) (K, 2) and centres (K, 2) metres of the cells an exploring start may use: free in
    the world's map, the centre outside the goal radius and the disc clear of obstacles there
    (exact clearance; on polygon worlds a free raster cell can still hold part of a building)."""
    cells = np.argwhere(~np.asarray(world.occ, dtype=bool))
    xy = (cells[:, ::-1] + 0.5) * world.cell_size
    ok = np.hypot(*(xy - goal_xy).T) > goal_radius
    ok[ok] = cw.points_free_exact(xy[ok])
    if not ok.any():
        raise ParameterError("random starts need a free cell outside the goal radius where the disc fits")
    return cells[ok], xy[ok]


def _load(world: World | str) -> World:
    """A World, or a registered world name loaded (an unknown name is a ParameterError, as the issue asks)."""
    if isinstance(world, str):
        from worldgen.errors import UnknownNameError
        from worldgen.registry import load_world

        try:
            return load_world(world)
        except UnknownNameError as e:
            raise ParameterError(str(e.args[0])) from None
    if not isinstance(world, World):
        raise ParameterError(f"world must be a World or a world name, got {type(world).__name__}")
    return world


@njit(cache=True)
def _move(mode, lo, hi, occ, s, h, wm, hm, r, H, W, start, bedges, pos, v, th, dt, gx, gy, rg, p1, code):
    """Eq. (6) for every agent, the motion cut at the goal disc, and the exact disc-segment check.

    ``code``: 0 crash, 1 moved, 2 reached, 3 undecided by the raster (cell worlds never; the caller
    then runs the exact test). Polygon worlds (``mode`` 1) use the bucketed exact edge test.
    """
    for m in range(pos.shape[0]):
        ax = pos[m, 0]
        ay = pos[m, 1]
        dx = v[m] * math.cos(th[m]) * dt
        dy = v[m] * math.sin(th[m]) * dt
        # first t in [0, 1] with |a + t d - g| <= rg
        fx = ax - gx
        fy = ay - gy
        qa = dx * dx + dy * dy
        qb = 2.0 * (fx * dx + fy * dy)
        qc = fx * fx + fy * fy - rg * rg
        t = 1.0
        goal = False
        if qc <= 0.0:
            t = 0.0
            goal = True
        elif qa > 0.0:
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                tg = (-qb - math.sqrt(disc)) / (2.0 * qa)
                if 0.0 <= tg <= 1.0:
                    t = tg
                    goal = True
        bx = ax + t * dx
        by = ay + t * dy
        p1[m, 0] = bx
        p1[m, 1] = by
        if mode == 0:
            c = _trace(lo, hi, occ, s, h, wm, hm, r, ax, ay, bx, by)
        else:
            c = 1 if segment_clear_edges(start, bedges, H, W, ax / s, ay / s, bx / s, by / s, r / s) else 0
        code[m] = 3 if c == 2 else (2 if (c == 1 and goal) else c)


@njit(cache=True)
def _settle(code, p1, v, pos, speed, t, crashed, reached, sense):
    """Apply the move outcomes ``code`` (0 crash, 1 moved, 2 reached): an agent that did not crash
    is at ``p1`` with speed ``v``, a crashed one stays with speed 0; every step counts. ``sense``:
    the agents that moved to a new point and did not reach (they cast their rays; an agent at the
    same point, v = 0, keeps its readings, which are always those of its position, and its
    observed map, which already holds what they hit)."""
    for m in range(code.shape[0]):
        c = code[m]
        crashed[m] = c == 0
        reached[m] = c == 2
        sense[m] = c == 1 and (p1[m, 0] != pos[m, 0] or p1[m, 1] != pos[m, 1])
        if c == 0:
            speed[m] = 0.0
        else:
            pos[m, 0] = p1[m, 0]
            pos[m, 1] = p1[m, 1]
            speed[m] = v[m]
        t[m] += 1


@njit(cache=True)
def _outcomes(crashed, reached, value_next, phi, t, crash_ends, step_cap, terminated, truncated):
    """Keep Φ of the new position where the agent moved; terminated = reached or an ending crash,
    truncated = the step cap without termination."""
    for m in range(crashed.shape[0]):
        if not crashed[m]:
            phi[m] = value_next[m]
        terminated[m] = reached[m] or (crashed[m] and crash_ends)
        truncated[m] = not terminated[m] and t[m] >= step_cap


@njit(cache=True)
def _observations(readings, speed, pos, sensor_range, v_max, width, height, z, out):
    """Fill ``out`` (M, R + 4) float32: readings / range capped at 1, speed / v_max, x / W, y / H, z."""
    R = readings.shape[1]
    for m in range(readings.shape[0]):
        for k in range(R):
            out[m, k] = min(readings[m, k] / sensor_range, 1.0)
        out[m, R] = speed[m] / v_max
        out[m, R + 1] = pos[m, 0] / width
        out[m, R + 2] = pos[m, 1] / height
        out[m, R + 3] = z


@njit(cache=True)
def _reset_rows(which, pos, start_xy, speed, t, readings, start_readings, phi, start_phi):
    """The start state (position, speed 0, step 0, the start's readings and potential) where ``which``."""
    for m in range(which.shape[0]):
        if which[m]:
            pos[m, 0] = start_xy[0]
            pos[m, 1] = start_xy[1]
            speed[m] = 0.0
            t[m] = 0
            readings[m] = start_readings
            phi[m] = start_phi


class UAVCore:
    """The continuous world for ``agents`` agents at once: state arrays and one vectorised step."""

    def __init__(self, world: World | str, agents: int = 1, config: UAVConfig = UAVConfig(),
                 seeds: Sequence[int] | None = None) -> None:
        world = _load(world)
        if not isinstance(config, UAVConfig):
            raise ParameterError(f"config must be a UAVConfig, got {type(config).__name__}")
        if isinstance(agents, bool) or int(agents) != agents or agents < 1:
            raise ParameterError(f"number of agents must be a positive integer, got {agents!r}")
        self.world = world
        self.config = config
        s = world.cell_size
        self.cw = ContinuousWorld.from_world(world, radius_cells=config.radius)
        self.cw.check_start_goal()
        self.dt = float(config.dt)
        self.v_max = float(config.v_max) * s / self.dt
        self.sensor_range = float(config.sensor_range) * s
        self.goal_radius = float(config.goal_radius) * s
        self.start_xy = np.asarray(world.cell_to_xy(world.start), dtype=np.float64)
        self.goal_xy = np.asarray(world.cell_to_xy(world.goal), dtype=np.float64)
        gap = float(np.linalg.norm(self.start_xy - self.goal_xy))
        if gap <= self.goal_radius:
            raise ParameterError(f"goal radius {config.goal_radius} cells covers the start ({gap / s:.3g} cells "
                                 f"from the goal): the episode would be over before it began")
        H, W = world.shape
        self.step_cap = 2 * (H + W) if config.step_cap is None else int(config.step_cap)
        self.crash_ends = config.crash == "end"
        self.rays = RayCaster(self.cw, config.rays, self.sensor_range)
        self.reward = UAVReward(world, config.reward, crash_ends=self.crash_ends)
        self.z = float(world.altitude)
        self.observed = None
        if config.map == "observed":
            from .observed_map import ObservedMaps

            self.observed = ObservedMaps(world.occ, config.reward.segmentation, world.goal, int(agents))
        self.rowcol = config.inputs == "rowcol"
        self.obs_dim = config.rays + OBS_DIM_EXTRA + ((H + W) if self.rowcol else 0)
        self.agents = int(agents)
        self.pos = np.repeat(self.start_xy[None], self.agents, axis=0)
        self.speed = np.zeros(self.agents)
        self.t = np.zeros(self.agents, dtype=np.int64)
        self.phi = np.zeros(self.agents)
        self.readings = np.zeros((self.agents, config.rays))
        self._hits = np.full((self.agents, config.rays, 2), -1, dtype=np.int64)
        self.random_start = config.start == "random"
        if self.random_start:
            self.start_cells, self._start_cells_xy = random_start_cells(world, self.cw, self.goal_xy, self.goal_radius)
        self.seed_starts(range(self.agents) if seeds is None else seeds)
        self.reset(np.ones(self.agents, dtype=bool))
        #: The observation every episode starts with under fixed starts (all agents are at the
        #: start now); None under random starts.
        self.start_observation = None if self.random_start else self.observations()[0].copy()

    # ------------------------------------------------------------------ observation
    def _sense(self, which: np.ndarray) -> None:
        """Cast the rays of the agents in ``which`` and (observed map) mark what they hit."""
        self.rays.cast_into(self.pos, which, self.readings, self._hits)
        if self.observed is not None:
            self.observed.observe(self._hits, which)

    def observations(self) -> np.ndarray:
        """(agents, 40) float32 observation of every agent (module docstring); positions are inside
        the map, so x / W and y / H are in [0, 1]. With ``inputs = rowcol`` (agents, 40 + W + H): a
        one-hot of the column (x) and of the row (y) of the cell the UAV's centre is in follows."""
        base = self.config.rays + OBS_DIM_EXTRA
        out = np.zeros((self.agents, self.obs_dim), dtype=np.float32)
        _observations(self.readings, self.speed, self.pos, self.sensor_range, self.v_max, self.cw.width,
                      self.cw.height, 1.0 if self.z > 0 else 0.0, out[:, :base] if self.rowcol else out)
        if self.rowcol:
            H, W = self.world.shape
            s = self.world.cell_size
            col = np.clip(np.floor(self.pos[:, 0] / s).astype(np.int64), 0, W - 1)
            row = np.clip(np.floor(self.pos[:, 1] / s).astype(np.int64), 0, H - 1)
            agents = np.arange(self.agents)
            out[agents, base + col] = 1.0
            out[agents, base + W + row] = 1.0
        return out

    def values(self, xy: np.ndarray, start: bool = False, rows: np.ndarray | None = None) -> np.ndarray:
        """R after RS at each agent's position ``xy`` (agents, 2) under its map (``start``: one
        position under the map every fixed-start episode starts with; ``rows``: the positions
        ``xy`` (len(rows), 2) of those agents only, under their maps)."""
        if self.observed is not None and self.reward.uses_rs:
            maps = self.observed.initial_multiplier if start else self.observed.multiplier
            m = self.reward.multiplier_at(maps if rows is None else maps[rows], xy)
            return self.reward.value(xy, m)
        return self.reward.value(xy)

    # ------------------------------------------------------------------ dynamics
    def seed_starts(self, seeds: Sequence[int]) -> None:
        """Key each agent's exploring starts by its seed and rewind them (the next reset of an agent
        is its episode 0); a no-op for the draws under fixed starts."""
        from .rng import START, stream_key

        seeds = [int(x) for x in seeds]
        if len(seeds) != self.agents:
            raise ParameterError(f"need one seed per agent ({self.agents}), got {len(seeds)}")
        self._start_keys = stream_key(np.asarray(seeds, dtype=np.uint64), START)
        self.starts_drawn = np.zeros(self.agents, dtype=np.int64)

    def reset(self, which: np.ndarray) -> None:
        """Put the agents in ``which`` at the start of a new episode (speed 0, step 0, fresh map):
        the world's start, or under random starts each one's next drawn cell (module docstring).

        Every fixed-start episode starts in the same state, so its readings, its observed map (the
        empty map plus the start's ray hits) and its potential are computed once and copied.
        """
        which = np.asarray(which, dtype=np.bool_)
        if which.shape != (self.agents,):
            raise ParameterError(f"reset needs a ({self.agents},) mask of agents, got shape {which.shape}")
        if self.random_start:
            self._reset_random(which)
            return
        if not hasattr(self, "_start_readings"):
            d, hits = self.rays.cast(self.start_xy[None])
            self._start_readings = d[0]
            if self.observed is not None:
                self.observed.set_initial(hits[0])
            self._start_phi = float(self.values(self.start_xy[None], start=True)[0])
        _reset_rows(which, self.pos, self.start_xy, self.speed, self.t, self.readings, self._start_readings,
                    self.phi, self._start_phi)
        if self.observed is not None:
            self.observed.reset(which)

    def _reset_random(self, which: np.ndarray) -> None:
        """Random starts: each agent in ``which`` at the centre of its next drawn cell, speed 0, step 0,
        its map back to unknown, then its rays cast (and marked) and its Φ computed there."""
        from .rng import uniform_at

        idx = np.flatnonzero(which)
        if not len(idx):
            return
        u = uniform_at(self._start_keys[idx], self.starts_drawn[idx])
        self.starts_drawn[idx] += 1
        n = len(self._start_cells_xy)
        self.pos[idx] = self._start_cells_xy[np.minimum((u * n).astype(np.int64), n - 1)]
        self.speed[idx] = 0.0
        self.t[idx] = 0
        if self.observed is not None:
            self.observed.reset(which)
        self._sense(which)
        self.phi[idx] = self.values(self.pos[idx], rows=idx)

    def clip_actions(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(speed, heading) of each agent's action, clipped to the action box."""
        a = np.asarray(actions, dtype=np.float64).reshape(self.agents, 2)
        if not np.isfinite(a).all():
            raise ParameterError("actions must be finite numbers [v, heading]")
        # np.minimum/np.maximum: np.clip's scalar-bound overhead is several times theirs
        return (np.minimum(np.maximum(a[:, 0], 0.0), self.v_max), np.minimum(np.maximum(a[:, 1], -np.pi), np.pi))

    def step(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Move every agent one step (no resets); returns reward, crashed, reached, terminated, truncated."""
        v, th = self.clip_actions(actions)
        p0 = self.pos
        p1 = np.empty_like(p0)
        code = np.empty(self.agents, dtype=np.int64)
        cw, rc = self.cw, self.rays
        _move(rc._mode, cw.lower, cw.upper, cw._occ, cw.cell_size, cw.h, cw.width, cw.height, cw.radius,
              *rc.shape, rc._start, rc._bedges, p0, v, th, self.dt, self.goal_xy[0], self.goal_xy[1],
              self.goal_radius, p1, code)
        unsure = code == 3
        if unsure.any():
            ok = cw.segments_free_exact(p0[unsure], p1[unsure])
            hit = np.hypot(*(p1[unsure] - self.goal_xy).T) <= self.goal_radius * (1 + 1e-12)
            code[unsure] = np.where(ok, np.where(hit, 2, 1), 0)
        crashed, reached, sense = (np.empty(self.agents, dtype=np.bool_) for _ in range(3))
        _settle(code, p1, v, self.pos, self.speed, self.t, crashed, reached, sense)
        self._sense(sense)
        value_next = self.values(self.pos)
        reward = self.reward.step(self.phi, value_next, crashed, reached)
        terminated, truncated = np.empty(self.agents, dtype=np.bool_), np.empty(self.agents, dtype=np.bool_)
        _outcomes(crashed, reached, value_next, self.phi, self.t, self.crash_ends, self.step_cap, terminated, truncated)
        return {"reward": reward, "crashed": crashed, "reached": reached, "terminated": terminated,
                "truncated": truncated}

    # ------------------------------------------------------------------ picture
    def render_frame(self, agent: int = 0, trail: np.ndarray | None = None, px: int | None = None) -> np.ndarray:
        """RGB frame (uint8) of the world, agent ``agent``'s rays, its trail and the goal."""
        H, W = self.world.shape
        px = px or max(4, min(24, 480 // max(H, W)))
        k = px / self.world.cell_size
        img = np.full((H * px, W * px, 3), 255, dtype=np.uint8)
        if self.cw.from_cells:
            img[np.kron(self.world.occ, np.ones((px, px), dtype=bool))] = (60, 60, 60)
        else:
            for poly in self.cw.polygons:
                pts = np.round(np.asarray(poly.exterior.coords)[:, :2] * k * 16).astype(np.int32)
                cv2.fillPoly(img, [pts], (60, 60, 60), lineType=cv2.LINE_AA, shift=4)
        if self.observed is not None:
            seen = np.kron(self.observed.occ[agent], np.ones((px, px), dtype=bool))
            img[seen] = (150, 40, 40)
        p = self.pos[agent]
        ends = p + self.readings[agent][:, None] * np.column_stack([np.cos(self.rays.angles), np.sin(self.rays.angles)])
        c = tuple(int(v) for v in np.round(p * k))
        for e in ends:
            cv2.line(img, c, tuple(int(v) for v in np.round(e * k)), (80, 170, 255), 1, cv2.LINE_AA)
        if trail is not None and len(trail) > 1:
            cv2.polylines(img, [np.round(np.asarray(trail) * k).astype(np.int32)], False, (30, 120, 30), 2, cv2.LINE_AA)
        g = tuple(int(v) for v in np.round(self.goal_xy * k))
        cv2.circle(img, g, max(2, int(round(self.goal_radius * k))), (0, 160, 0), -1, cv2.LINE_AA)
        cv2.circle(img, c, max(2, int(round(self.cw.radius * k))), (0, 0, 200), -1, cv2.LINE_AA)
        cv2.putText(img, "heading from +x (east) toward +y (south)", (3, img.shape[0] - 4),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
        return img


class UAVNavEnv(gym.Env):
    """One UAV in the continuous world (module docstring); ``world`` a World or a registered name.

    Keyword arguments are :class:`UAVConfig` fields (``reward=`` a ``RewardConfig``), or pass
    ``config=``. ``info`` has the ``position`` (metres), ``steps``, ``crashed`` and ``reached``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world: World | str, config: UAVConfig | None = None, render_mode: str | None = None,
                 **settings: Any) -> None:
        if config is not None and settings:
            raise ParameterError("give either config= or individual settings, not both")
        if render_mode not in (None, "rgb_array"):
            raise ParameterError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.core = UAVCore(world, 1, config if config is not None else UAVConfig(**settings))
        self.world = self.core.world
        self.render_mode = render_mode
        c = self.core
        self.observation_space = spaces.Box(0.0, 1.0, shape=(c.obs_dim,), dtype=np.float32)
        self.action_space = spaces.Box(np.array([0.0, -np.pi], dtype=np.float32),
                                       np.array([c.v_max, np.pi], dtype=np.float32), dtype=np.float32)
        self._trail: list[np.ndarray] = [c.pos[0].copy()]

    def _info(self, **extra: Any) -> dict[str, Any]:
        return {"position": self.core.pos[0].copy(), "steps": int(self.core.t[0]), **extra}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode; ``seed`` (random starts) keys and rewinds the exploring starts (default seed 0)."""
        super().reset(seed=seed)
        if seed is not None:
            self.core.seed_starts([seed])
        self.core.reset(np.ones(1, dtype=bool))
        self._trail = [self.core.pos[0].copy()]
        return self.core.observations()[0], self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        out = self.core.step(np.asarray(action, dtype=np.float64).reshape(1, 2))
        self._trail.append(self.core.pos[0].copy())
        info = self._info(crashed=bool(out["crashed"][0]), reached=bool(out["reached"][0]))
        return (self.core.observations()[0], float(out["reward"][0]), bool(out["terminated"][0]),
                bool(out["truncated"][0]), info)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.core.render_frame(0, np.asarray(self._trail))


def register_env() -> None:
    """Register :data:`ENV_ID` with gymnasium (idempotent; done on import)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="learned.uavenv:UAVNavEnv")


register_env()
