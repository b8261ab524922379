"""One harness that scores every planner and trained agent the same way (DESIGN.md "Evaluation").

For every run it records the outcome *re-checked from the trajectory*, whatever the planner
claimed, by one rule for everybody:

1. no trajectory → ``failed``;
2. the trajectory leaves the map or passes through an obstacle cell (the centreline sampled every
   :data:`SAMPLE_STEP` cells along each segment; a grid path is checked exactly with the move
   rule, corner cutting included) → ``crashed``;
3. it does not start in the start cell → ``failed``;
4. it ends in the goal cell → ``reached``;
5. otherwise the planner's own word decides between ``crashed`` (an agent stopped by a crash
   that the trajectory does not include), ``failed`` (no solution in the budget) and
   ``trapped`` (everything else that stops short of the goal: a stall, a loop, the step cap).

The geodesic cost-to-go field (the A* distance field from the goal) gives the optimum — the A*
path length, so ``optimality_ratio = length / optimum`` (continuous planners that cut corners
can score below 1) — and the trap diagnosis of every run that stops short: the step after which
the cost-to-go no longer improves by more than a small tolerance within :data:`STALL_WINDOW`
steps, stored in the run's stats.

Learned cells (world, agent configuration, seeds) train their agents in one batch through a
*learned backend* (see :func:`register_backend`), then score each agent's greedy rollout like any
planner, with the training metrics (episodes, environment steps, wall time, episodes to
converge) and the learning curve beside it.
"""
from __future__ import annotations

import functools
import importlib
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from worldgen.errors import ParameterError, TrapbenchError, UnknownNameError
from worldgen.grid import is_valid_path
from worldgen.planning import Budget, Outcome, Planner, PlanResult, trajectory_length
from worldgen.registry import load_world
from worldgen.world import World

from .experiment import Cell, Entry

#: Spacing (in cells) of the points at which the harness tests a continuous trajectory's segments.
SAMPLE_STEP = 0.05
#: Steps without cost-to-go gain after which a stopped-short trajectory is diagnosed as stalled.
STALL_WINDOW = 50


class NotAvailableError(UnknownNameError):
    """A planner or agent named by an experiment does not exist (yet) in this installation."""


# --------------------------------------------------------------------------------------------
# worlds


@dataclass(frozen=True)
class WorldContext:
    """A world with what scoring needs: its geodesic cost-to-go field and the A* optimum (metres)."""

    spec: str
    world: World
    field: np.ndarray      # cost-to-go to the goal in cell units (inf where unreachable)
    optimum_m: float       # A* optimal length start→goal in metres (inf if unreachable)


@functools.lru_cache(maxsize=32)
def world_context(spec: str) -> WorldContext:
    """Load a world by name and compute its cost-to-go field once per process."""
    world = load_world(spec)
    fld = _distance_field(world.occ, world.goal)
    return WorldContext(spec, world, fld, float(fld[world.start]) * world.cell_size)


