"""Plain reference geometry for the planner tests: brute-force clearance of densely sampled paths."""
from __future__ import annotations

import numpy as np

from worldgen.world import World


def dense_points(traj: np.ndarray, step: float) -> np.ndarray:
    """Points along the polyline ``traj`` (K,2) at most ``step`` apart, vertices included."""
    t = np.asarray(traj, dtype=float).reshape(-1, 2)
    out = [t[:1]]
    for a, b in zip(t[:-1], t[1:]):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.concatenate(out)


def brute_clearance(world: World, pts: np.ndarray) -> np.ndarray:
    """Distance of each point to the nearest obstacle square or the map frame (metres), by brute force."""
    s = world.cell_size
    h, w = world.shape
    cells = np.argwhere(world.occ).astype(float)
    p = np.asarray(pts, dtype=float).reshape(-1, 2)
    best = np.minimum(np.minimum(p[:, 0], w * s - p[:, 0]), np.minimum(p[:, 1], h * s - p[:, 1]))
    for i in range(0, len(p), 2048):
        q = p[i:i + 2048]
        if len(cells):
            dx = np.maximum(np.maximum(cells[None, :, 1] * s - q[:, None, 0], 0.0), q[:, None, 0] - (cells[None, :, 1] + 1) * s)
            dy = np.maximum(np.maximum(cells[None, :, 0] * s - q[:, None, 1], 0.0), q[:, None, 1] - (cells[None, :, 0] + 1) * s)
            best[i:i + 2048] = np.minimum(best[i:i + 2048], np.hypot(dx, dy).min(axis=1))
    return np.maximum(best, 0.0)


def dense_path_ok(world: World, traj: np.ndarray, radius_m: float, step_cells: float = 0.01) -> bool:
    """True when every densely sampled disc centre along ``traj`` keeps clearance >= radius (to 1e-9)."""
    pts = dense_points(traj, step_cells * world.cell_size)
    return bool((brute_clearance(world, pts) >= radius_m - 1e-9).all())
