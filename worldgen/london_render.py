"""Pictures of a footprint world (London block): the 3D scene, the 2D cut, and both with a path.

All pictures are drawn headlessly (matplotlib's Agg backend, or OpenCV via
:func:`worldgen.render.render_world` for the 2D cut) and carry the OSM attribution.

- :func:`render_3d`: the buildings as prisms (matplotlib 3D, ``Poly3DCollection``) seen from the
  south-west, buildings taller than the flight altitude in dark red-grey, lower ones light grey,
  the cut outline at the altitude in red, and optionally a path flown at the altitude.
- :func:`render_cut`: the occupancy grid in the paper's colours (black obstacles, white free),
  via the toolkit's renderer.
- :func:`render_side_by_side`: the paper's Figs. 7–8 as one picture: left the grid with the
  planned path as yellow cells (Fig. 7 draws it blue; here the first path colour of every figure), right the 3D scene
  with the same path at the flight altitude (Fig. 8). Start red, goal blue in both (worldgen.style).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import ParameterError
from .london import ATTRIBUTION, Block, block_of
from .scene3d import _parts, triangulate
from .style import GOAL, GOAL_MARKER, PATH_COLOURS, START, START_MARKER, draw_endpoints, endpoint_handles, mpl
from .world import World

TALL = (0.45, 0.22, 0.22)
LOW = (0.80, 0.80, 0.78)
PATH_COLOUR = mpl(PATH_COLOURS[0])  # the first path colour of every figure (yellow)
START_RED = mpl(START)   # the shared style (worldgen.style): red start, blue goal in every figure
GOAL_BLUE = mpl(GOAL)


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _cells(world: World, path_cells: Any) -> np.ndarray | None:
    if path_cells is None:
        return None
    p = np.asarray(path_cells)
    if p.size == 0:
        return None
    if p.ndim != 2 or p.shape[1] != 2:
        raise ParameterError(f"path must be a sequence of (row, col) cells, got shape {p.shape}")
    p = p.astype(np.int64)
    h, w = world.shape
    if (p[:, 0] < 0).any() or (p[:, 0] >= h).any() or (p[:, 1] < 0).any() or (p[:, 1] >= w).any():
        raise ParameterError(f"path leaves the {h}x{w} grid")
    return p


def _draw_3d(ax: Any, block: Block, path_cells: np.ndarray | None, elev: float, azim: float) -> None:
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    alt = block.world.altitude
    faces: list[np.ndarray] = []
    colours: list[np.ndarray] = []
    light = np.array([np.cos(np.radians(azim + 40)), np.sin(np.radians(azim + 40))])
    for geom, h in zip(block.footprints, block.heights):
        col = np.array(TALL if h > alt else LOW)
        for part in _parts(geom):
            for ring in [part.exterior, *part.interiors]:
                c = np.asarray(ring.coords)
                d = np.diff(c, axis=0)
                normal = np.column_stack([d[:, 1], -d[:, 0]]) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
                shade = 0.55 + 0.3 * np.abs(normal @ light)
                for (x0, y0), (x1, y1), k in zip(c[:-1], c[1:], shade):
                    faces.append(np.array([[x0, y0, 0.0], [x1, y1, 0.0], [x1, y1, h], [x0, y0, h]]))
                    colours.append(col * k)
            verts, tris = triangulate(part)
            for t in verts[tris]:
                faces.append(np.column_stack([t, np.full(3, h)]))
                colours.append(np.minimum(col * 1.15, 1.0))
    # Painter's order by distance from the viewer (matplotlib's own depth sort is per collection
    # and unreliable here), then paths and markers on top.
    ax.computed_zorder = False
    if faces:
        view = np.array([np.cos(np.radians(azim)), np.sin(np.radians(azim))])
        depth = np.array([f[:, :2].mean(axis=0) @ view + 0.002 * f[:, 2].mean() for f in faces])
        order = np.argsort(-depth)
        ax.add_collection3d(Poly3DCollection([faces[i] for i in order], facecolors=[colours[i] for i in order],
                                             edgecolors="none", linewidths=0))
    segs = []
    for poly in block.cut:
        for ring in [poly.exterior, *poly.interiors]:
            e = block.frame_to_enu(np.asarray(ring.coords))
            segs.extend(np.stack([np.column_stack([e[:-1], np.full(len(e) - 1, alt)]),
                                  np.column_stack([e[1:], np.full(len(e) - 1, alt)])], axis=1))
    if segs:
        ax.add_collection3d(Line3DCollection(segs, colors=[(0.9, 0.1, 0.1)], linewidths=0.6))
    w = block.world
    for cell, colour, marker, size in ((w.start, START_RED, START_MARKER, 40), (w.goal, GOAL_BLUE, GOAL_MARKER, 90)):
        e = block.frame_to_enu(np.array([w.cell_to_xy(cell)]))[0]
        ax.plot([e[0], e[0]], [e[1], e[1]], [0, alt], color=colour, linewidth=1.0)
        ax.scatter([e[0]], [e[1]], [alt], color=colour, marker=marker, s=size, edgecolors="white",
                   depthshade=False)
    if path_cells is not None:
        xy = (path_cells[:, ::-1] + 0.5) * w.cell_size
        e = block.frame_to_enu(xy)
        ax.plot(e[:, 0], e[:, 1], np.full(len(e), alt), color="white", linewidth=4.0)
        ax.plot(e[:, 0], e[:, 1], np.full(len(e), alt), color=PATH_COLOUR, linewidth=2.0)
    x0, n0 = block.origin
    wm, hm = w.extent_m
    zmax = max(float(block.heights.max()) if len(block.heights) else alt, alt) * 1.05
    ax.set_xlim(x0, x0 + wm)
    ax.set_ylim(n0 - hm, n0)
    ax.set_zlim(0, zmax)
    ax.set_box_aspect((wm, hm, max(zmax, 0.25 * max(wm, hm))))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("height (m)")
    ax.tick_params(labelsize=7)


def _attribute(fig: Any, block: Block) -> None:
    src = block.world.metadata.get("source", {}).get("file", "")
    fig.text(0.99, 0.01, f"Buildings: {ATTRIBUTION}" + (f" — {src}" if src else ""), ha="right", va="bottom",
             fontsize=8, color="0.25")


def _title(block: Block) -> str:
    m = block.world.metadata
    c = m["height_sources"]
    return (f"{block.world.name}: {m['buildings']} buildings ({c['height']} height, {c['levels']} levels, "
            f"{c['fill']} filled {m['height_policy']['fill']}), cut at {block.world.altitude:g} m")


def render_3d(world: World, path: str | Path, path_cells: Sequence[tuple[int, int]] | np.ndarray | None = None,
              *, elev: float = 50.0, azim: float = -70.0, dpi: int = 130) -> Path:
    """The block's 3D scene as PNG (matplotlib 3D), with the cut outline and optionally a path."""
    plt = _mpl()
    block = block_of(world)
    cells = _cells(world, path_cells)
    fig = plt.figure(figsize=(8, 7.5))
    ax = fig.add_subplot(111, projection="3d")
    _draw_3d(ax, block, cells, elev, azim)
    ax.set_title(_title(block), fontsize=9)
    ax.legend(handles=endpoint_handles(7), loc="upper left", fontsize=8, framealpha=0.9)
    _attribute(fig, block)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def render_cut(world: World, path: str | Path, paths: Sequence[Any] = (), **kwargs: Any) -> Path:
    """The 2D cut (the grid) in the paper's colours via :func:`worldgen.render.render_world`."""
    from .render import render_world

    kwargs.setdefault("attribution", world.metadata.get("attribution", ATTRIBUTION))
    kwargs.setdefault("title", world.name)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    render_world(world, path, paths=paths, **kwargs)
    return path


