"""Artificial potential fields in the continuous world: APF and APF-RS (region-segmentation targets).

APF (Khatib 1986). At the disc centre ``p`` (cell units) the force is

- attraction toward the target ``t``: ``k_att * (t - p) / |t - p|`` (conic: constant magnitude);
- repulsion, summed over the obstacles (the occupancy grid's merged rectangles) and the four
  sides of the map frame, from each one within the influence radius ``rho0``:
  ``k_rep * (1/rho - 1/rho0) / rho**2`` along the unit vector from the obstacle's nearest point,
  where ``rho`` is the clearance of the disc's edge from that obstacle (distance minus the
  radius, floored at 1e-3 cells). Summing (rather than taking only the nearest obstacle) keeps
  the field smooth at corridor mouths, where the nearest obstacle switches back and forth.

Each step moves ``step`` cells along the force. A step whose swept disc would collide (exact
segment test) is halved up to three times; if none is free the UAV stays put (the trap test then
sees a revisit). The run ends:

- ``reached`` when the disc centre is within ``goal_tol`` cells of the goal and the straight final
  segment to the goal centre is free (the whole trajectory then passes the shared validator);
- ``trapped`` when the shared detector (:mod:`worldgen.progress`) finds a stall (no gain of
  ``min_gain`` cells in geodesic cost-to-go over ``window`` steps), a revisit (back within
  ``revisit_tol`` cells of a position at least 4 steps old, with the same target), or the step
  cap ``max_steps`` is hit;
- ``failed`` when the goal is unreachable (infinite cost-to-go at the start): nothing to try.

APF-RS is the same planner with the attractive target taken from region segmentation
(:mod:`worldgen.segmentation`): the next border part on the border graph's route from the UAV's
cell to the goal (the part's free cell nearest its centroid), switching to the next part on
arrival (the UAV's cell is in the part, or within ``arrive_tol`` cells of its target point), and
to the goal once the route is empty (the UAV shares a component of a region with the goal). The
route is recomputed from the UAV's cell at each switch. A border part can sit straight behind an
obstacle inside a region (the pull then pins the UAV against it), so with ``refine`` (default on)
a UAV that gains no ``0.25`` cell toward its target over ``stuck`` cells of travel follows the
finest segmentation's route (N=3, λ=1: border parts every two cells) until it holds or has passed
that coarse part, then resumes the coarse route. The border graphs' nodes are ``nodes`` =
``components`` by default (parts split into their connected pieces, so a route never crosses a
wall) or ``paper`` (Algorithm 1's parts). With ``escape`` (default on) a UAV pinned against an
obstacle follows its boundary (:class:`_Escape`). Steering uses only the segmentations'
connectivity (routes on border graphs) and the obstacle geometry of the motion check; the
geodesic field is used only by the shared trap test, identically for both planners. The revisit
test's state includes the current target, level and boundary-following side.

Defaults (cells): step 0.2, k_att 1, k_rep 0.02, rho0 0.5, goal_tol 0.5, arrive_tol 0.5, window =
(H + W) / step steps, min_gain 0.5, revisit_tol step / 50, max_steps = 6 (H + W) / step; APF-RS's
region size N and parts λ from the world's ``metadata["segmentation"]`` (else 6 and 2), or given;
nodes components; refine on, stuck 3 cells; escape on.
k_rep and rho0 are chosen so that a one-cell corridor, the narrowest passage of a grid world, is
passable for the default disc: on a corridor's centre line (disc edge 0.25 cell from each wall)
each wall pushes 0.64, less than the unit pull, and the two cancel; one wall's push exceeds the
pull only when the disc edge is closer than about 0.22 cell. revisit_tol is small because a fixed-step APF
creeping through a corridor chatters sideways while it advances a few thousandths of a cell per
step; a true equilibrium cycle repeats to far better than that (and the stall window catches
the rest).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from worldgen.continuous import DEFAULT_RADIUS_CELLS, checked_result, continuous_world, merge_rectangles, start_point
from worldgen.distance import distance_field
from worldgen.errors import ParameterError
from worldgen.planning import Budget, Outcome, PlanResult
from worldgen.progress import ProgressMonitor, ProgressParams
from worldgen.world import World

__all__ = ["APFPlanner", "APFParams"]


@dataclass(frozen=True)
class APFParams:
    """APF settings; lengths in cells. ``window``/``max_steps`` 0 = derived from the map size."""

    step: float = 0.2
    k_att: float = 1.0
    k_rep: float = 0.02
    rho0: float = 0.5
    radius: float = DEFAULT_RADIUS_CELLS
    goal_tol: float = 0.5
    arrive_tol: float = 0.5
    window: int = 0
    min_gain: float = 0.5
    revisit_tol: float = 0.0
    max_steps: int = 0
    region: int = 0
    parts: int = 0
    nodes: str = "components"
    refine: bool = True
    stuck: float = 3.0
    escape: bool = True

    def __post_init__(self) -> None:
        for k in ("step", "k_att", "rho0", "goal_tol", "arrive_tol", "stuck"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"APF {k}={v}: must be a positive number")
        for k in ("k_rep", "radius", "min_gain", "revisit_tol"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"APF {k}={v}: must be >= 0")
        for k in ("window", "max_steps", "region", "parts"):
            if getattr(self, k) < 0:
                raise ParameterError(f"APF {k}={getattr(self, k)}: must be >= 0 (0 = automatic)")
        if self.nodes not in ("paper", "components"):
            raise ParameterError(f"APF nodes={self.nodes!r}: expected paper or components")


class _RSTargets:
    """Attractive targets from region segmentation: next border part on the route, then the goal.

    Two levels: the world's segmentation (coarse) and, when ``refine`` is on and the UAV makes no
    headway toward a coarse target for ``stuck_steps`` steps, the finest segmentation (N=3,
    λ=1) until the UAV holds or has passed that coarse part (the coarse route from its cell no
    longer starts there). Both levels are routes on border graphs: connectivity only.
    """

    FINE = (3, 1)

    def __init__(self, world: World, params: APFParams) -> None:
        from worldgen.segmentation import SegmentationParams, segment

        self.world = world
        self.goal = world.goal
        sp = SegmentationParams.from_metadata(world.metadata, params.region or None, params.parts or None,
                                              params.nodes)
        self.region, self.parts, self.nodes = sp.region, sp.parts, sp.nodes
        self._segment, self._params = segment, SegmentationParams
        self.segs = [segment(world.occ, sp, world.goal)]
        self.refine = bool(params.refine) and (sp.region, sp.parts) != self.FINE
        self.level = 0
        self.node: int = -1          # -1: the goal itself
        self.coarse_node = -1
        self._points: dict[tuple[int, int], tuple[float, float]] = {}
        self.switches = 0
        self.refinements = 0
        self._best = math.inf
        self._since = 0

    @property
    def key(self) -> int:
        """The non-positional part of the steering state (for the revisit test)."""
        return self.level * (1 << 32) + self.node + 1

    def _seg(self, level: int):  # type: ignore[no-untyped-def]
        if level >= len(self.segs):
            self.segs.append(self._segment(self.world.occ, self._params(*self.FINE, self.nodes), self.goal))
        return self.segs[level]

    def point(self, level: int, node: int) -> tuple[float, float]:
        """Target point (cells) of a border-graph node (a part, or a piece of one): its free cell
        nearest the node's centroid."""
        pt = self._points.get((level, node))
        if pt is None:
            cells = self._seg(level).node_cells(node)
            cells = cells[~self.world.occ[cells[:, 0], cells[:, 1]]]
            cen = cells.mean(axis=0)
            r, c = cells[int(np.argmin(((cells - cen) ** 2).sum(axis=1)))]
            pt = (c + 0.5, r + 0.5)
            self._points[(level, node)] = pt
        return pt

    def _holds(self, level: int, node: int, cell: tuple[int, int]) -> bool:
        cells = self._seg(level).node_cells(node)
        return bool(((cells[:, 0] == cell[0]) & (cells[:, 1] == cell[1])).any())

    def _first(self, level: int, cell: tuple[int, int]) -> int | None:
        """First node of the level's route from ``cell`` not holding it (-1: the goal; None: no route)."""
        route = self._seg(level).route(cell, self.goal)
        if route is None:
            return None
        route = [n for n in route if not self._holds(level, n, cell)]
        return route[0] if route else -1

    def replan(self, cell: tuple[int, int]) -> bool:
        """Pick the next target from the UAV's cell; False when no route exists."""
        nxt = self._first(self.level, cell)
        if nxt is None:
            return False
        self.node = nxt
        self.switches += 1
        self._best, self._since = math.inf, 0
        return True

    def target(self, goal_pt: tuple[float, float]) -> tuple[float, float]:
        return goal_pt if self.node < 0 else self.point(self.level, self.node)

    def step(self, cell: tuple[int, int], p: tuple[float, float], tol: float, stuck_steps: int) -> None:
        """Update the target after a move: switch on arrival, refine when stuck, resume when past."""
        if self.node < 0:
            return
        tx, ty = self.point(self.level, self.node)
        d = math.hypot(p[0] - tx, p[1] - ty)
        if self._holds(self.level, self.node, cell) or d <= tol:
            if self.level == 1:
                first = self._first(0, cell)
                if first is None or first != self.coarse_node or self._holds(0, self.coarse_node, cell):
                    self.level = 0
            self.replan(cell)
            return
        if d < self._best - 0.25:
            self._best, self._since = d, 0
        else:
            self._since += 1
        if self.level == 0 and self.refine and self._since >= stuck_steps:
            self.level = 1
            self.coarse_node = self.node
            self.refinements += 1
            if not self.replan(cell):
                self.level = 0
                self.replan(cell)


