"""Region segmentation: geometry (Figs. 4-5), Algorithm 1 tables, border graph, multiplier."""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import sparse

from reference_segmentation import (exit_cell, flood, in_region, ref_borders, ref_regions, reference_pieces,
                                    reference_pieces_route_exists, reference_route_exists, reference_segment)
from worldgen.errors import ParameterError
from worldgen.grid import components
from worldgen.segmentation import SegmentationParams, segment


def _corner_border(reg, cell):
    return [bp.index for bp in reg.borders if any(tuple(c) == cell for c in bp.cells.tolist())]


def test_20x20_with_n6_gives_16_regions():
    seg = segment(np.zeros((20, 20), bool))
    assert seg.num_regions == 16 and len(seg.regions) == 16
    assert seg.regions[0].rows == (0, 6) and seg.regions[1].cols == (5, 11)
    assert seg.regions[15].rows == (15, 20) and seg.regions[15].cols == (15, 20)
    assert [r.config for r in seg.regions[:5]] == ["A", "B", "A", "B", "B"]
    assert all(len(r.borders) == 8 for r in seg.regions)


def test_corner_ownership_configuration_a_and_b():
    # Fig. 4: in A the top-right corner goes to border 3 (index 2), in B to border 2 (index 1).
    seg = segment(np.zeros((11, 11), bool))
    a, b = seg.regions[0], seg.regions[1]
    assert a.config == "A" and b.config == "B"
    # A: each corner to the side that starts there going clockwise.
    assert _corner_border(a, (0, 0)) == [0]        # top-left -> top side, first part
    assert _corner_border(a, (0, 5)) == [2]        # top-right -> right side
    assert _corner_border(a, (5, 5)) == [4]        # bottom-right -> bottom side
    assert _corner_border(a, (5, 0)) == [6]        # bottom-left -> left side
    # B: each corner to the side that ends there.
    r0, c0 = 0, 5
    assert _corner_border(b, (r0, c0 + 5)) == [1]  # top-right -> top side, last part
    assert _corner_border(b, (r0 + 5, c0 + 5)) == [3]
    assert _corner_border(b, (r0 + 5, c0)) == [5]
    assert _corner_border(b, (r0, c0)) == [7]
    # Every perimeter cell belongs to exactly one border; each side has N - 1 cells.
    for reg in seg.regions:
        cells = np.concatenate([bp.cells for bp in reg.borders])
        assert len(cells) == len({tuple(c) for c in cells.tolist()}) == 20


def test_shared_parts_identical_from_both_sides():
    seg = segment(np.zeros((23, 17), bool), SegmentationParams(6, 2))
    seen: dict[int, set] = {}
    for reg in seg.regions:
        for bp in reg.borders:
            cells = {tuple(c) for c in bp.cells.tolist()}
            if bp.node in seen:
                assert seen[bp.node] == cells
            seen[bp.node] = cells
            assert cells == {tuple(c) for c in seg.node_cells(bp.node).tolist()}
    # Horizontal neighbours share their vertical side as the same two nodes.
    left, right = seg.regions[0], seg.regions[1]
    assert {bp.node for bp in left.borders[2:4]} == {bp.node for bp in right.borders[6:8]}
    # Vertical neighbours share bottom/top.
    below = seg.regions[seg.grid_shape[1]]
    assert {bp.node for bp in left.borders[4:6]} == {bp.node for bp in below.borders[0:2]}


def test_empty_region_is_all_ones():
    seg = segment(np.zeros((6, 6), bool))
    assert seg.num_regions == 1
    assert (seg.table[0] == 1).all()
    assert (seg.multiplier((5, 5)) == 1).all()


def test_wall_cutting_a_region():
    occ = np.zeros((6, 6), bool)
    occ[:, 2] = True                                  # a full wall down column 2
    seg = segment(occ, SegmentationParams(6, 2))
    C = seg.table[0]
    reg = seg.regions[0]
    free_cols = [bp.cells[~occ[bp.cells[:, 0], bp.cells[:, 1]], 1] for bp in reg.borders]
    west = {k for k, cols in enumerate(free_cols) if cols.size and (cols < 2).all()}
    east = {k for k, cols in enumerate(free_cols) if cols.size and (cols > 2).all()}
    assert west | east == set(range(8))               # no part holds free cells on both sides
    assert west and east
    for j in west:
        for k in east:
            assert C[j, k] == 0 and C[k, j] == 0
    for group in (west, east):
        for j in group:
            for k in group:
                assert C[j, k] == 1
    assert (C == C.T).all()
    # Goal east of the wall: the west side's multiplier is 0, the east's 1.
    m = seg.multiplier((2, 5))
    assert (m[:, :2] == 0).all() and (m[:, 3:] == 1).all() and (m[:, 2] == 0).all()
    assert seg.route((0, 0), (2, 5)) is None


