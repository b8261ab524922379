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

The jobs live in their own modules, all re-exported here: the registries
(:mod:`evaluation.registries`), the world context (:mod:`evaluation.world_context`), scoring and
trap diagnosis (:mod:`evaluation.scoring`), the learned-backend types
(:mod:`evaluation.learned_types`); this module runs cells.
"""
from __future__ import annotations

import hashlib
import inspect
import os
import sys
import time
import traceback
from typing import Any

import numpy as np

from worldgen.errors import TrapbenchError
from worldgen.planning import Budget

from .experiment import Cell
from .learned_types import AgentRun, Checkpointing, CheckpointSpec, LearnedBackend
from .registries import (NotAvailableError, PlannerFactory, _backend, _load_builtin_backends, _param_str, _registry,
                         available_algos, available_planners, check_entry, make_planner, register_backend,
                         register_planner)
from .scoring import (CENTRELINE_RADIUS_CELLS, SAMPLE_STEP, STALL_WINDOW, RunRecord, first_collision, recheck, score,
                      stall_index, trap_diagnosis)
from .world_context import WorldContext, _distance_field, world_context

__all__ = ["AgentRun", "CENTRELINE_RADIUS_CELLS", "LearnedBackend", "NotAvailableError", "PlannerFactory",
           "RunRecord", "SAMPLE_STEP", "STALL_WINDOW", "WorldContext", "available_algos", "available_planners",
           "check_entry", "first_collision", "limit_threads", "make_planner", "recheck", "register_backend",
           "register_planner", "run_cell", "score", "stall_index", "trap_diagnosis", "world_context",
           "_backend", "_distance_field", "_load_builtin_backends", "_param_str", "_registry"]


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


def run_cell(cell: Cell, seeds: tuple[int, ...] | None = None,
             checkpointing: Checkpointing | None = None) -> list[RunRecord]:
    """Run ``seeds`` (default all) of a cell and score each; an exception becomes an error record, never a raise.

    ``checkpointing``: where a learned batch saves its trainer while it trains and resumes from."""
    seeds = cell.seeds if seeds is None else seeds
    if cell.entry.kind == "agent":
        return _run_learned(cell, seeds, checkpointing)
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


def batch_checkpoint(cell: Cell, seeds: tuple[int, ...], checkpointing: Checkpointing) -> CheckpointSpec:
    """The checkpoint of one batch: keyed by a digest of its run keys (config, trainer revision,
    world and seeds), so a changed batch never resumes another's trainer."""
    key = hashlib.sha256("\n".join(cell.run_key(s) for s in seeds).encode()).hexdigest()
    return CheckpointSpec(str(checkpointing.path(key)), key, checkpointing.every_s)


def _run_learned(cell: Cell, seeds: tuple[int, ...], checkpointing: Checkpointing | None = None) -> list[RunRecord]:
    recs = [_record(cell, s) for s in seeds]
    spec = None if checkpointing is None else batch_checkpoint(cell, seeds, checkpointing)
    try:
        ctx = world_context(cell.world)
        backend = _backend(cell.entry.name)
        t0 = time.time()
        if spec is not None and "checkpoint" not in inspect.signature(backend.train).parameters:
            spec = None  # a plugin backend written before checkpoints: trains without one
        extra = {} if spec is None else {"checkpoint": spec}
        agents = backend.train(ctx.world, dict(cell.entry.params), tuple(int(s) for s in seeds), cell.entry.budget,
                               **extra)
        if [a.seed for a in agents] != [int(s) for s in seeds]:
            raise TrapbenchError(f"learned backend {cell.entry.name!r} returned agents for seeds "
                                 f"{[a.seed for a in agents]}, expected {list(seeds)}")
    except Exception as exc:  # noqa: BLE001
        return [_error(r, exc) for r in recs]
    if spec is not None:  # trained: the runs are in memory, the driver stores them next
        from learned.checkpoint import Checkpoint

        Checkpoint(spec.path, spec.key).clear()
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
