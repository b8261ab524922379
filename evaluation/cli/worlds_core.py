"""``trapbench worlds list | show | export``: list the world names, render a world, write it to a file.

``show`` and ``export`` take any world name the registry resolves (``fig13``, ``env1``,
``trap:size=40,traps=3,seed=7``, ``movingai:PATH.map``, ``file:PATH``, ...). Each subcommand's
options are added by its own ``add_*_options`` function so that other modules can extend them
(the London world adds a 3-D view to ``show``) without touching the handlers here.
"""
from __future__ import annotations

import argparse
import re
from pathlib import Path

from rich.markup import escape
from rich.status import Status
from rich.table import Table

from worldgen.errors import ParameterError, TrapbenchError
from worldgen.registry import Resolved, listing, resolve
from worldgen.render import render_world
from worldgen.world import World

from .console import console, err_console, say
from .outputs import check_output_file


def describe(world: World) -> str:
    """One-line description of a world: name, size, cell size, start and goal."""
    h, w = world.shape
    return (f"{world.name}: {h}x{w} cells of {world.cell_size:g} m, altitude {world.altitude:g} m, "
            f"start {world.start}, goal {world.goal}")


def default_image_name(world: World) -> str:
    """A file-system-safe PNG name derived from the world's name."""
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", world.name).strip("_") + ".png"


def _prepare_output(path: Path) -> Path:
    return check_output_file(path)


# --------------------------------------------------------------------------------------- list

def add_list_options(p: argparse.ArgumentParser) -> None:
    """Options of ``worlds list`` (none yet besides the defaults)."""


def cmd_list(args: argparse.Namespace) -> int:
    """Print a table of the built-in worlds (with their size) and the world families."""
    rows = listing()
    table = Table(title="trapbench worlds", show_lines=False)
    table.add_column("name", style="bold cyan", no_wrap=True)
    table.add_column("size")
    table.add_column("summary", overflow="fold")
    with Status("building the built-in worlds...", console=err_console):
        for name, summary in rows:
            size = ""
            if not name.endswith(":..."):
                try:
                    h, w = resolve(name).world.shape
                    size = f"{h}x{w}"
                except TrapbenchError as exc:  # a built-in whose data is missing is listed, not fatal
                    size = f"unavailable: {exc}"
            table.add_row(name, size, summary)
    console.print(table)
    return 0


# --------------------------------------------------------------------------------------- show

def add_show_options(p: argparse.ArgumentParser) -> None:
    """Options of ``worlds show``."""
    p.add_argument("world", metavar="WORLD", help="world name, e.g. fig13, env2, trap:size=40,traps=3,seed=7")
    p.add_argument("-o", "--output", metavar="PNG", type=Path, default=None,
                   help="image file to write (default: the world's name + .png in the current folder)")
    p.add_argument("--scale", type=int, default=None, metavar="PX",
                   help="pixels per cell (default: about 768 px across, between 1 and 32 px per cell)")
    p.add_argument("--title", default=None, help="title above the map (default: the world's name; '' for none)")
    p.add_argument("--3d", dest="three_d", action="store_true",
                   help="render the 3-D building scene instead (worlds built from footprints: london, geojson:...)")


def render_shown(resolved: Resolved, args: argparse.Namespace, out: Path) -> Path:
    """Render ``resolved.world`` to ``out`` as ``worlds show`` does (the 2-D map view)."""
    world = resolved.world
    if getattr(args, "three_d", False):
        from worldgen.london_render import render_3d

        render_3d(world, out)
        console.print(f"wrote [bold]{escape(str(out))}[/] (3-D scene)", highlight=False)
        return out
    title = world.name if args.title is None else (args.title or None)
    img = render_world(world, out, scale=args.scale, title=title)
    console.print(f"wrote [bold]{escape(str(out))}[/] ({img.shape[1]}x{img.shape[0]} px)", highlight=False)
    return out


def cmd_show(args: argparse.Namespace) -> int:
    """Resolve a world, render it to PNG, and say what was written and how the world was made."""
    resolved = resolve(args.world)
    world = resolved.world
    out = _prepare_output(args.output if args.output is not None else Path(default_image_name(world)))
    render_shown(resolved, args, out)
    say(describe(world))
    if resolved.note:
        say(f"note: {resolved.note}")
    return 0


# ------------------------------------------------------------------------------------- export

def add_export_options(p: argparse.ArgumentParser) -> None:
    """Options of ``worlds export``."""
    p.add_argument("world", metavar="WORLD", help="world name, e.g. fig13, trap:seed=3, movingai:PATH.map")
    p.add_argument("-o", "--output", metavar="FILE", type=Path, required=True,
                   help="file to write: NAME.map for a MovingAI map (grid only), NAME.glb/.obj/.ply for the 3-D "
                        "building mesh (footprint worlds), anything else the toolkit's world file (JSON, suggested "
                        "suffix .world.json)")


def cmd_export(args: argparse.Namespace) -> int:
    """Write a world to a MovingAI map or the toolkit's world file, by the output's extension."""
    from worldgen.movingai import attribution_path
    from worldgen.worldfile import export_world

    resolved = resolve(args.world)
    out = _prepare_output(args.output)
    if out.suffix.lower() in (".glb", ".obj", ".ply"):
        from worldgen.london import export_scene

        written = export_scene(resolved.world, out)
        console.print(f"wrote [bold]{escape(str(written))}[/] (3-D building mesh)", highlight=False)
        say(describe(resolved.world))
        return 0
    try:
        written = export_world(resolved.world, out)
    except OSError as exc:
        raise ParameterError(f"-o {out}: cannot write: {exc.strerror or exc}") from None
    kind = "MovingAI map (grid only)" if str(out).lower().endswith(".map") else "world file"
    console.print(f"wrote [bold]{escape(str(written))}[/] ({kind})", highlight=False)
    if kind.startswith("MovingAI") and attribution_path(written).is_file():
        say(f"wrote {attribution_path(written)} (attribution: the .map format has no comment lines)")
    say(describe(resolved.world))
    if resolved.note:
        say(f"note: {resolved.note}")
    return 0


def register(wsub: argparse._SubParsersAction) -> None:
    """Add ``list``, ``show`` and ``export`` to the ``worlds`` group."""
    p = wsub.add_parser("list", help="list the built-in worlds and world families")
    add_list_options(p)
    p.set_defaults(handler=cmd_list)
    p = wsub.add_parser("show", help="render a world to PNG")
    add_show_options(p)
    p.set_defaults(handler=cmd_show)
    p = wsub.add_parser("export", help="write a world to a MovingAI .map or a toolkit world file")
    add_export_options(p)
    p.set_defaults(handler=cmd_export)
