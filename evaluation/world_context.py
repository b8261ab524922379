"""The world context the harness scores against: a world with its geodesic cost-to-go field.

One job: load a world by name and compute, once per process, the A* distance field from its goal
(the cost-to-go of every cell) and the optimum it gives. Scoring (:mod:`evaluation.scoring`),
validation (:mod:`evaluation.experiment`) and reports read it.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from worldgen.registry import load_world
from worldgen.world import World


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
