"""World generators: the paper's trap worlds (``fig13``, ``env1`` … ``env4``) and the ``trap:`` family.

Every generator is deterministic for its seed and guarantees that the goal is reachable from the
start (checked with :func:`worldgen.grid.is_reachable`; seeded layouts are repaired
deterministically, see :func:`trap_world`). All worlds here use a cell size of 1 m and a flight
altitude of 20 m, and record the paper's region segmentation (6×6 regions, λ = 2) in
``metadata["segmentation"]``.

The fixed layouts (docs/worlds.md shows them as text):

* ``fig13`` (20×20, paper §IV-B, Fig. 13): the three 3×15 bars form one U-shaped obstacle, two
  vertical arms and a base, whose open side faces the start. The start is above the mouth and the
  goal below the base, so a greedy pull toward the goal ends at the bottom of the pocket.
* ``env1`` (26×26): a 10-wide, 12-deep U opening west toward the start, a long wall from the top
  edge sealing the northern detour, and a long wall from the bottom edge that forces the
  southern detour back north before the goal.
* ``env2`` (26×26): a cup (two long walls with inward lips) whose concave side faces the start
  in the top-left corner, and a long wall above the goal that turns the eastern channel into a
  second pocket; the only short way round is down the west side.
* ``env3`` / ``env4``: env1 / env2 plus 30 randomly scattered small obstacles (1×1 to 2×2 cells)
  drawn with the fixed seeds 3 and 4, each kept one cell clear of every other obstacle so that
  no corridor is sealed.

Why 26×26 for env1–env4: the paper's Fig. 14 grids are about 20×20 to 30×30; 26 = 5·5 + 1 is the
size at which 6×6 regions laid with stride 5 tile the map exactly (5×5 regions), and it keeps
the DQN experiments (100 agents per world) fast.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .errors import ParameterError, WorldError
from .grid import is_reachable
from .params import parse_float, parse_int, reject_unknown
from .registry import Resolved, register_family, register_world
from .world import Cell, World

#: Cell size (m) and flight altitude (m) of every generated world.
CELL_SIZE_M = 1.0
ALTITUDE_M = 20.0
#: The paper's segmentation setting (§IV-B): region side N = 6, each border split in λ = 2 parts.
SEGMENTATION = {"region": 6, "parts": 2}

Rect = tuple[int, int, int, int]  # (row0, col0, rows, cols)


def _grid(size: tuple[int, int], rects: list[Rect]) -> np.ndarray:
    occ = np.zeros(size, dtype=bool)
    for r0, c0, h, w in rects:
        occ[r0:r0 + h, c0:c0 + w] = True
    return occ


def _checked(world: World) -> World:
    if not is_reachable(world):
        raise WorldError(f"world {world.name!r}: the goal {world.goal} is not reachable from the start {world.start}")
    return world


def _rects_meta(rects: list[Rect]) -> list[list[int]]:
    return [[int(v) for v in r] for r in rects]


# --------------------------------------------------------------------------------------------
# Fixed layouts
# --------------------------------------------------------------------------------------------

#: fig13's three 3×15 bars (row0, col0, rows, cols): left arm, right arm, base.
FIG13_BARS: tuple[Rect, ...] = ((3, 2, 15, 3), (3, 14, 15, 3), (15, 2, 3, 15))
FIG13_START: Cell = (1, 9)
FIG13_GOAL: Cell = (18, 9)


def fig13() -> World:
    """The paper's Fig. 13 world: 20×20, three 3×15 bars forming a U that opens toward the start.

    Arms at columns 2–4 and 14–16 (rows 3–17), base at rows 15–17 (columns 2–16); pocket rows
    3–14, columns 5–13. Start (1, 9) above the mouth, goal (18, 9) just below the base; the way
    round is 3 cells wide above and to the right, 2 cells to the left and below.
    """
    rects = list(FIG13_BARS)
    meta = {"generator": "fig13", "layout": {"bars": _rects_meta(rects)}, "segmentation": dict(SEGMENTATION),
            "source": "paper §IV-B, Fig. 13 (three 3x15 obstacles in a 20x20 world)"}
    return _checked(World(_grid((20, 20), rects), FIG13_START, FIG13_GOAL, cell_size=CELL_SIZE_M,
                          altitude=ALTITUDE_M, name="fig13", seed=None, metadata=meta))


ENV_SIZE = (26, 26)
#: env1: U opening west (top arm, bottom arm, back wall), wall from the top edge, wall from the bottom edge.
ENV1_RECTS: tuple[Rect, ...] = ((5, 7, 2, 12), (19, 7, 2, 12), (5, 17, 16, 2), (0, 12, 5, 1), (15, 22, 11, 1))
ENV1_START: Cell = (12, 2)
ENV1_GOAL: Cell = (13, 23)
#: env2: cup facing north-west (east wall, south wall, north lip, west lip), wall above the goal.
ENV2_RECTS: tuple[Rect, ...] = ((3, 15, 14, 2), (15, 3, 2, 14), (3, 11, 2, 5), (11, 3, 5, 2), (20, 8, 2, 18))
ENV2_START: Cell = (1, 1)
ENV2_GOAL: Cell = (23, 23)
#: Bottom of each base layout's pocket, where a greedy pull from the start ends ("the lure").
ENV1_LURE: Cell = (13, 16)
ENV2_LURE: Cell = (14, 14)
#: env3/env4: the base layout, its seed, and the number of small obstacles scattered on it.
ENV_CLUTTER = {"env3": ("env1", 3), "env4": ("env2", 4)}
ENV_CLUTTER_COUNT = 30
#: Small obstacles stay this far (cells) from the start→lure segment, so they do not stop the
#: pull toward the trap before it reaches the large obstacle (the trap stays the large obstacle).
ENV_LANE_HALF_WIDTH = 1.5


def _env(name: str, rects: tuple[Rect, ...], start: Cell, goal: Cell) -> World:
    meta = {"generator": name, "layout": {"rects": _rects_meta(list(rects))}, "segmentation": dict(SEGMENTATION),
            "source": "trapbench layout after the paper's Fig. 14 (large obstacles only)"}
    return _checked(World(_grid(ENV_SIZE, list(rects)), start, goal, cell_size=CELL_SIZE_M, altitude=ALTITUDE_M,
                          name=name, seed=None, metadata=meta))


def env1() -> World:
    """Paper Fig. 14a reading: a large U facing the start plus two long walls (26×26)."""
    return _env("env1", ENV1_RECTS, ENV1_START, ENV1_GOAL)


def env2() -> World:
    """Paper Fig. 14b reading: a cup facing the start and a long wall making a second pocket (26×26)."""
    return _env("env2", ENV2_RECTS, ENV2_START, ENV2_GOAL)


def segment_band(shape: tuple[int, int], a: Cell, b: Cell, half_width: float) -> np.ndarray:
    """Cells whose centres lie within ``half_width`` cells of the segment from ``a`` to ``b``."""
    rr, cc = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    pa = np.array(a, float)
    ab = np.array(b, float) - pa
    denom = float(ab @ ab) or 1.0
    t = np.clip(((rr - pa[0]) * ab[0] + (cc - pa[1]) * ab[1]) / denom, 0.0, 1.0)
    return np.hypot(rr - (pa[0] + t * ab[0]), cc - (pa[1] + t * ab[1])) <= half_width


def scatter_small_obstacles(occ: np.ndarray, start: Cell, goal: Cell, count: int, seed: int,
                            max_side: int = 2, clearance: int = 1, keep_out: int = 2,
                            forbid: np.ndarray | None = None) -> tuple[np.ndarray, list[Rect]]:
    """Add ``count`` small rectangles (1×1 … max_side×max_side) at random free places.

    Each keeps ``clearance`` free cells to every other obstacle (so no corridor of width ≥ 3 is
    sealed), stays ``keep_out`` cells (Chebyshev) from the start and goal and off the ``forbid``
    mask. Candidates are drawn from ``numpy.random.default_rng(seed)`` until ``count`` fit or
    50·count draws are used.
    """
    rng = np.random.default_rng(seed)
    h, w = occ.shape
    out = occ.copy()
    forbid = np.zeros_like(occ) if forbid is None else forbid.copy()
    for cell in (start, goal):
        forbid[max(0, cell[0] - keep_out):cell[0] + keep_out + 1, max(0, cell[1] - keep_out):cell[1] + keep_out + 1] = True
    placed: list[Rect] = []
    for _ in range(50 * count):
        if len(placed) == count:
            break
        rh, rw = (int(v) for v in rng.integers(1, max_side + 1, size=2))
        r0 = int(rng.integers(0, h - rh + 1))
        c0 = int(rng.integers(0, w - rw + 1))
        lo_r, lo_c = max(0, r0 - clearance), max(0, c0 - clearance)
        if out[lo_r:r0 + rh + clearance, lo_c:c0 + rw + clearance].any() or forbid[r0:r0 + rh, c0:c0 + rw].any():
            continue
        out[r0:r0 + rh, c0:c0 + rw] = True
        placed.append((r0, c0, rh, rw))
    return out, placed


def _cluttered_env(name: str) -> World:
    base_name, seed = ENV_CLUTTER[name]
    base = env1() if base_name == "env1" else env2()
    lure = ENV1_LURE if base_name == "env1" else ENV2_LURE
    lane = segment_band(base.shape, base.start, lure, ENV_LANE_HALF_WIDTH)
    # Resample deterministically (seed, seed + 1000, ...) in the unlikely case the scatter cuts the goal off.
    for attempt in range(100):
        s = seed + 1000 * attempt
        occ, placed = scatter_small_obstacles(base.occ, base.start, base.goal, ENV_CLUTTER_COUNT, s, forbid=lane)
        meta = {"generator": name, "layout": {"base": base_name, "rects": base.metadata["layout"]["rects"],
                                              "small_obstacles": _rects_meta(placed), "small_seed": s},
                "segmentation": dict(SEGMENTATION),
                "source": f"trapbench layout after the paper's Fig. 14: {base_name} plus random small obstacles"}
        world = World(occ, base.start, base.goal, cell_size=CELL_SIZE_M, altitude=ALTITUDE_M, name=name, seed=s,
                      metadata=meta)
        if is_reachable(world):
            return world
    raise WorldError(f"world {name!r}: no reachable scatter of small obstacles found")


def env3() -> World:
    """env1 plus 30 random small obstacles (seed 3)."""
    return _cluttered_env("env3")


def env4() -> World:
    """env2 plus 30 random small obstacles (seed 4)."""
    return _cluttered_env("env4")


# --------------------------------------------------------------------------------------------
# The parametric trap family
# --------------------------------------------------------------------------------------------

MAX_SIZE = 2048


@dataclass(frozen=True)
class TrapParams:
    """Parameters of :func:`trap_world` after defaults are filled in (all recorded in metadata)."""

    size: int
    traps: int
    depth: int
    opening: int
    thickness: int
    walls: int
    clutter: float
    seed: int
    start_inside: int = 0

    #: key order of the canonical name
    KEYS = ("size", "traps", "depth", "opening", "thickness", "walls", "clutter", "start_inside", "seed")

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.KEYS}


def default_depth(size: int) -> int:
    """Default inner depth of a U-trap for a map of side ``size``."""
    return max(3, size // 5)


def default_opening(size: int) -> int:
    """Default inner opening width of a U-trap for a map of side ``size``."""
    return max(3, size // 7)


DEFAULT_WALLS = 2
DEFAULT_THICKNESS = 1


def _validate(size: int, traps: int, depth: int | None, opening: int | None, thickness: int, walls: int,
              clutter: float, seed: int, start_inside: int = 0) -> TrapParams:
    def _int(key: str, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise ParameterError(f"trap: parameter {key}={v!r}: expected an integer")
        return int(v)

    size = _int("size", size)
    if not 8 <= size <= MAX_SIZE:
        raise ParameterError(f"trap: parameter size={size}: must be between 8 and {MAX_SIZE}")
    traps, thickness, walls, seed = _int("traps", traps), _int("thickness", thickness), _int("walls", walls), _int("seed", seed)
    depth = default_depth(size) if depth is None else _int("depth", depth)
    opening = default_opening(size) if opening is None else _int("opening", opening)
    if traps < 0 or traps > 256:
        raise ParameterError(f"trap: parameter traps={traps}: must be between 0 and 256")
    if walls < 0 or walls > 256:
        raise ParameterError(f"trap: parameter walls={walls}: must be between 0 and 256")
    if seed < 0:
        raise ParameterError(f"trap: parameter seed={seed}: must be at least 0")
    if thickness < 1:
        raise ParameterError(f"trap: parameter thickness={thickness}: must be at least 1")
    if depth < 1:
        raise ParameterError(f"trap: parameter depth={depth}: must be at least 1")
    if opening < 1:
        raise ParameterError(f"trap: parameter opening={opening}: must be at least 1")
    if not isinstance(clutter, (int, float, np.floating)) or isinstance(clutter, bool) or not np.isfinite(clutter):
        raise ParameterError(f"trap: parameter clutter={clutter!r}: expected a finite number")
    clutter = float(clutter)
    if not 0.0 <= clutter <= 0.5:
        raise ParameterError(f"trap: parameter clutter={clutter}: must be between 0 and 0.5")
    start_inside = _int("start_inside", start_inside)
    if start_inside not in (0, 1):
        raise ParameterError(f"trap: parameter start_inside={start_inside}: must be 0 or 1")
    if start_inside and traps == 0:
        raise ParameterError("trap: parameter start_inside=1 needs a trap to start in (traps=0)")
    room = size - 4  # a trap keeps at least 2 cells to the map edge on each side
    if depth + thickness > room:
        raise ParameterError(f"trap: depth={depth} with thickness={thickness} is deeper than a size={size} map allows "
                             f"(depth + thickness must be at most {room})")
    if opening + 2 * thickness > room:
        raise ParameterError(f"trap: opening={opening} with thickness={thickness} is wider than a size={size} map allows "
                             f"(opening + 2*thickness must be at most {room})")
    return TrapParams(size, traps, depth, opening, thickness, walls, clutter, seed, start_inside)


def canonical_trap_name(p: TrapParams) -> str:
    """``trap:size=..,traps=..,[non-default keys..],seed=..``: equal parameters give equal names."""
    defaults = {"depth": default_depth(p.size), "opening": default_opening(p.size), "thickness": DEFAULT_THICKNESS,
                "walls": DEFAULT_WALLS, "clutter": 0.0, "start_inside": 0}
    parts = []
    for k in TrapParams.KEYS:
        v = getattr(p, k)
        if k in defaults and v == defaults[k]:
            continue
        parts.append(f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}")
    return "trap:" + ",".join(parts)


def _u_template(depth: int, opening: int, t: int) -> np.ndarray:
    """The walls of a U opening north, shape (depth + t, opening + 2t); the pocket is depth × opening."""
    walls = np.ones((depth + t, opening + 2 * t), dtype=bool)
    walls[:depth, t:t + opening] = False
    return walls


# Mouth direction of each rot90 turn (counter-clockwise) of the north-opening template.
_DIRS = ("north", "west", "south", "east")


def _rot_point(r: int, c: int, shape: tuple[int, int], k: int) -> tuple[int, int]:
    """Where cell (r, c) of an array of ``shape`` goes under ``np.rot90(a, k)``."""
    h, w = shape
    for _ in range(k % 4):
        r, c = w - 1 - c, r
        h, w = w, h
    return r, c


def _paint(dst: np.ndarray, mask: np.ndarray, r0: int, c0: int) -> None:
    """OR ``mask`` into ``dst`` with its top-left corner at (r0, c0), clipped to ``dst``."""
    h, w = mask.shape
    ra, ca = max(r0, 0), max(c0, 0)
    rb, cb = min(r0 + h, dst.shape[0]), min(c0 + w, dst.shape[1])
    if ra < rb and ca < cb:
        dst[ra:rb, ca:cb] |= mask[ra - r0:rb - r0, ca - c0:cb - c0]


def _carve(occ: np.ndarray, cost: np.ndarray, start: Cell, goal: Cell) -> np.ndarray:
    """Cells of the cheapest 4-connected start→goal route where entering a cell costs ``cost``."""
    h, w = occ.shape
    idx = np.arange(h * w).reshape(h, w)
    src = np.concatenate([idx[:, :-1].ravel(), idx[:, 1:].ravel(), idx[:-1, :].ravel(), idx[1:, :].ravel()])
    dst = np.concatenate([idx[:, 1:].ravel(), idx[:, :-1].ravel(), idx[1:, :].ravel(), idx[:-1, :].ravel()])
    g = csr_matrix((cost.ravel()[dst], (src, dst)), shape=(h * w, h * w))
    s, t = start[0] * w + start[1], goal[0] * w + goal[1]
    _, pred = dijkstra(g, directed=True, indices=s, return_predecessors=True)
    route = []
    v = t
    while v != s:
        if v < 0:
            raise WorldError("trap: internal error: no carving route between start and goal")
        route.append(v)
        v = pred[v]
    route.append(s)
    r = np.array(route)
    return np.stack([r // w, r % w], axis=1)


def trap_world(size: int = 40, traps: int = 3, depth: int | None = None, opening: int | None = None,
               walls: int = DEFAULT_WALLS, clutter: float = 0.0, seed: int = 0, thickness: int = DEFAULT_THICKNESS,
               cell_size: float = CELL_SIZE_M, altitude: float = ALTITUDE_M, start_inside: int = 0) -> World:
    """A seeded trap-prone world: U-traps facing the start along the start→goal line, long walls, clutter.

    Layout, all drawn from ``numpy.random.default_rng(seed)`` in a fixed order:

    1. start in the top-left eighth of the map, goal in the bottom-right eighth (before step 6);
    2. ``traps`` U-shaped obstacles (inner ``depth`` × ``opening``, wall ``thickness``), their mouths
       centred on the start→goal line at equal spacing (jittered along and across it by a
       quarter opening, more on each redraw), each opening toward the start (north or west, whichever axis points at it
       more; ties drawn). A trap overlapping an earlier one (with a 1-cell gap) or covering the
       start or goal is redrawn (up to 50 times, then placed anywhere free, then skipped);
    3. ``walls`` long straight walls (length 30–60 % of the side, horizontal or vertical, half of
       them attached to an edge) kept off the traps and their approaches (the area in front of
       each mouth and a lane from the start to it) for 50 draws, then placed anywhere;
    4. clutter: each remaining free cell becomes an obstacle with probability ``clutter``;
    5. repair: when the goal is cut off, the cheapest 4-connected start→goal route is carved, where
       crossing a clutter cell costs 10⁴, a wall 10⁸ and a trap 10¹², so clutter goes first and a
       trap is opened only when nothing else works (the number of carved cells is recorded);
    6. the whole map is turned by one of the 8 symmetries of the square (drawn), so the family is
       not always top-left to bottom-right.

    ``start_inside = 1`` moves the start, after step 4 and before the repair, to the bottom of the
    first placed U-trap: the pocket cell farthest from the mouth, in the middle of the opening, so
    the mouth lies straight ahead of it and the goal (which the trap's base faces) behind the base;
    every planner must first leave the pocket, moving away from the goal. The pocket is cleared of
    walls and clutter. No random number is drawn for it, so a world with ``start_inside = 0`` (the
    default) is exactly the world the family made before the parameter existed. The original
    start's cell stays free; the trap's walls may touch the new start (its 8 neighbours are not
    kept free), and a ParameterError is raised when no trap could be placed.

    The start and goal cells and their 8 neighbours are never obstacles (but see ``start_inside``). Raises
    :class:`ParameterError` for out-of-range values (size in [8, 2048], clutter in [0, 0.5], a trap
    that does not fit the map, ...).
    """
    p = _validate(size, traps, depth, opening, thickness, walls, clutter, seed, start_inside)
    rng = np.random.default_rng([p.seed, 0x7A11])
    n = p.size
    band = max(1, n // 8)
    start = (int(rng.integers(1, 1 + band)), int(rng.integers(1, 1 + band)))
    goal = (int(rng.integers(n - 1 - band, n - 1)), int(rng.integers(n - 1 - band, n - 1)))
    keep = np.zeros((n, n), dtype=bool)
    for cell in (start, goal):
        keep[max(0, cell[0] - 1):cell[0] + 2, max(0, cell[1] - 1):cell[1] + 2] = True

    trap_mask = np.zeros((n, n), dtype=bool)
    trap_boxes = np.zeros((n, n), dtype=bool)  # bounding boxes of the placed traps, dilated by 1
    trap_meta: list[dict[str, Any]] = []
    pockets: list[tuple[Cell, np.ndarray]] = []  # per placed trap: its bottom cell and its pocket mask
    tmpl_walls = _u_template(p.depth, p.opening, p.thickness)
    # The approach to each trap (the area in front of its mouth, as deep as the trap, and a lane as
    # wide as the opening from the start to the mouth) is kept free of long walls, so a wall does
    # not shield the trap from the pull toward the goal.
    tmpl_front = np.zeros((2 * p.depth + p.thickness, tmpl_walls.shape[1]), dtype=bool)
    tmpl_front[:p.depth] = True
    approach = np.zeros((n, n), dtype=bool)
    sg = np.array(goal, float) - np.array(start, float)
    perp = np.array([-sg[1], sg[0]]) / max(np.hypot(*sg), 1e-9)
    along = sg / max(np.hypot(*sg), 1e-9)
    for k in range(p.traps):
        placed = False
        for attempt in range(100):
            t = (k + 1) / (p.traps + 1)
            jitter = p.opening / 4 * (1 + attempt / 25)
            mouth = np.array(start, float) + t * sg + rng.uniform(-jitter, jitter) * perp + \
                rng.uniform(-jitter, jitter) * along
            if attempt >= 50:  # no room near the line: anywhere in the map
                mouth = rng.uniform(2, n - 2, size=2)
            to_start = np.array(start, float) - mouth
            if abs(abs(to_start[0]) - abs(to_start[1])) < 1:
                vertical = bool(rng.integers(0, 2))
            else:
                vertical = bool(abs(to_start[0]) > abs(to_start[1]))
            # quarter turns of the north-opening template: 0 north, 1 west, 2 south, 3 east
            if vertical:
                turn = 0 if to_start[0] < 0 else 2
            else:
                turn = 1 if to_start[1] < 0 else 3
            wmask = np.rot90(tmpl_walls, turn)
            mr, mc = _rot_point(0, p.thickness + p.opening // 2, tmpl_walls.shape, turn)
            r0 = int(round(mouth[0])) - mr
            c0 = int(round(mouth[1])) - mc
            hh, ww = wmask.shape
            if r0 < 1 or c0 < 1 or r0 + hh > n - 1 or c0 + ww > n - 1:
                continue
            box = (slice(r0, r0 + hh), slice(c0, c0 + ww))
            if trap_boxes[box].any() or keep[box].any():
                continue
            trap_mask[box] |= wmask
            trap_boxes[max(0, r0 - 1):r0 + hh + 1, max(0, c0 - 1):c0 + ww + 1] = True
            fmask = np.rot90(tmpl_front, turn)
            fr, fc = _rot_point(p.depth, p.thickness + p.opening // 2, tmpl_front.shape, turn)
            _paint(approach, fmask, int(round(mouth[0])) - fr, int(round(mouth[1])) - fc)
            lane = np.zeros((n, n), dtype=np.uint8)
            cv2.line(lane, (start[1], start[0]), (int(round(mouth[1])), int(round(mouth[0]))), 1,
                     max(1, p.opening), cv2.LINE_8)
            approach |= lane.astype(bool)
            trap_meta.append({"box": [r0, c0, hh, ww], "mouth": _DIRS[turn]})
            pockets.append(_pocket(p, tmpl_walls.shape, turn, r0, c0, n))
            placed = True
            break
        if not placed:
            trap_meta.append({"box": None, "mouth": None, "skipped": "no room"})

    wall_mask = np.zeros((n, n), dtype=bool)
    wall_meta: list[list[int]] = []
    for _ in range(p.walls):
        rect = None
        for attempt in range(51):
            length = int(rng.integers(max(2, int(0.3 * n)), max(3, int(0.6 * n)) + 1))
            horizontal = bool(rng.integers(0, 2))
            attach = bool(rng.integers(0, 2))
            th = p.thickness
            if horizontal:
                hh, ww = th, length
            else:
                hh, ww = length, th
            r0 = int(rng.integers(0, n - hh + 1))
            c0 = int(rng.integers(0, n - ww + 1))
            if attach:
                if horizontal:
                    c0 = 0 if rng.integers(0, 2) else n - ww
                else:
                    r0 = 0 if rng.integers(0, 2) else n - hh
            box = (slice(r0, r0 + hh), slice(c0, c0 + ww))
            if keep[box].any():
                continue
            if attempt < 50 and (trap_boxes[box].any() or approach[box].any()):
                continue
            rect = (r0, c0, hh, ww)
            break
        if rect is not None:
            wall_mask[rect[0]:rect[0] + rect[2], rect[1]:rect[1] + rect[3]] = True
            wall_meta.append(list(rect))

    occ = (trap_mask | wall_mask) & ~keep
    clutter_mask = np.zeros((n, n), dtype=bool)
    if p.clutter > 0:
        clutter_mask = (rng.random((n, n)) < p.clutter) & ~occ & ~keep
        occ |= clutter_mask

    start_meta: dict[str, Any] = {}
    if p.start_inside:
        if not pockets:
            raise ParameterError(f"trap: start_inside=1: no U-trap could be placed in {canonical_trap_name(p)}")
        bottom, pocket = pockets[0]
        start_meta = {"start_inside": {"outside_start": [int(v) for v in start], "trap": 0}}
        occ &= ~pocket
        start = bottom

    carved = 0
    probe = World(occ, start, goal, name="probe")
    if not is_reachable(probe):
        cost = np.ones((n, n))
        cost[clutter_mask] = 1e4
        cost[wall_mask & ~keep] = 1e8
        cost[trap_mask & ~keep] = 1e12
        route = _carve(occ, cost, start, goal)
        carved = int(occ[route[:, 0], route[:, 1]].sum())
        occ[route[:, 0], route[:, 1]] = False

    sym = int(rng.integers(0, 8))
    occ, start, goal = _apply_symmetry(occ, start, goal, sym)
    meta = {"generator": "trap", "params": p.as_dict(), "segmentation": dict(SEGMENTATION),
            "layout": {"traps": trap_meta, "walls": wall_meta, "clutter_cells": int(clutter_mask.sum()),
                       "carved_cells": carved, "symmetry": sym, **start_meta,
                       "note": "trap and wall boxes are (row0, col0, rows, cols) before the symmetry is applied"}}
    world = World(occ, start, goal, cell_size=cell_size, altitude=altitude, name=canonical_trap_name(p), seed=p.seed,
                  metadata=meta)
    return _checked(world)


def _pocket(p: TrapParams, shape: tuple[int, int], turn: int, r0: int, c0: int, n: int) -> tuple[Cell, np.ndarray]:
    """The bottom cell (farthest from the mouth, mid-opening) and the pocket mask of a U placed with
    its rotated template's top-left corner at (r0, c0) after ``turn`` quarter turns."""
    br, bc = _rot_point(p.depth - 1, p.thickness + p.opening // 2, shape, turn)
    inner = np.zeros(shape, dtype=bool)
    inner[:p.depth, p.thickness:p.thickness + p.opening] = True
    mask = np.zeros((n, n), dtype=bool)
    _paint(mask, np.rot90(inner, turn), r0, c0)
    return (r0 + br, c0 + bc), mask


def _apply_symmetry(occ: np.ndarray, start: Cell, goal: Cell, sym: int) -> tuple[np.ndarray, Cell, Cell]:
    """Apply symmetry ``sym`` in 0..7 of the square (k quarter turns, then a transpose if sym ≥ 4)."""
    n = occ.shape[0]
    k = sym % 4
    out = np.rot90(occ, k)
    pts = [_rot_point(*start, occ.shape, k), _rot_point(*goal, occ.shape, k)]
    if sym >= 4:
        out = out.T
        pts = [(c, r) for r, c in pts]
    assert out.shape == (n, n)
    return np.ascontiguousarray(out), pts[0], pts[1]


_TRAP_KEYS = {"size", "traps", "depth", "opening", "thickness", "walls", "clutter", "seed", "cell", "alt",
              "start_inside"}


def _trap_family(pos: list[str], kw: dict[str, str]) -> Resolved:
    if pos:
        raise ParameterError(f"trap: expected only key=value parameters, got {', '.join(pos)}")
    reject_unknown("trap", kw, _TRAP_KEYS)
    args: dict[str, Any] = {}
    for key in ("size", "traps", "depth", "opening", "thickness", "walls", "seed", "start_inside"):
        if key in kw:
            args[key] = parse_int(key, kw[key])
    if "clutter" in kw:
        args["clutter"] = parse_float("clutter", kw["clutter"])
    if "cell" in kw:
        args["cell_size"] = parse_float("cell", kw["cell"], min_value=0.0, open_min=True)
    if "alt" in kw:
        args["altitude"] = parse_float("alt", kw["alt"])
    world = trap_world(**args)
    lay = world.metadata["layout"]
    placed = sum(1 for t in lay["traps"] if t["box"] is not None)
    note = (f"{placed} of {world.metadata['params']['traps']} U-traps placed, {len(lay['walls'])} walls, "
            f"{lay['clutter_cells']} clutter cells")
    if lay["carved_cells"]:
        note += f"; {lay['carved_cells']} obstacle cells carved to keep the goal reachable"
    return Resolved(world, note)


register_world("fig13", fig13, "20x20, three 3x15 bars forming a U that opens toward the start (paper Fig. 13); "
               "segmentation 6x6, lambda=2")
register_world("env1", env1, "26x26, a large U facing the start and two long walls (paper Fig. 14a)")
register_world("env2", env2, "26x26, a cup facing the start and a long wall making a second pocket (paper Fig. 14b)")
register_world("env3", env3, "26x26, env1 plus 30 random small obstacles, seed 3 (paper Fig. 14c)")
register_world("env4", env4, "26x26, env2 plus 30 random small obstacles, seed 4 (paper Fig. 14d)")
register_family("trap", _trap_family,
                "parametric trap worlds: trap:size=40,traps=3,depth=D,opening=W,thickness=1,walls=2,clutter=0.0,"
                "start_inside=0,seed=0[,cell=METRES][,alt=METRES]; U-traps open toward the start (start_inside=1: "
                "the start at the bottom of the first one), goal always reachable")