def test_part_split_by_wall_over_approximates():
    # The wall at column 3 splits the top part {(0,2),(0,3),(0,4)}: Algorithm 1 sees the part as one
    # border, so C says west and east connect through it although no path exists (paper: keep
    # borders small). The table is still correct per Algorithm 1.
    occ = np.zeros((6, 6), bool)
    occ[:, 3] = True
    seg = segment(occ, SegmentationParams(6, 2))
    assert seg.table[0][1, 7] == 1 and seg.table[0][1, 2] == 1
    assert seg.route((0, 0), (2, 5)) == [1]
    assert segment(occ, SegmentationParams(6, 5)).route((0, 0), (2, 5)) is None


def test_route_around_a_wall():
    occ = np.zeros((20, 20), bool)
    occ[0:15, 10] = True                              # along a shared column: no part straddles it
    seg = segment(occ)
    route = seg.route((0, 0), (0, 19))
    assert route is not None and len(route) > 0
    # The route's parts chain through border-graph edges.
    g = seg.border_graph
    for x, y in zip(route, route[1:]):
        assert g[x, y]
    # It has to pass below the wall: some part of the route lies at row >= 15.
    assert max(seg.node_cells(n)[:, 0].max() for n in route) >= 15
    assert seg.route((0, 0), (0, 1)) == []


@pytest.mark.parametrize("N,lam", [(3, 1), (3, 2), (5, 4), (6, 2)])
def test_param_validation(N, lam):
    SegmentationParams(N, lam)


@pytest.mark.parametrize("N,lam", [(2, 1), (6, 0), (6, 6), (4, 4)])
def test_bad_params(N, lam):
    with pytest.raises(ParameterError):
        SegmentationParams(N, lam)


def test_params_from_metadata():
    assert SegmentationParams.from_metadata({"segmentation": {"region": 5, "parts": 3}}) == SegmentationParams(5, 3)
    assert SegmentationParams.from_metadata({"segmentation": {"region": 5}}, parts=1) == SegmentationParams(5, 1)
    assert SegmentationParams.from_metadata({}) == SegmentationParams()


def test_region_of():
    seg = segment(np.zeros((20, 20), bool))
    assert seg.regions_of((5, 5)) == [0, 1, 4, 5]
    assert seg.regions_of((3, 5)) == [0, 1]
    assert seg.regions_of((19, 19)) == [15]
    assert seg.region_of((5, 5)) == 5 and seg.region_of((19, 19)) == 15 and seg.region_of((4, 4)) == 0


