"""A direct, readable implementation of region segmentation and Algorithm 1 (paper §III-B).

Kept deliberately plain (Python loops, one flood fill per border as in the pseudo-code) so that
the fast implementation in :mod:`worldgen.segmentation` can be checked against it, by the tests and
by ``benchmarks/segmentation.py`` (which imports this file through ``sys.path``).
"""
from __future__ import annotations

import math
from collections import deque
from fractions import Fraction

import numpy as np

from worldgen.grid import MOVES


def ref_regions(H: int, W: int, N: int) -> list[dict]:
    """Regions of side N with stride N - 1, clipped at the map edge, in row-major order."""
    s = N - 1
    n_rows = math.ceil((H - 1) / s)
    n_cols = math.ceil((W - 1) / s)
    regions = []
    for a in range(n_rows):
        for b in range(n_cols):
            r0, c0 = a * s, b * s
            regions.append({"id": len(regions), "a": a, "b": b,
                            "rows": (r0, min(r0 + N, H)), "cols": (c0, min(c0 + N, W)),
                            "config": "A" if (a + b) % 2 == 0 else "B"})
    return regions


def ref_borders(region: dict, lam: int) -> list[list[tuple[int, int]]]:
    """The 4λ ordered borders of a region, clockwise from the top-left corner, as cell lists.

    Configuration A gives each corner to the side starting there (clockwise), B to the side ending
    there. A side's cells are split into λ parts by absolute position (so the region on the other
    side of a shared side finds the same parts), then numbered in clockwise order.
    """
    r0, r1 = region["rows"]
    c0, c1 = region["cols"]
    top = [(r0, c) for c in range(c0, c1)]
    right = [(r, c1 - 1) for r in range(r0, r1)]
    bottom = [(r1 - 1, c) for c in range(c1 - 1, c0 - 1, -1)]
    left = [(r, c0) for r in range(r1 - 1, r0 - 1, -1)]
    borders = []
    for side_index, walk in enumerate((top, right, bottom, left)):
        if region["config"] == "A":
            cells = walk[:-1]      # owns the corner where it starts
        else:
            cells = walk[1:]       # owns the corner where it ends
        by_position = sorted(cells)
        n = len(by_position)
        parts = [by_position[(p * n) // lam:((p + 1) * n) // lam] for p in range(lam)]
        if side_index >= 2:        # bottom and left run against ascending position
            parts = [list(reversed(part)) for part in reversed(parts)]
        borders.extend(parts)
    return borders


def in_region(region: dict, cell: tuple[int, int]) -> bool:
    return region["rows"][0] <= cell[0] < region["rows"][1] and region["cols"][0] <= cell[1] < region["cols"][1]


def flood(occ: np.ndarray, region: dict, seeds: list[tuple[int, int]]) -> set[tuple[int, int]]:
    """Cells reachable from the free seeds moving inside the region: 8 moves, no corner cutting."""
    reached = {c for c in seeds if not occ[c]}
    waiting = deque(reached)
    while waiting:
        r, c = waiting.popleft()
        for dr, dc in MOVES:
            nxt = (r + dr, c + dc)
            if not in_region(region, nxt) or occ[nxt] or nxt in reached:
                continue
            if dr and dc and (occ[r + dr, c] or occ[r, c + dc]):
                continue
            reached.add(nxt)
            waiting.append(nxt)
    return reached


def algorithm1(occ: np.ndarray, region: dict, borders: list[list[tuple[int, int]]]) -> np.ndarray:
    """The connectivity table C(i, ·, ·) of one region, as Algorithm 1 computes it."""
    nb = len(borders)
    C = np.zeros((nb, nb), dtype=np.uint8)
    for j in range(nb):
        beta = flood(occ, region, borders[j])
        for k in range(nb):
            if any(cell in beta for cell in borders[k]):
                C[j, k] = 1
                C[k, j] = 1
    return C


def exit_cell(region: dict, cell: tuple[int, int], goal: tuple[int, int]) -> tuple[int, int]:
    """The perimeter cell where the segment from the cell's centre to the goal's centre leaves the
    region (exact rational arithmetic; an exit point on a cell edge goes to the larger index)."""
    r0, r1 = region["rows"]
    c0, c1 = region["cols"]
    half = Fraction(1, 2)
    pr, pc = cell[0] + half, cell[1] + half
    dr, dc = goal[0] + half - pr, goal[1] + half - pc
    times = []
    if dr:
        times.append(((r1 if dr > 0 else r0) - pr) / dr)
    if dc:
        times.append(((c1 if dc > 0 else c0) - pc) / dc)
    t = min(times)
    qr, qc = pr + t * dr, pc + t * dc
    return (min(max(math.floor(qr), r0), r1 - 1), min(max(math.floor(qc), c0), c1 - 1))


def reference_segment(occ: np.ndarray, N: int, lam: int, goal: tuple[int, int] | None = None) -> dict:
    """Regions, borders, tables, node ids (by cell set), border-graph edges and the multiplier."""
    H, W = occ.shape
    regions = ref_regions(H, W, N)
    borders = [ref_borders(reg, lam) for reg in regions]
    tables = [algorithm1(occ, reg, bs) for reg, bs in zip(regions, borders)]
    # A part is identified by its side's cells and its own: a shared side is the same cells seen
    # from both regions. (Two parts of different sides can hold the same single corner cell.)
    node_key: dict = {}
    nodes = []
    for i, bs in enumerate(borders):
        row = []
        for k, cells in enumerate(bs):
            side = frozenset(c for part in bs[(k // lam) * lam:(k // lam + 1) * lam] for c in part)
            key = (side, frozenset(cells)) if cells else ("empty", i, k)
            row.append(node_key.setdefault(key, len(node_key)))
        nodes.append(row)
    edges = set()
    for i, C in enumerate(tables):
        for j in range(len(C)):
            for k in range(len(C)):
                if j != k and C[j, k]:
                    edges.add(frozenset((nodes[i][j], nodes[i][k])))
    holders: dict = {}
    for i, bs in enumerate(borders):
        for k, cells in enumerate(bs):
            for cell in cells:
                if not occ[cell]:
                    holders.setdefault(cell, set()).add(nodes[i][k])
    for held in holders.values():
        held = sorted(held)
        for x in held[1:]:
            edges.add(frozenset((held[0], x)))
    out = {"regions": regions, "borders": borders, "tables": tables, "nodes": nodes, "edges": edges,
           "num_nodes": len(node_key)}
    if goal is not None:
        out["multiplier"] = reference_multiplier(occ, regions, borders, goal)
    return out


def reference_multiplier(occ: np.ndarray, regions: list[dict], borders: list, goal: tuple[int, int],
                         nodes: str = "paper") -> np.ndarray:
    """DESIGN.md's Markov reading, cell by cell. ``paper``: 1 when the cell's component touches the
    exit part; ``components``: when it holds the exit part's free cell nearest the exit cell along
    the part (either one on a tie)."""
    H, W = occ.shape
    m = np.zeros((H, W), dtype=np.uint8)
    for reg, bs in zip(regions, borders):
        owner = {cell: (k, q) for k, cells in enumerate(bs) for q, cell in enumerate(cells)}
        goal_side = flood(occ, reg, [goal]) if in_region(reg, goal) else None
        for r in range(*reg["rows"]):
            for c in range(*reg["cols"]):
                if occ[r, c]:
                    continue
                if goal_side is not None:
                    v = (r, c) in goal_side
                else:
                    k, q = owner[exit_cell(reg, (r, c), goal)]
                    reached = flood(occ, reg, [(r, c)])
                    if nodes == "paper":
                        v = any(cell in reached for cell in bs[k])
                    else:
                        free = [(abs(x - q), cell) for x, cell in enumerate(bs[k]) if not occ[cell]]
                        v = bool(free) and any(cell in reached for d, cell in free if d == min(free)[0])
                m[r, c] = max(m[r, c], int(v))
    return m


def reference_route_exists(ref: dict, occ: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """Breadth-first search over the reference border graph from the start's parts to the goal's."""
    if occ[start] or occ[goal]:
        return False

    def touched(cell):
        parts, comps = set(), []
        for reg, bs, row in zip(ref["regions"], ref["borders"], ref["nodes"]):
            if in_region(reg, cell):
                comp = flood(occ, reg, [cell])
                comps.append(comp)
                parts |= {row[k] for k, cells in enumerate(bs) if any(x in comp for x in cells)}
        return parts, comps

    return _graph_route_exists(touched, start, goal, [tuple(e) for e in ref["edges"]])


def _graph_route_exists(touched, start: tuple[int, int], goal: tuple[int, int], edges: list) -> bool:
    """Whether the start's and the goal's components share a region, or a breadth-first search over
    ``edges`` joins a node the start touches to one the goal touches (``touched(cell)`` gives the
    nodes and the cell's components)."""
    sp, scomps = touched(start)
    gp, _ = touched(goal)
    if any(goal in comp for comp in scomps):
        return True
    adj: dict = {}
    for x, y in edges:
        adj.setdefault(x, set()).add(y)
        adj.setdefault(y, set()).add(x)
    seen = set(sp)
    waiting = deque(sp)
    while waiting:
        x = waiting.popleft()
        if x in gp:
            return True
        for y in adj.get(x, ()):
            if y not in seen:
                seen.add(y)
                waiting.append(y)
    return False


def reference_pieces(occ: np.ndarray, ref: dict, goal: tuple[int, int] | None = None) -> dict:
    """The ``components`` border graph, directly: every part's free cells grouped by their flood-fill
    component in each region holding the part; pieces joined when connected inside a region they
    both border, or when they hold the same free cell. ``pieces`` lists (cells, regions) and
    ``edges`` index pairs into it; also the components multiplier toward ``goal``."""
    regions, borders = ref["regions"], ref["borders"]
    holders: dict = {}                 # part node -> [(region, border index)]
    for i, row in enumerate(ref["nodes"]):
        for k, n in enumerate(row):
            holders.setdefault(n, []).append((i, k))
    comp_cache: dict = {}

    def comp(i: int, cell: tuple[int, int]) -> frozenset:
        key = (i, cell)
        if key not in comp_cache:
            comp_cache[key] = frozenset(flood(occ, regions[i], [cell]))
        return comp_cache[key]

    pieces: list = []                  # (cells, regions bordered); two parts can hold the same one cell
    for n, where in holders.items():
        i0, k0 = where[0]
        groups: dict = {}
        for cell in borders[i0][k0]:
            if not occ[cell]:
                groups.setdefault(tuple(comp(i, cell) for i, _ in where), set()).add(cell)
        pieces.extend((frozenset(cells), [i for i, _ in where]) for cells in groups.values())
    edges = set()
    for a, (p, rp) in enumerate(pieces):
        for b in range(a + 1, len(pieces)):
            q, rq = pieces[b]
            if p & q or any(i in rq and next(iter(q)) in comp(i, next(iter(p))) for i in rp):
                edges.add((a, b))
    out = {"pieces": pieces, "edges": edges, "comp": comp}
    if goal is not None:
        out["multiplier"] = reference_multiplier(occ, regions, borders, goal, "components")
    return out


def reference_pieces_route_exists(occ: np.ndarray, ref: dict, pieces: dict, start: tuple[int, int],
                                  goal: tuple[int, int]) -> bool:
    """Breadth-first search over the reference pieces from those in the start's components to the goal's."""
    if occ[start] or occ[goal]:
        return False

    def touched(cell):
        comps = [flood(occ, reg, [cell]) for reg in ref["regions"] if in_region(reg, cell)]
        return {a for a, (p, _) in enumerate(pieces["pieces"]) if any(p <= comp for comp in comps)}, comps

    return _graph_route_exists(touched, start, goal, list(pieces["edges"]))