def _distance_field(occ: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    try:
        from baselines.astar import distance_field  # numba Dijkstra, fastest
    except ImportError:
        from worldgen.distance import distance_field
    return np.asarray(distance_field(occ, goal), dtype=float)


# --------------------------------------------------------------------------------------------
# planners

PlannerFactory = Callable[[dict[str, Any]], Planner]
_EXTRA_PLANNERS: dict[str, PlannerFactory] = {}


def register_planner(name: str, factory: PlannerFactory) -> None:
    """Make a planner available to experiments under ``name`` (for plugins; the registry comes first)."""
    _EXTRA_PLANNERS[name] = factory


def _registry() -> Any | None:
    try:
        return importlib.import_module("evaluation.planner_registry")
    except ModuleNotFoundError as exc:
        if exc.name == "evaluation.planner_registry":
            return None
        raise


def available_planners() -> list[str]:
    """Every planner name an experiment can use here."""
    names = set(_EXTRA_PLANNERS)
    reg = _registry()
    if reg is not None:
        names.update(reg.planner_names())
    else:
        try:
            import baselines.astar  # noqa: F401
            names.add("astar")
        except ImportError:
            pass
    return sorted(names)


def make_planner(name: str, params: dict[str, Any]) -> Planner:
    """Build a planner by registry name (or ``module:factory``) with validated parameters."""
    if name in _EXTRA_PLANNERS:
        return _EXTRA_PLANNERS[name](dict(params))
    if ":" in name:
        mod, _, attr = name.partition(":")
        try:
            factory = getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as exc:
            raise NotAvailableError(f"planner {name!r} cannot be imported: {exc}") from None
        return factory(dict(params))
    reg = _registry()
    if reg is not None:
        if name not in reg.planner_names():
            raise NotAvailableError(f"planner {name!r} is not available; available: {', '.join(available_planners())}")
        return reg.make_planner(name, {k: _param_str(v) for k, v in params.items()})
    if name == "astar":
        try:
            from baselines.astar import AStarPlanner
        except ImportError:
            raise NotAvailableError("planner 'astar' is not available (baselines.astar is missing)") from None
        if params:
            raise ParameterError(f"astar: takes no parameters, got {', '.join(sorted(params))}")
        return AStarPlanner()
    raise NotAvailableError(f"planner {name!r} is not available (yet); available: "
                            f"{', '.join(available_planners()) or 'none'}")


def _param_str(v: Any) -> str:
    """Parameters go to the registry as the strings a user would type after ``--param k=``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


# --------------------------------------------------------------------------------------------
# learned agents


@dataclass
class AgentRun:
    """What a learned backend returns for one agent of a batch."""

    seed: int
    result: PlanResult                       # the greedy evaluation rollout, through the planner interface
    train_episodes: int
    env_steps: int
    train_wall_s: float                      # the batch's wall time divided among its agents
    episodes_to_converge: int | None
    curve: dict[str, np.ndarray]             # per-episode arrays: return, success, steps, epsilon
    stats: dict[str, Any] = field(default_factory=dict)


class LearnedBackend(Protocol):
    """Trains a batch of independent agents on one world and evaluates each greedily."""

    def check(self, config: dict[str, Any]) -> None:
        """Raise a :class:`TrapbenchError` naming any bad key or value of the agent config."""

    def train(self, world: World, config: dict[str, Any], seeds: tuple[int, ...], budget: Budget) -> list[AgentRun]:
        """Train one agent per seed (in one batch) and return them in seed order."""


_BACKENDS: dict[str, Callable[[], LearnedBackend]] = {}


def register_backend(algo: str, loader: Callable[[], LearnedBackend]) -> None:
    """Make a trainer available to ``[[agent]] algo = ...`` entries (``loader`` imports lazily)."""
    _BACKENDS[algo] = loader


def _backend(algo: str) -> LearnedBackend:
    _load_builtin_backends()
    if algo not in _BACKENDS:
        raise NotAvailableError(f"agent algo {algo!r} is not available (yet); available: "
                                f"{', '.join(sorted(_BACKENDS)) or 'none'}")
    return _BACKENDS[algo]()


def available_algos() -> list[str]:
    _load_builtin_backends()
    return sorted(_BACKENDS)


def _load_builtin_backends() -> None:
    try:
        mod = importlib.import_module("evaluation.learned_backends")
    except ModuleNotFoundError as exc:
        if exc.name != "evaluation.learned_backends":
            raise
        return
    mod.register_all(register_backend)


# --------------------------------------------------------------------------------------------
# checking entries


def check_entry(entry: Entry) -> None:
    """Build the entry's planner (or check its agent config) once, so bad names and values fail early."""
    if entry.kind == "planner":
        make_planner(entry.name, entry.params)
    else:
        _backend(entry.name).check(dict(entry.params))


# --------------------------------------------------------------------------------------------
# scoring


@dataclass
class RunRecord:
    """One scored run: what the store keeps (see :mod:`evaluation.store` for the columns)."""

    run_key: str
    cell_key: str
    kind: str
    planner: str
    label: str
    params: dict[str, Any]
    budget: dict[str, Any]
    world: str
    world_hash: str
    seed: int
    status: str = "ok"                       # "ok" or "error"
    error: str | None = None
    outcome: str | None = None
    claimed_outcome: str | None = None
    reason: str | None = None
    length_m: float | None = None
    optimum_m: float | None = None
    optimality_ratio: float | None = None
    time_s: float | None = None
    train_episodes: int | None = None
    env_steps: int | None = None
    train_wall_s: float | None = None
    episodes_to_converge: int | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    trajectory: np.ndarray | None = None
    curve: dict[str, np.ndarray] | None = None
    wall_s: float = 0.0
    started_at: float = 0.0
    finished_at: float = 0.0


#: Disc radius (cells) of the harness's centreline check against polygon geometry.
CENTRELINE_RADIUS_CELLS = 1e-6


def first_collision(world: World, traj: np.ndarray) -> int | None:
    """Index of the first segment (or point, for a one-point trajectory) that leaves the map or enters an obstacle.

    The obstacles are the world's continuous geometry: for a world with building polygons (the
    London block) the polygons themselves, checked exactly for the centreline (the conservative
    grid covers more than the buildings, so a valid flight may cross obstacle *cells*); otherwise
    the obstacle cells, sampled every ``SAMPLE_STEP`` cells along each segment.
    """
    if world.metadata.get("obstacle_polygons"):
        from worldgen.continuous import continuous_world, validate_trajectory

        # a point disc (1e-6 cell): the validator allows touching, so radius 0 would accept points inside
        check = validate_trajectory(continuous_world(world, CENTRELINE_RADIUS_CELLS), traj)
        return None if check.ok else int(check.first_bad or 0)
    t = np.asarray(traj, dtype=float).reshape(-1, 2) / world.cell_size  # cell units, x = col, y = row
    h, w = world.shape
    if len(t) == 1:
        seg_pts, seg_id = t, np.zeros(1, dtype=np.int64)
    else:
        d = np.diff(t, axis=0)
        n = np.maximum(1, np.ceil(np.linalg.norm(d, axis=1) / SAMPLE_STEP).astype(np.int64))
        seg_id = np.repeat(np.arange(len(d)), n + 1)
        offs = np.arange(seg_id.size) - np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
        frac = offs / np.repeat(n, n + 1)
        seg_pts = t[seg_id] + d[seg_id] * frac[:, None]
    x, y = seg_pts[:, 0], seg_pts[:, 1]
    outside = (x < 0) | (y < 0) | (x > w) | (y > h)
    col = np.clip(np.floor(x).astype(np.int64), 0, w - 1)
    row = np.clip(np.floor(y).astype(np.int64), 0, h - 1)
    bad = outside | world.occ[row, col]
    if not bad.any():
        return None
    return int(seg_id[np.argmax(bad)])


def stall_index(world: World, fld: np.ndarray, traj: np.ndarray, window: int = STALL_WINDOW,
                tol: float = 1e-6) -> int | None:
    """First trajectory point after which the cost-to-go fails to improve on its best for ``window`` points.

    None when the trajectory keeps making progress (or is shorter than the window).
    """
    t = np.asarray(traj, dtype=float).reshape(-1, 2)
    if len(t) <= window:
        return None
    h, w = world.shape
    cols = np.clip(np.floor(t[:, 0] / world.cell_size).astype(np.int64), 0, w - 1)
    rows = np.clip(np.floor(t[:, 1] / world.cell_size).astype(np.int64), 0, h - 1)
    c = fld[rows, cols]
    best = np.minimum.accumulate(np.where(np.isfinite(c), c, np.inf))
    # index of the last strict improvement at or before each point
    improved = np.r_[True, best[1:] < best[:-1] - tol]
    last = np.maximum.accumulate(np.where(improved, np.arange(len(c)), 0))
    stalled = np.nonzero(np.arange(len(c)) - last >= window)[0]
    return int(last[stalled[0]]) if stalled.size else None


def trap_diagnosis(ctx: WorldContext, traj: np.ndarray) -> dict[str, Any]:
    """Why a trajectory that stops short looks trapped, judged on the geodesic field.

    Uses the shared detector :func:`worldgen.progress.detect` (stall / revisit) where it exists,
    and :func:`stall_index` otherwise; the keys are ``trap_test``, ``trap_step`` and ``trap_detail``.
    """
    try:
        from worldgen.progress import detect
    except ImportError:
        s = stall_index(ctx.world, ctx.field, traj)
        return {"trap_test": None if s is None else "stall", "trap_step": s, "trap_detail": ""}
    v = detect(ctx.field, ctx.world.cell_size, traj)
    return {"trap_test": None if v is None else v.reason, "trap_step": None if v is None else int(v.step),
            "trap_detail": "" if v is None else v.detail}


def recheck(ctx: WorldContext, result: PlanResult) -> tuple[Outcome, str]:
    """The uniform outcome of a planner's result (module docstring), with a one-line reason."""
    world = ctx.world
    claimed = Outcome(result.outcome)
    traj = np.asarray(result.trajectory, dtype=float).reshape(-1, 2)
    if len(traj) == 0:
        return Outcome.FAILED, "no trajectory" if claimed is not Outcome.FAILED else str(result.stats.get("reason", "no solution"))
    if result.cells is not None and len(result.cells) > 0:
        if not is_valid_path(world.occ, result.cells):
            return Outcome.CRASHED, "grid path breaks the move rule (obstacle, jump or corner cut)"
    k = first_collision(world, traj)
    if k is not None:
        x, y = traj[min(k, len(traj) - 1)]
        return Outcome.CRASHED, f"segment {k} from ({x:.2f}, {y:.2f}) m leaves the map or hits an obstacle"
    if world.xy_to_cell(*traj[0]) != world.start:
        return Outcome.FAILED, f"trajectory starts at {tuple(np.round(traj[0], 2))} m, not in the start cell"
    if world.xy_to_cell(*traj[-1]) == world.goal:
        return Outcome.REACHED, "ends in the goal cell"
    if claimed is Outcome.CRASHED:
        return Outcome.CRASHED, "the planner reports a crash"
    if claimed is Outcome.FAILED:
        return Outcome.FAILED, str(result.stats.get("reason", "no solution within the budget"))
    if claimed is Outcome.REACHED:
        return Outcome.TRAPPED, "claimed reached, but the trajectory stops short of the goal cell"
    return Outcome.TRAPPED, str(result.stats.get("reason", "stopped short of the goal"))


def score(ctx: WorldContext, result: PlanResult, record: RunRecord) -> RunRecord:
    """Fill ``record`` with the uniform outcome and metrics of ``result``."""
    outcome, reason = recheck(ctx, result)
    traj = np.asarray(result.trajectory, dtype=float).reshape(-1, 2)
    length = trajectory_length(traj) if len(traj) else math.nan
    record.outcome = outcome.value
    record.claimed_outcome = Outcome(result.outcome).value
    record.reason = reason
    record.length_m = length if math.isfinite(length) else None
    record.optimum_m = ctx.optimum_m if math.isfinite(ctx.optimum_m) else None
    if outcome is Outcome.REACHED and record.optimum_m and record.optimum_m > 0:
        record.optimality_ratio = length / record.optimum_m
    record.time_s = float(result.time_s)
    stats = dict(result.stats)
    if outcome is not Outcome.REACHED and len(traj):
        stats.update(trap_diagnosis(ctx, traj))
        h, w = ctx.world.shape
        end = ctx.world.xy_to_cell(*traj[-1])
        if 0 <= end[0] < h and 0 <= end[1] < w and math.isfinite(ctx.field[end]):
            stats["final_cost_to_go_m"] = float(ctx.field[end]) * ctx.world.cell_size
    record.stats = stats
    record.trajectory = traj
    return record


def _record(cell: Cell, seed: int) -> RunRecord:
    e = cell.entry
    return RunRecord(run_key=cell.run_key(seed), cell_key=cell.key, kind=e.kind, planner=e.name, label=e.label,
                     params=dict(e.params), budget={"time_s": e.budget.time_s, "steps": e.budget.steps},
                     world=cell.world, world_hash=cell.world_hash, seed=int(seed), started_at=time.time())


def _error(rec: RunRecord, exc: BaseException) -> RunRecord:
    rec.status = "error"
    if isinstance(exc, TrapbenchError):
        rec.error = f"{type(exc).__name__}: {exc}"
    else:
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        rec.error = "".join(tb[-6:])[-4000:]
    rec.finished_at = time.time()
    rec.wall_s = rec.finished_at - rec.started_at
    return rec


# --------------------------------------------------------------------------------------------
# running cells


def run_cell(cell: Cell, seeds: tuple[int, ...] | None = None) -> list[RunRecord]:
    """Run ``seeds`` (default all) of a cell and score each; an exception becomes an error record, never a raise."""
    seeds = cell.seeds if seeds is None else seeds
    if cell.entry.kind == "agent":
        return _run_learned(cell, seeds)
    out: list[RunRecord] = []
    try:
        ctx = world_context(cell.world)
        planner = make_planner(cell.entry.name, cell.entry.params)
    except Exception as exc:  # noqa: BLE001 - recorded, the other cells go on
        return [_error(_record(cell, s), exc) for s in seeds]
    _warm_up(planner, ctx, cell)
    for s in seeds:
        rec = _record(cell, s)
        try:
            res = planner.plan(ctx.world, cell.entry.budget, int(s))
            score(ctx, res, rec)
        except Exception as exc:  # noqa: BLE001
            out.append(_error(rec, exc))
            continue
        rec.finished_at = time.time()
        rec.wall_s = rec.finished_at - rec.started_at
        out.append(rec)
    return out


_warmed: set[str] = set()


def _warm_up(planner: Any, ctx: WorldContext, cell: Cell) -> None:
    """One untimed, short run per (planner configuration, world) and process, discarded.

    The first run in a fresh worker pays one-off costs (imports, loading compiled kernels, building
    the world's clearance raster) that are not planning time; without this the first seed of each
    worker would be charged for them.
    """
    key = cell.key
    if key in _warmed:
        return
    _warmed.add(key)
    b = cell.entry.budget
    short = Budget(time_s=0.05 if b.time_s is None else min(b.time_s, 0.05), steps=b.steps)
    try:
        planner.plan(ctx.world, short, int(cell.seeds[0]))
    except Exception:  # noqa: BLE001 - the timed runs report any real error
        pass


def _run_learned(cell: Cell, seeds: tuple[int, ...]) -> list[RunRecord]:
    recs = [_record(cell, s) for s in seeds]
    try:
        ctx = world_context(cell.world)
        backend = _backend(cell.entry.name)
        t0 = time.time()
        agents = backend.train(ctx.world, dict(cell.entry.params), tuple(int(s) for s in seeds), cell.entry.budget)
        if [a.seed for a in agents] != [int(s) for s in seeds]:
            raise TrapbenchError(f"learned backend {cell.entry.name!r} returned agents for seeds "
                                 f"{[a.seed for a in agents]}, expected {list(seeds)}")
    except Exception as exc:  # noqa: BLE001
        return [_error(r, exc) for r in recs]
    t1 = time.time()
    for rec, a in zip(recs, agents):
        try:
            score(ctx, a.result, rec)
        except Exception as exc:  # noqa: BLE001
            _error(rec, exc)
            continue
        rec.stats.update(a.stats)
        rec.train_episodes = int(a.train_episodes)
        rec.env_steps = int(a.env_steps)
        rec.train_wall_s = float(a.train_wall_s)
        rec.episodes_to_converge = None if a.episodes_to_converge is None else int(a.episodes_to_converge)
        rec.curve = {k: np.asarray(v) for k, v in a.curve.items()}
        rec.started_at, rec.finished_at = t0, t1
        rec.wall_s = (t1 - t0) / max(1, len(recs))
    return recs


def limit_threads() -> None:
    """One BLAS/torch thread per worker process (call first in a worker, before heavy imports).

    torch is not imported here (classical cells do not need it); it reads ``OMP_NUM_THREADS``
    when a learned backend imports it later.
    """
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"  # torch, numba and BLAS read these when first imported
    torch = sys.modules.get("torch")
    if torch is None:
        return
    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass  # already set in this process