@st.composite
def maps(draw):
    N = draw(st.integers(3, 7))
    lam = draw(st.integers(1, N - 1))
    H = draw(st.integers(2, 23))
    W = draw(st.integers(2, 23))
    density = draw(st.sampled_from([0.0, 0.15, 0.3, 0.45]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    occ = rng.random((H, W)) < density
    free = np.argwhere(~occ)
    if len(free) == 0:
        occ[0, 0] = False
        free = np.argwhere(~occ)
    goal = tuple(int(x) for x in free[rng.integers(len(free))])
    start = tuple(int(x) for x in free[rng.integers(len(free))])
    return occ, N, lam, start, goal


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(maps())
def test_fast_matches_reference(case):
    occ, N, lam, start, goal = case
    seg = segment(occ, SegmentationParams(N, lam), goal=goal)
    ref = reference_segment(occ, N, lam, goal)
    assert seg.num_regions == len(ref["regions"])
    fast_to_ref: dict[int, int] = {}
    for reg, rreg, rb, rnodes, rtab in zip(seg.regions, ref["regions"], ref["borders"], ref["nodes"], ref["tables"]):
        assert reg.rows == rreg["rows"] and reg.cols == rreg["cols"] and reg.config == rreg["config"]
        for bp, cells, rn in zip(reg.borders, rb, rnodes):
            assert [tuple(c) for c in bp.cells.tolist()] == cells
            if cells:
                assert fast_to_ref.setdefault(bp.node, rn) == rn
        np.testing.assert_array_equal(seg.table[reg.id], rtab)
    assert len(set(fast_to_ref.values())) == len(fast_to_ref)     # a bijection on non-empty parts
    fast_edges = {frozenset((fast_to_ref[int(x)], fast_to_ref[int(y)]))
                  for x, y in zip(*seg.border_graph.nonzero())}
    assert fast_edges == ref["edges"]
    np.testing.assert_array_equal(seg.multiplier(goal), ref["multiplier"])
    route = seg.route(start, goal)
    assert (route is not None) == reference_route_exists(ref, occ, start, goal)
    labels, _ = components(occ)
    if labels[start] == labels[goal]:
        assert route is not None                      # reachable => a route exists


@settings(max_examples=30, deadline=None)
@given(maps(), st.integers(0, 2**31 - 1))
def test_entry_multiplier_matches_table(case, seed):
    occ, N, lam, start, goal = case
    seg = segment(occ, SegmentationParams(N, lam), goal=goal)
    em = seg.entry_multiplier(goal)
    H, W = occ.shape
    rng = np.random.default_rng(seed)
    flat = rng.integers(0, H * W, 40)
    entry = rng.integers(-1, seg.num_nodes, 40)
    got = em.lookup(flat, entry)
    regions = ref_regions(H, W, N)
    for f, e, g in zip(flat.tolist(), entry.tolist(), got.tolist()):
        cell = divmod(f, W)
        best = None
        for i, k in (seg.node_regions(e) if e >= 0 else []):
            reg = regions[i]
            if not in_region(reg, cell):
                continue
            bs = ref_borders(reg, lam)
            if occ[cell]:
                v = 0
            elif in_region(reg, goal):
                v = int(seg._touch[seg._labels[i, goal[0] - reg["rows"][0], goal[1] - reg["cols"][0]], k])
            else:
                kx = next(q for q, cells in enumerate(bs) if exit_cell(reg, cell, goal) in cells)
                v = int(seg.table[i, k, kx])
            best = v if best is None else max(best, v)
        expected = best if best is not None else int(seg.multiplier(goal)[cell])
        assert g == expected


def test_multiplier_is_zero_on_obstacles_and_behind_walls():
    # A U-shaped pocket open toward the west, goal to the east: inside the pocket the way east is shut.
    occ = np.zeros((16, 16), bool)
    occ[3, 3:9] = True
    occ[9, 3:9] = True
    occ[3:10, 8] = True
    seg = segment(occ, SegmentationParams(6, 2), goal=(6, 15))
    m = seg.multiplier()
    assert (m[occ] == 0).all()
    assert m[6, 7] == 0                               # deep in the pocket, facing its closed end
    assert m[6, 0] == 1 and m[0, 0] == 1


# ------------------------------------------------------------------------------- nodes = components

def test_components_split_a_part_crossed_by_a_wall():
    # The same wall as test_part_split_by_wall_over_approximates: the top part {(0,2),(0,3),(0,4)}
    # becomes two pieces, so the route through the wall disappears and the multiplier is exact.
    occ = np.zeros((6, 6), bool)
    occ[:, 3] = True
    seg = segment(occ, SegmentationParams(6, 2, "components"), goal=(2, 5))
    top = seg.regions[0].borders[1].node
    assert [seg.node_cells(n).tolist() for n in seg.part_nodes(top)] == [[[0, 2]], [[0, 4]]]
    assert seg.num_parts == 8 and seg.num_nodes == 9
    assert all(seg.node_part(n) == top for n in seg.part_nodes(top))
    assert seg.route((0, 0), (2, 5)) is None
    np.testing.assert_array_equal(seg.table, segment(occ, SegmentationParams(6, 2)).table)   # C unchanged
    m = seg.multiplier()
    assert (m[:, :3] == 0).all() and (m[:, 4:] == 1).all()
    assert seg.route((0, 4), (5, 5)) == []


def test_components_shared_part_split_by_both_regions():
    # The shared side at column 5 (rows 0-4, one part): its free cells are all connected inside the
    # left region, but a wall across the right region separates rows 0-1 from rows 3-4 there, so
    # the part is two pieces (the intersection of both regions' partitions), and a route to the
    # goal above the wall uses the upper piece.
    occ = np.zeros((6, 11), bool)
    occ[2, 5:11] = True                               # a wall across the right region, from column 5
    seg = segment(occ, SegmentationParams(6, 1, "components"))
    part = seg.regions[0].borders[1].node             # left region's right side = right region's left side
    assert part == seg.regions[1].borders[3].node
    cells = [seg.node_cells(n).tolist() for n in seg.part_nodes(part)]
    assert cells == [[[0, 5], [1, 5]], [[3, 5], [4, 5]]]
    route = seg.route((4, 0), (0, 8))
    assert route is not None
    assert seg.part_nodes(part)[0] in route and seg.part_nodes(part)[1] not in route


def test_components_json_lists_pieces():
    occ = np.zeros((6, 6), bool)
    occ[:, 3] = True
    seg = segment(occ, SegmentationParams(6, 2, "components"), goal=(2, 5))
    js = seg.to_json((0, 4), (2, 5))
    assert js["nodes"] == "components" and js["num_nodes"] == 9
    top = js["regions"][0]["borders"][1]
    assert top["part"] == 1 and [p["cells"] for p in top["pieces"]] == [[[0, 2]], [[0, 4]]]
    assert "node" not in top
    assert segment(occ).to_json()["regions"][0]["borders"][1]["node"] == 1


def test_components_rejects_the_entry_reading_and_bad_names():
    with pytest.raises(ParameterError):
        segment(np.zeros((6, 6), bool), SegmentationParams(6, 2, "components")).entry_multiplier((5, 5))
    with pytest.raises(ParameterError):
        SegmentationParams(6, 2, "pieces")
    assert SegmentationParams.from_metadata({"segmentation": {"region": 5}}, nodes="components").nodes == "components"


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(maps())
def test_components_match_reference(case):
    occ, N, lam, start, goal = case
    seg = segment(occ, SegmentationParams(N, lam, "components"), goal=goal)
    ref = reference_segment(occ, N, lam)
    pieces = reference_pieces(occ, ref, goal)
    fast = [frozenset(map(tuple, seg.node_cells(n).tolist())) for n in range(seg.num_nodes)]
    slow = [cells for cells, _ in pieces["pieces"]]
    assert Counter(fast) == Counter(slow)
    g = sparse.triu(seg.border_graph, 1).tocoo()
    assert Counter(frozenset((fast[x], fast[y])) for x, y in zip(g.row.tolist(), g.col.tolist())) == \
        Counter(frozenset((slow[x], slow[y])) for x, y in pieces["edges"])
    np.testing.assert_array_equal(seg.multiplier(goal), pieces["multiplier"])
    assert (seg.route(start, goal) is not None) == reference_pieces_route_exists(occ, ref, pieces, start, goal)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(maps())
def test_components_route_iff_reachable_and_never_through_a_wall(case):
    occ, N, lam, start, goal = case
    seg = segment(occ, SegmentationParams(N, lam, "components"), goal=goal)
    route = seg.route(start, goal)
    labels, _ = components(occ)
    assert (route is not None) == bool(labels[start] == labels[goal])
    if not route:
        return
    regions = ref_regions(*occ.shape, N)

    def joined(cells_a, cells_b, anchors=()):
        """Some region holds all the cells, and they are in one of its flood-fill components."""
        both = [tuple(c) for c in cells_a] + [tuple(c) for c in cells_b] + list(anchors)
        for reg in regions:
            if all(in_region(reg, c) for c in both):
                if set(both) <= flood(occ, reg, [both[0]]):
                    return True
        return False

    cells = [seg.node_cells(n) for n in route]
    assert all(not occ[tuple(c)] for cs in cells for c in cs.tolist())
    assert joined(cells[0], [], [start]) and joined(cells[-1], [], [goal])
    for a, b in zip(cells, cells[1:]):
        shared = {tuple(c) for c in a.tolist()} & {tuple(c) for c in b.tolist()}
        assert shared or joined(a, b)


@settings(max_examples=30, deadline=None)
@given(maps())
def test_paper_unchanged_by_the_nodes_field(case):
    occ, N, lam, start, goal = case
    a = segment(occ, SegmentationParams(N, lam), goal=goal)
    b = segment(occ, SegmentationParams(N, lam, "paper"), goal=goal)
    assert a.num_nodes == a.num_parts
    assert a.route(start, goal) == b.route(start, goal)
    assert (a.border_graph != b.border_graph).nnz == 0


def test_plain_cup_paper_route_crosses_a_wall_components_route_does_not():
    # Issue 18's defect: a cup (walls on rows 6 and 13 from column 9, back wall column 16) not
    # aligned to the regions of 6. From inside the cup, Algorithm 1's route uses a part holding
    # free cells on both sides of a wall; the component-aware route does not.
    occ = np.zeros((26, 26), bool)
    occ[6, 9:17] = occ[13, 9:17] = True
    occ[6:14, 16] = True
    inside, goal = (9, 12), (9, 23)
    paper = segment(occ, SegmentationParams(6, 2), goal=goal)
    comp = segment(occ, SegmentationParams(6, 2, "components"), goal=goal)
    assert any(len(comp.part_nodes(n)) > 1 for n in paper.route(inside, goal))
    route = comp.route(inside, goal)
    regions = ref_regions(26, 26, 6)
    for a, b in zip(route, route[1:]):
        ca, cb = ({tuple(c) for c in comp.node_cells(n).tolist()} for n in (a, b))
        assert ca & cb or any(all(in_region(r, c) for c in ca | cb) and ca | cb <= flood(occ, r, [next(iter(ca))])
                              for r in regions)