def render_side_by_side(world: World, path_png: str | Path,
                        path_cells: Sequence[tuple[int, int]] | np.ndarray | None = None, *,
                        elev: float = 50.0, azim: float = -70.0, dpi: int = 130) -> Path:
    """Figs. 7–8 of the paper side by side: the grid with the path (yellow cells) and the 3D scene
    with the same path flown at the altitude. ``path_cells`` is a (row, col) cell path, e.g. A*'s."""
    plt = _mpl()
    block = block_of(world)
    cells = _cells(world, path_cells)
    fig = plt.figure(figsize=(15, 7.5))
    ax2 = fig.add_subplot(1, 2, 1)
    h, w = world.shape
    img = np.where(world.occ[..., None], 0.0, 1.0) * np.ones(3)
    if cells is not None:
        img[cells[:, 0], cells[:, 1]] = PATH_COLOUR
    ax2.imshow(img, interpolation="nearest", extent=(0, w, h, 0))
    draw_endpoints(ax2, (world.start[1] + 0.5, world.start[0] + 0.5), (world.goal[1] + 0.5, world.goal[0] + 0.5), 7)
    if cells is not None:
        ax2.plot([], [], "s", color=PATH_COLOUR, label=f"path ({len(cells)} cells)")
    ax2.legend(loc="upper right", fontsize=8, framealpha=0.9)
    ax2.set_title(f"grid at {world.altitude:g} m: {h}x{w} cells of {world.cell_size:g} m "
                  "(black obstacle, white free)", fontsize=9)
    ax2.set_xlabel("column")
    ax2.set_ylabel("row")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    _draw_3d(ax3, block, cells, elev, azim)
    ax3.set_title(_title(block), fontsize=9)
    _attribute(fig, block)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    path = Path(path_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