def _key(targets: "_RSTargets | None", esc: "_Escape | None") -> int:
    """The revisit test's non-positional state: target, level and boundary-following side."""
    if targets is None:
        return 0
    return targets.key * 4 + (esc.side + 1 if esc is not None else 0)


class _Escape:
    """Boundary following for APF-RS when the pull pins the UAV against an obstacle.

    Pinned = chattering: back within half a step of the position two steps before, with the
    target not in straight-line sight (the disc's swept segment to it collides). The UAV then
    moves along the obstacle, perpendicular to the repulsion, on the side whose tangent points
    more toward the target (ties: left), until the target is in sight from a point at least a step
    closer to it than where following began (Bug2's leaving rule); after ``limit`` steps
    without sight, or at once when a step along the boundary is blocked, it turns to the other side
    (for twice as long), then gives up (plain APF again, the trap test judges). Geometry only (the same disc test as the motion check): no path, no field.
    """

    def __init__(self, cfg: APFParams, span: int) -> None:
        self.step = cfg.step
        self.limit = int(math.ceil(span / cfg.step))
        self.side = 0                 # 0: not following; +1 left, -1 right
        self.flipped = False
        self.count = 0
        self.escapes = 0
        self.target: tuple[float, float] | None = None
        self.hit = math.inf           # distance to the target where following began
        self.heading: tuple[float, float] | None = None

    def steer(self, pts: list[tuple[float, float]], p: tuple[float, float], t: tuple[float, float],
              f: tuple[float, float], k_att: float, free) -> tuple[float, float]:  # type: ignore[no-untyped-def]
        """The force to move along: ``f`` unchanged, or the boundary tangent while following."""
        if self.target is not None and self.target != t:
            self._stop()
        dx, dy = t[0] - p[0], t[1] - p[1]
        d = math.hypot(dx, dy)
        if d < 1e-12:
            return f
        ax, ay = k_att * dx / d, k_att * dy / d          # the pull; f - pull is the repulsion
        rx, ry = f[0] - ax, f[1] - ay
        if self.side == 0:
            if len(pts) < 3 or math.hypot(p[0] - pts[-3][0], p[1] - pts[-3][1]) >= self.step / 2 or free(p, t):
                return f
            left = -ry * dx + rx * dy >= 0                 # tangent (-ry, rx) points toward the target
            self.side, self.flipped, self.count, self.target = (1 if left else -1), False, 0, t
            self.hit = d
            self.escapes += 1
        elif d < self.hit - self.step and free(p, t):
            self._stop()
            return f
        self.count += 1
        if self.count > self.limit * (2 if self.flipped else 1):
            if self.flipped:
                self._stop()
                return f
            self._flip()
        rn = math.hypot(rx, ry)
        if rn < 1e-12:
            return f
        # Along the boundary, drifting slightly off it (a disc touching the obstacle cannot slide
        # along it under the exact swept test). Where the repulsion swings between two walls (a
        # corridor) the tangent keeps the heading of the previous following step.
        ux, uy = -ry / rn * self.side, rx / rn * self.side
        if self.heading is not None and ux * self.heading[0] + uy * self.heading[1] < 0:
            ux, uy = -ux, -uy
        self.heading = (ux, uy)
        return (ux + 0.2 * rx / rn, uy + 0.2 * ry / rn)

    def blocked(self) -> None:
        """The last move found no free step: turn to the other side (once), else stop following."""
        if self.side == 0:
            return
        if self.flipped:
            self._stop()
        else:
            self._flip()

    def _flip(self) -> None:
        self.side, self.flipped, self.count = -self.side, True, 0
        if self.heading is not None:
            self.heading = (-self.heading[0], -self.heading[1])

    def _stop(self) -> None:
        self.side, self.flipped, self.count, self.target, self.heading = 0, False, 0, None, None


