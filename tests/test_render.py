"""Rendering: image size, the paper's colours at known pixels, path and overlap colours, PNG output."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from worldgen.errors import ParameterError
from worldgen.generators import fig13, trap_world
from worldgen.render import (FREE, GOAL, OBSTACLE, OVERLAP, PATH_COLOURS, START, ascii_text, default_scale,
                             render_world)
from worldgen.world import World


def centre(cell: tuple[int, int], s: int) -> tuple[int, int]:
    """Pixel (row, col) a quarter into a cell, away from grid lines and labels."""
    return cell[0] * s + s // 4, cell[1] * s + s // 4


def px(img: np.ndarray, at: tuple[int, int]) -> tuple[int, int, int]:
    return tuple(int(v) for v in img[at])


def test_shape_and_base_colours() -> None:
    w = fig13()
    s = default_scale(w.shape)
    assert s >= 24
    img = render_world(w)
    assert img.dtype == np.uint8 and img.shape == (20 * s, 20 * s, 3)
    assert px(img, centre((5, 3), s)) == OBSTACLE  # left arm
    assert px(img, centre((8, 9), s)) == FREE  # inside the pocket
    assert px(img, centre(w.start, s)) == START
    assert px(img, centre(w.goal, s)) == GOAL
    # Thin grid lines are drawn on a 20x20 world, not inside a cell.
    assert px(img, (8 * s, 9 * s + s // 2)) != FREE
    assert px(img, (8 * s + 1, 9 * s + s // 2)) == FREE


def test_paths_and_overlap_colours() -> None:
    occ = np.zeros((6, 8), dtype=bool)
    occ[0, 7] = True
    w = World(occ, (5, 0), (0, 0))
    a = [(5, 0), (4, 1), (3, 2), (3, 3), (3, 4)]
    b = [(5, 0), (4, 0), (3, 1), (3, 2), (2, 2), (1, 1), (0, 0)]
    img = render_world(w, paths=[a, b], scale=10, legend=False)
    assert img.shape == (60, 80, 3)
    assert px(img, centre((4, 1), 10)) == PATH_COLOURS[0]  # yellow only
    assert px(img, centre((4, 0), 10)) == PATH_COLOURS[1]  # blue only
    assert px(img, centre((3, 2), 10)) == OVERLAP  # shared cell
    assert px(img, centre((5, 0), 10)) == START  # endpoints stay visible over paths
    assert px(img, centre((0, 0), 10)) == GOAL
    assert px(img, centre((0, 7), 10)) == OBSTACLE
    assert px(img, centre((1, 5), 10)) == FREE
    assert PATH_COLOURS[0][0] > 200 and PATH_COLOURS[0][2] < 50  # yellow
    assert PATH_COLOURS[1][2] > 200 and PATH_COLOURS[1][0] < 100  # blue
    three = render_world(w, paths=[a, b, [(1, 5), (1, 6)]], scale=10, legend=False)
    assert px(three, centre((1, 5), 10)) == PATH_COLOURS[2]
    assert len(set(PATH_COLOURS)) == len(PATH_COLOURS) and OVERLAP not in PATH_COLOURS


def test_continuous_trajectory_is_a_polyline() -> None:
    w = World(np.zeros((10, 10), dtype=bool), (0, 0), (9, 9), cell_size=2.0)
    traj = np.array([[1.0, 10.0], [19.0, 10.0]])  # metres: a horizontal line across row 5
    img = render_world(w, paths=[traj], scale=8, legend=False)
    assert px(img, (5 * 8, 40)) == PATH_COLOURS[0]
    assert px(img, (2 * 8 + 3, 43)) == FREE
    as_cells = render_world(w, paths=[np.array([[5, 5]])], scale=8, legend=False)
    assert px(as_cells, centre((5, 5), 8)) == PATH_COLOURS[0]
    forced = render_world(w, paths=[np.array([[2, 10], [18, 10]])], scale=8, legend=False, continuous=True)
    assert px(forced, (5 * 8, 40)) == PATH_COLOURS[0]


def test_strips_and_attribution() -> None:
    w = fig13()
    s = default_scale(w.shape)
    plain = render_world(w)
    titled = render_world(w, title="fig13", paths=[[w.start]], labels=["start only"])
    assert titled.shape[0] > plain.shape[0] and titled.shape[1] == plain.shape[1]
    attributed = World(w.occ, w.start, w.goal, metadata={"attribution": "\u00a9 OpenStreetMap contributors"})
    img = render_world(attributed)
    assert img.shape[0] > 20 * s
    footer = img[20 * s:]
    assert (footer < 200).any()  # text was drawn
    assert ascii_text("\u00a9 OpenStreetMap contributors") == "(c) OpenStreetMap contributors"
    assert ascii_text("caf\u00e9") == "caf?"


def test_png_written_in_rgb_order(tmp_path) -> None:
    w = fig13()
    out = tmp_path / "deep" / "dir" / "fig13.png"
    img = render_world(w, out)
    back = cv2.cvtColor(cv2.imread(str(out)), cv2.COLOR_BGR2RGB)
    assert np.array_equal(back, img)
    with pytest.raises(ParameterError):
        render_world(w, tmp_path / "fig13.jpg")


def test_large_world_is_legible() -> None:
    w = trap_world(size=1024, traps=4, walls=4, seed=1)
    path = [(w.start[0], c) for c in range(w.start[1], w.start[1] + 1)]
    img = render_world(w, paths=[path], legend=False)
    assert img.shape == (1024, 1024, 3)
    assert default_scale(w.shape) == 1
    # No grid lines at 1 px per cell; the start is a disc several pixels wide, not one pixel.
    r, c = w.start
    red = np.all(img == np.array(START, np.uint8), axis=2)
    assert red.sum() >= 25
    assert red[r, c]
    # Free and obstacle pixels map one to one onto cells away from the start, goal and path.
    mask = np.ones((1024, 1024), dtype=bool)
    for cell in (w.start, w.goal):
        mask[max(0, cell[0] - 20):cell[0] + 21, max(0, cell[1] - 20):cell[1] + 21] = False
    black = np.all(img == 0, axis=2)
    assert np.array_equal(black[mask], w.occ[mask])


def test_thin_paths_are_thickened_on_large_maps() -> None:
    w = World(np.zeros((1000, 1000), dtype=bool), (0, 0), (999, 999))
    path = [(500, c) for c in range(100, 900)]
    img = render_world(w, paths=[path], legend=False)
    yellow = np.all(img == np.array(PATH_COLOURS[0], np.uint8), axis=2)
    assert yellow[:, 500].sum() >= 3  # several pixels across, not one


def test_bad_render_input() -> None:
    w = fig13()
    with pytest.raises(ParameterError):
        render_world(w, paths=[[(25, 0)]])
    with pytest.raises(ParameterError):
        render_world(w, scale=0)
    with pytest.raises(ParameterError):
        render_world(w, paths=[[(1, 1)]], labels=["a", "b"])
    with pytest.raises(ParameterError):
        render_world(w, paths=[np.zeros((3, 3))])


def test_endpoint_markers_are_never_clipped() -> None:
    """On a small scale the start/goal discs are wider than a cell: an edge cell pads the map, whole disc shown."""
    import numpy as np

    from worldgen.render import MARGIN, render_world
    from worldgen.style import GOAL, START
    from worldgen.world import World

    occ = np.zeros((200, 200), dtype=bool)
    w = World(occ=occ, start=(100, 0), goal=(199, 199), cell_size=1.0, altitude=20.0, name="edge", seed=0)
    img = render_world(w, scale=1, legend=False)
    pad = (img.shape[0] - 200) // 2
    assert pad > 0 and img.shape == (200 + 2 * pad, 200 + 2 * pad, 3)
    assert tuple(img[0, 0]) == MARGIN
    # the start disc extends left of the map into the margin: its colour is there, left of column 0
    left = img[pad + 100, :pad]
    assert (left == START).all(axis=1).any()
    assert (img[pad + 199, pad + 199] == GOAL).all()
    inner = World(occ=occ, start=(100, 100), goal=(150, 150), cell_size=1.0, altitude=20.0, name="in", seed=0)
    assert render_world(inner, scale=1, legend=False).shape == (200, 200, 3)  # no marker near an edge: no margin


def test_legend_names_start_and_goal() -> None:
    from worldgen.render import render_world
    from worldgen.generators import fig13

    w = fig13()
    plain = render_world(w, paths=[[w.start, w.goal]], scale=10, legend=False)
    with_legend = render_world(w, paths=[[w.start, w.goal]], scale=10)
    assert with_legend.shape[0] > plain.shape[0]
    footer = with_legend[plain.shape[0]:]
    from worldgen.style import GOAL, START

    assert (footer == START).all(axis=2).any() and (footer == GOAL).all(axis=2).any()
