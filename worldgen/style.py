"""The one visual language of every trapbench figure: start and goal markers, colours, legend.

Start: a red disc, goal: a blue star (the paper's red start and blue goal), everywhere — the
OpenCV world renderer (``worlds show``, ``plan -o``), the matplotlib figures of the reports
(trajectories), the segmentation and reward pictures, and the London 2-D/3-D views. Markers are
drawn unclipped (matplotlib ``clip_on=False`` and an axis margin; the OpenCV renderer pads the
map when a marker would cross its edge), so a start on the map's border is a whole disc.
"""
from __future__ import annotations

from typing import Any

RGB = tuple[int, int, int]

START: RGB = (220, 0, 0)
GOAL: RGB = (0, 60, 230)
START_LABEL = "start"
GOAL_LABEL = "goal"
#: matplotlib marker of each end point, and its size relative to the start's.
START_MARKER = "o"
GOAL_MARKER = "*"
GOAL_SIZE_FACTOR = 1.5
#: Path colours in order: yellow, light blue, then other distinct colours (cycled).
PATH_COLOURS: tuple[RGB, ...] = (
    (255, 200, 0), (60, 160, 255), (200, 0, 200), (255, 110, 0), (0, 170, 170), (140, 80, 20), (120, 60, 220),
)
#: Edge colour of the markers (white: visible on black obstacles and on light free cells alike).
EDGE = "white"


def mpl(rgb: RGB) -> tuple[float, float, float]:
    """An 8-bit RGB colour as matplotlib's 0–1 floats."""
    return (rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0)


def endpoint_handles(size: float = 8.0) -> list[Any]:
    """Legend handles for start and goal (for figures that build their legend by hand)."""
    from matplotlib.lines import Line2D

    return [Line2D([], [], marker=START_MARKER, color=mpl(START), mec=EDGE, linestyle="", markersize=size,
                   label=START_LABEL),
            Line2D([], [], marker=GOAL_MARKER, color=mpl(GOAL), mec=EDGE, linestyle="",
                   markersize=size * GOAL_SIZE_FACTOR, label=GOAL_LABEL)]


def draw_endpoints(ax: Any, start_xy: tuple[float, float], goal_xy: tuple[float, float], size: float = 8.0,
                   *, label: bool = True) -> None:
    """Draw start and goal on a 2-D matplotlib axis at data coordinates, never clipped by the axes."""
    for (x, y), colour, marker, ms, lab in (
            (start_xy, START, START_MARKER, size, START_LABEL),
            (goal_xy, GOAL, GOAL_MARKER, size * GOAL_SIZE_FACTOR, GOAL_LABEL)):
        ax.plot(x, y, marker=marker, color=mpl(colour), mec=EDGE, mew=1.0, markersize=ms, linestyle="",
                clip_on=False, zorder=10, label=lab if label else None)
