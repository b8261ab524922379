"""Scoring: the one rule that turns any planner's or agent's result into an outcome and metrics.

One job: re-check a result from its trajectory (:func:`recheck`, the rule in
:mod:`evaluation.harness`'s docstring), measure it against the world context's optimum, and
diagnose a run that stops short (:func:`trap_diagnosis`); :func:`score` fills a
:class:`RunRecord`, the row the store keeps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from worldgen.grid import is_valid_path
from worldgen.planning import Outcome, PlanResult, trajectory_length
from worldgen.world import World

from .world_context import WorldContext

#: Spacing (in cells) of the points at which the harness tests a continuous trajectory's segments.
SAMPLE_STEP = 0.05
#: Steps without cost-to-go gain after which a stopped-short trajectory is diagnosed as stalled.
STALL_WINDOW = 50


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