@dataclass
class APFPlanner:
    """APF (``rs=False``) or APF-RS (``rs=True``) as a :class:`worldgen.planning.Planner`."""

    rs: bool = False
    config: APFParams = APFParams()
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return "apf-rs" if self.rs else "apf"

    def plan(self, world: World, budget: Budget, seed: int) -> PlanResult:
        t0 = time.perf_counter()
        cfg = self.config
        cw = continuous_world(world, cfg.radius)
        cw.check_start_goal()
        field_ = distance_field(world.occ, world.goal)
        setup_s = time.perf_counter() - t0
        if not np.isfinite(field_[world.start]):
            return checked_result(cw, self.name, start_point(world), time.perf_counter() - t0,
                                  {"reason": "goal unreachable from start", "steps": 0}, self.params,
                                  outcome=Outcome.FAILED)
        h, w = world.shape
        max_steps = cfg.max_steps or int(math.ceil(6 * (h + w) / cfg.step))
        if budget.steps is not None:
            max_steps = min(max_steps, int(budget.steps))
        window = cfg.window or int(math.ceil((h + w) / cfg.step))
        tol_cells = cfg.revisit_tol or cfg.step / 50
        s = world.cell_size
        mon = ProgressMonitor(field_, s, ProgressParams(window=window, min_gain=cfg.min_gain,
                                                        revisit_tol=tol_cells * s, min_gap=4), step_cap=max_steps)
        targets = _RSTargets(world, cfg) if self.rs else None
        stuck_steps = int(math.ceil(cfg.stuck / cfg.step))
        rects = merge_rectangles(world.occ).astype(float)
        gr, gc = world.goal
        goal_pt = (gc + 0.5, gr + 0.5)
        x, y = world.start[1] + 0.5, world.start[0] + 0.5
        if targets is not None and not targets.replan(world.start):
            return checked_result(cw, self.name, start_point(world), time.perf_counter() - t0,
                                  {"reason": "no border-part route to the goal", "steps": 0}, self.params,
                                  outcome=Outcome.FAILED)
        pts = [(x, y)]
        esc = _Escape(cfg, h + w) if targets is not None and cfg.escape else None
        verdict = mon.update(x * s, y * s, _key(targets, esc))
        blocked = 0
        outcome = Outcome.TRAPPED
        reason = ""
        while verdict is None:
            if budget.time_s is not None and time.perf_counter() - t0 > budget.time_s:
                reason = "time budget exhausted"
                outcome = Outcome.FAILED
                break
            if math.hypot(x - goal_pt[0], y - goal_pt[1]) <= cfg.goal_tol and \
                    cw.segment_free(x * s, y * s, goal_pt[0] * s, goal_pt[1] * s):
                pts.append(goal_pt)
                outcome = Outcome.REACHED
                break
            cell = (int(math.floor(y)), int(math.floor(x)))
            if targets is not None:
                targets.step(cell, (x, y), cfg.arrive_tol, stuck_steps)
            tx, ty = targets.target(goal_pt) if targets else goal_pt
            fx, fy = self._force(rects, (h, w), x, y, tx, ty)
            if esc is not None:
                fx, fy = esc.steer(pts, (x, y), (tx, ty), (fx, fy), self.config.k_att,
                                   lambda a, b: cw.segment_free(a[0] * s, a[1] * s, b[0] * s, b[1] * s))
            norm = math.hypot(fx, fy)
            nx, ny = x, y
            if norm > 1e-12:
                ln = cfg.step
                for _ in range(4):
                    cx, cy = x + fx / norm * ln, y + fy / norm * ln
                    if cw.segment_free(x * s, y * s, cx * s, cy * s):
                        nx, ny = cx, cy
                        break
                    ln /= 2
                else:
                    blocked += 1
                    if esc is not None:
                        esc.blocked()
            x, y = nx, ny
            pts.append((x, y))
            verdict = mon.update(x * s, y * s, _key(targets, esc))
        traj = np.asarray(pts, dtype=float) * s
        stats: dict[str, Any] = {"steps": len(pts) - 1, "blocked_steps": blocked, "max_steps": max_steps,
                                 "window": window, "setup_time_s": setup_s}
        if targets is not None:
            stats.update(target_switches=targets.switches, refinements=targets.refinements,
                         region=targets.region, parts=targets.parts, nodes=targets.nodes,
                         escapes=esc.escapes if esc is not None else 0)
        if outcome is Outcome.TRAPPED and verdict is not None:
            stats["trap"] = verdict.reason
            stats["reason"] = verdict.detail
        elif reason:
            stats["reason"] = reason
        return checked_result(cw, self.name, traj, time.perf_counter() - t0, stats, self.params, outcome=outcome)

    def _force(self, rects: np.ndarray, hw: tuple[int, int], x: float, y: float,
               tx: float, ty: float) -> tuple[float, float]:
        """Total APF force at (x, y) in cell units toward target (tx, ty).

        Repulsion is summed over the obstacle rectangles and the four sides of the map frame
        (each one obstacle), from the nearest point of each.
        """
        cfg = self.config
        dx, dy = tx - x, ty - y
        d = math.hypot(dx, dy)
        fx, fy = (cfg.k_att * dx / d, cfg.k_att * dy / d) if d > 1e-12 else (0.0, 0.0)
        if cfg.k_rep <= 0:
            return fx, fy
        h, w = hw
        qx = np.concatenate([np.clip(x, rects[:, 1], rects[:, 3]), [0.0, w, x, x]])
        qy = np.concatenate([np.clip(y, rects[:, 0], rects[:, 2]), [y, y, 0.0, h]])
        vx, vy = x - qx, y - qy
        dist = np.hypot(vx, vy)
        rho = np.maximum(dist - cfg.radius, 1e-3)
        near = (rho < cfg.rho0) & (dist > 1e-12)
        if near.any():
            rn, dn = rho[near], dist[near]
            mag = cfg.k_rep * (1.0 / rn - 1.0 / cfg.rho0) / (rn * rn) / dn
            fx += float((mag * vx[near]).sum())
            fy += float((mag * vy[near]).sum())
        return fx, fy
