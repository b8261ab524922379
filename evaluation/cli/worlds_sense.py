"""``trapbench worlds sense WORLD [--at X,Y] [-o rays.png] [--json]``: the continuous world's 40 inputs.

Shows (PNG) or prints (JSON) what the UAV of :mod:`learned.uavenv` senses at a position: the 36
range readings (ray ``k`` at ``10°·k`` from +x = east toward +y = south, capped at the sensor
range), speed (0 here), and x, y, z, each normalised as the env's observation. ``--at`` is in
metres in the continuous frame (default: the start cell's centre), for debugging a sensor model.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from worldgen.errors import ParameterError

from .console import console, print_json
from .worlds_analysis import _prepare_output, _save

FRAME_NOTE = "heading from +x (east) toward +y (south on the map)"


def register(wsub: argparse._SubParsersAction) -> None:
    p = wsub.add_parser("sense", help="the continuous UAV's 40 observations (36 range sensors, speed, x, y, z) at a position")
    p.add_argument("world", metavar="WORLD", help="world name, e.g. env1, fig13, london")
    p.add_argument("--at", default=None, metavar="X,Y", help="position in metres (default: the start cell's centre)")
    p.add_argument("--sensor-range", type=float, default=6.0, metavar="CELLS", help="sensor range in cells (default 6)")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="PNG", help="draw the rays to this PNG")
    p.add_argument("--json", action="store_true", help="print the readings and the 40 observations as JSON")
    p.set_defaults(handler=cmd_sense)


def _parse_at(text: str) -> np.ndarray:
    try:
        xy = np.array([float(v) for v in text.split(",")])
    except ValueError:
        xy = np.zeros(0)
    if xy.shape != (2,) or not np.isfinite(xy).all():
        raise ParameterError(f"--at {text!r}: expected two numbers X,Y in metres, e.g. --at 3.5,12.5")
    return xy


def cmd_sense(args: argparse.Namespace) -> int:
    from learned.uavenv import UAVConfig, UAVCore

    core = UAVCore(args.world, 1, UAVConfig(sensor_range=args.sensor_range))
    world = core.world
    xy = core.start_xy.copy() if args.at is None else _parse_at(args.at)
    if not (0 <= xy[0] <= core.cw.width and 0 <= xy[1] <= core.cw.height):
        raise ParameterError(f"--at {xy[0]:g},{xy[1]:g}: outside the map [0, {core.cw.width:g}] x [0, {core.cw.height:g}] m")
    readings, _ = core.rays.cast(xy[None], inside_check=True)
    core.pos[0] = xy
    core.readings[0] = readings[0]
    obs = core.observations()[0]
    inside = bool(core.cw.clearance_exact(xy[None])[0] <= 0.0)
    if args.output is not None:
        draw_sense(core, xy, readings[0], _prepare_output(args.output))
    if args.json:
        labels = [f"ray{k}" for k in range(core.config.rays)] + ["speed", "x", "y", "z"]
        print_json({"world": world.name, "position_m": xy.tolist(), "frame": FRAME_NOTE,
                    "sensor_range_m": core.sensor_range, "inside_obstacle": inside,
                    "angles_deg": np.degrees(core.rays.angles).round(6).tolist(),
                    "readings_m": readings[0].tolist(), "labels": labels,
                    "observation": [float(v) for v in obs]})
        return 0
    console.print(f"{world.name} at ({xy[0]:g}, {xy[1]:g}) m{' (inside an obstacle)' if inside else ''}: "
                  f"{len(obs)} observations; readings {readings[0].min():.3g}..{readings[0].max():.3g} m "
                  f"(range {core.sensor_range:g} m); {FRAME_NOTE}")
    if args.output is not None:
        console.print(f"wrote {args.output}")
    return 0


def draw_sense(core, xy: np.ndarray, readings: np.ndarray, path: Path) -> None:
    """The world, the 36 rays from ``xy`` (ray 0 marked), the range circle, start and goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle
    from matplotlib.patches import Polygon as MplPolygon

    world, cw = core.world, core.cw
    fig, ax = plt.subplots(figsize=(7.5, 7.5 * world.shape[0] / world.shape[1] + 0.6))
    if cw.from_cells:
        ax.imshow(world.occ, extent=(0, cw.width, cw.height, 0), cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest")
    else:
        for poly in cw.polygons:
            ax.add_patch(MplPolygon(np.asarray(poly.exterior.coords)[:, :2], closed=True, color=(0.45, 0.45, 0.45)))
    ax.set_xlim(0, cw.width)
    ax.set_ylim(cw.height, 0)
    ax.set_aspect("equal")
    ang = core.rays.angles
    ends = xy + readings[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    capped = readings >= core.sensor_range
    for k, (e, c) in enumerate(zip(ends, capped)):
        ax.plot([xy[0], e[0]], [xy[1], e[1]], color=(0.55, 0.7, 1.0) if c else (0.1, 0.35, 0.9),
                lw=2.2 if k == 0 else 0.9)
        if not c:
            ax.plot(*e, ".", color=(0.85, 0.1, 0.1), ms=4)
    ax.annotate("ray 0 (0°, east)", ends[0], fontsize=8, color=(0.1, 0.2, 0.6))
    ax.add_patch(Circle(tuple(xy), core.sensor_range, fill=False, ls=":", color=(0.3, 0.3, 0.3)))
    ax.add_patch(Circle(tuple(xy), cw.radius, color=(0.85, 0, 0)))
    ax.plot(*core.goal_xy, "*", color=(0, 0.55, 0), ms=13, markeredgecolor="w")
    ax.set_xlabel("x (m), east")
    ax.set_ylabel("y (m), south")
    ax.set_title(f"{world.name}: 36 range sensors at ({xy[0]:g}, {xy[1]:g}) m; ray k at 10°·k, {FRAME_NOTE};\n"
                 f"dark: hit (red dot) within {core.sensor_range:g} m, light: nothing in range", fontsize=9)
    _save(fig, path)
    plt.close(fig)
