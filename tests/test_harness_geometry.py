"""The harness re-checks trajectories against the world's own continuous geometry."""
from __future__ import annotations

import numpy as np

from evaluation.harness import first_collision
from worldgen.world import World


def _polygon_world() -> World:
    # One building occupying [1.2, 1.8] x [1.2, 1.8] m; the conservative grid marks cell (1, 1).
    occ = np.zeros((4, 4), dtype=bool)
    occ[1, 1] = True
    poly = {"exterior": [[1.2, 1.2], [1.8, 1.2], [1.8, 1.8], [1.2, 1.8]]}
    return World(occ, (0, 0), (3, 3), cell_size=1.0, name="poly", metadata={"obstacle_polygons": [poly]})


def test_polygon_world_uses_the_polygons_not_the_obstacle_cells() -> None:
    w = _polygon_world()
    # Crosses obstacle cell (1, 1) at y = 1.1 m but passes below the building: valid.
    assert first_collision(w, np.array([[0.5, 1.1], [3.5, 1.1]])) is None
    # Through the building: the first segment collides.
    assert first_collision(w, np.array([[0.5, 1.5], [3.5, 1.5], [3.5, 3.5]])) == 0
    # Second segment collides.
    assert first_collision(w, np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 3.5]])) == 1


def test_grid_world_uses_the_obstacle_cells() -> None:
    w = _polygon_world()
    grid = World(w.occ, w.start, w.goal, cell_size=1.0, name="grid")
    assert first_collision(grid, np.array([[0.5, 1.1], [3.5, 1.1]])) == 0
    assert first_collision(grid, np.array([[0.5, 0.5], [3.5, 0.5]])) is None
