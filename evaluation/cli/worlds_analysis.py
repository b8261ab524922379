"""``trapbench worlds segment | reward``: region segmentation and reward maps of a world.

``segment`` shows the regions (side N, stride N - 1), their 4λ clockwise border parts coloured by
global node, the cells whose region-segmentation multiplier is 0 (hatched red), start, goal and the
border-part route, plus, for up to 100 regions, every connectivity table C(i, j, k); ``--json``
prints the schema of issue 3 (``regions``, ``connectivity``, ``multiplier``, ``route``). ``reward``
draws the value of arriving in each cell as a heat map or prints it as JSON (key ``reward``).
N and λ default to the world's ``metadata["segmentation"]`` when it has one, else the paper's
N = 6, λ = 2 (:class:`worldgen.segmentation.SegmentationParams`).
"""
from __future__ import annotations

import argparse
import math
import textwrap
from pathlib import Path
from typing import get_args

import numpy as np

from learned.rewards import GoalPhi, Model, Reading, RewardConfig, build_grid_reward
from worldgen.errors import ParameterError
from worldgen.registry import resolve
from worldgen.segmentation import Segmentation, SegmentationParams, segment
from worldgen.style import draw_endpoints, endpoint_handles
from worldgen.world import World

from .outputs import check_output_file
from .console import console, print_json


def register(wsub: argparse._SubParsersAction) -> None:
    p = wsub.add_parser("segment", help="region segmentation (Algorithm 1): regions, border parts, connectivity, route")
    p.add_argument("world", metavar="WORLD", help="world name, e.g. fig13, env1, trap:seed=3")
    p.add_argument("--region", type=int, default=None, metavar="N", help="region side N (default: the world's, else 6)")
    p.add_argument("--parts", type=int, default=None, metavar="L", help="parts per side λ (default: the world's, else 2)")
    p.add_argument("--nodes", choices=("paper", "components"), default=None,
                   help="border-graph nodes: paper (Algorithm 1: a part is one node, the default) or components "
                        "(each part split into its pieces connected inside the region)")
    p.add_argument("-o", "--output", type=Path, default=None, metavar="PNG", help="draw the segmentation to this PNG")
    p.add_argument("--no-route", action="store_true", help="do not draw the border-part route")
    p.add_argument("--json", action="store_true", help="print regions, connectivity, multiplier and route as JSON")
    p.set_defaults(handler=cmd_segment)

    r = wsub.add_parser("reward", help="reward map (value of arriving in each cell) as a heat map or JSON")
    r.add_argument("world", metavar="WORLD", help="world name, e.g. fig13, env1, trap:seed=3")
    add_reward_options(r, reading_help="per-step reading (the map is R(s'); other readings show the potential Φ)")
    r.add_argument("-o", "--output", type=Path, default=None, metavar="PNG", help="draw the heat map to this PNG")
    r.add_argument("--json", action="store_true", help="print the map as JSON (key 'reward', H x W, null if not finite)")
    r.set_defaults(handler=cmd_reward)


def add_reward_options(p: argparse.ArgumentParser, reading_help: str = "per-step reading of eq. (8)") -> None:
    """The reward-model options (:class:`learned.rewards.RewardConfig`), shared by the commands
    that take a reward; :func:`reward_config_from_args` reads them back."""
    d = RewardConfig()
    p.add_argument("--model", choices=get_args(Model), required=True,
                   help="reward model: traditional (crash and reach only) or the paper's cumulative map, eq. (8)")
    p.add_argument("--reading", choices=get_args(Reading), default="literal", help=reading_help)
    p.add_argument("--goal-phi", choices=get_args(GoalPhi), default=None,
                   help="the goal's potential (potential/increment readings; default: the reading's own)")
    p.add_argument("--rs", choices=("none", "hard", "soft"), default="none", help="region segmentation decision")
    p.add_argument("--C", dest="C", type=float, default=d.C, help=f"reward constant C ≤ R_reach/2 (default {d.C})")
    p.add_argument("--l", dest="l", type=int, default=d.l, help=f"safety range l: (2l+1)² square (default {d.l})")
    p.add_argument("--omega", type=float, default=d.omega, help=f"soft decision ω in (0, 1) (default {d.omega})")
    p.add_argument("--rho", type=float, default=d.rho, help=f"soft decision ρ in (0, 1) (default {d.rho})")
    p.add_argument("--r-reach", type=float, default=d.r_reach, help=f"R_reach (default {d.r_reach})")
    p.add_argument("--r-crash", type=float, default=d.r_crash, help=f"R_crash (default {d.r_crash})")
    p.add_argument("--d-floor", type=float, default=d.d_floor, help=f"distance floor in cells (default {d.d_floor})")
    p.add_argument("--region", type=int, default=None, metavar="N", help="RS region side (default: the world's, else 6)")
    p.add_argument("--parts", type=int, default=None, metavar="L", help="RS parts per side (default: the world's, else 2)")


def reward_config_from_args(args: argparse.Namespace, world: World, **extra: object) -> RewardConfig:
    """The RewardConfig of :func:`add_reward_options`' options (N and λ default to the world's);
    ``extra`` sets further fields (e.g. ``gamma``, ``rs_reading``)."""
    seg = SegmentationParams.from_metadata(world.metadata, args.region, args.parts)
    return RewardConfig(model=args.model, reading=args.reading, goal_phi=args.goal_phi, rs=args.rs,
                        r_reach=args.r_reach, r_crash=args.r_crash, C=args.C, l=args.l, d_floor=args.d_floor,
                        omega=args.omega, rho=args.rho, region=seg.region, parts=seg.parts, **extra)


def _prepare_output(path: Path) -> Path:
    if path.suffix.lower() != ".png":
        raise ParameterError(f"-o {path}: the picture is written as PNG; give a .png file name")
    return check_output_file(path)


def _save(fig, path: Path) -> None:
    try:
        fig.savefig(path, dpi=110, bbox_inches="tight")
    except OSError as exc:
        raise ParameterError(f"-o {path}: cannot write: {exc.strerror or exc}") from None


# ------------------------------------------------------------------------------------ segment

def cmd_segment(args: argparse.Namespace) -> int:
    world = resolve(args.world).world
    params = SegmentationParams.from_metadata(world.metadata, args.region, args.parts, args.nodes)
    seg = segment(world.occ, params, goal=world.goal)
    if args.output is not None:
        path = _prepare_output(args.output)
        draw_segmentation(world, seg, path, route=not args.no_route)
    if args.json:
        print_json(seg.to_json(world.start, world.goal))
        return 0
    route = seg.route(world.start, world.goal)
    m = seg.multiplier(world.goal)
    zero = int(np.count_nonzero((m == 0) & ~world.occ))
    pieces = f" ({seg.num_nodes} pieces)" if params.nodes == "components" else ""
    console.print(f"{world.name}: N={params.region}, λ={params.parts}, nodes={params.nodes}: {seg.num_regions} regions "
                  f"({seg.grid_shape[0]}x{seg.grid_shape[1]}), {seg.num_parts} border parts{pieces}, "
                  f"{zero} free cells with multiplier 0", markup=False)
    console.print("route: " + ("none" if route is None else f"{len(route)} nodes {route if len(route) <= 30 else ''}"),
                  markup=False)
    if args.output is not None:
        console.print(f"wrote {args.output}", markup=False)
    return 0


def _node_colours(n: int) -> np.ndarray:
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    return np.array([cmap(i % 20)[:3] for i in range(max(n, 1))])


def draw_segmentation(world: World, seg: Segmentation, path: Path, route: bool = True) -> None:
    """Draw regions, border parts by node, multiplier-0 cells, start/goal, route and C tables."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle
    from matplotlib.collections import PatchCollection
    from matplotlib.lines import Line2D

    H, W = world.shape
    occ = world.occ
    m = seg.multiplier(world.goal)
    small = seg.num_regions <= 100
    img = np.ones((H, W, 3))
    # Border parts coloured by node (corner cells on two nodes take the later one); under
    # components a split part's free cells are coloured by piece, its obstacle cells by part.
    colours = _node_colours(max(seg.num_nodes, seg.num_parts))
    node_map = np.full((H, W), -1, dtype=np.int64)
    for ci, pat in enumerate(seg._patterns):
        regs = np.flatnonzero(seg._class == ci)
        rr = seg._r0[regs][:, None] + pat.order_uv[None, :, 0]
        cc = seg._c0[regs][:, None] + pat.order_uv[None, :, 1]
        node_map[rr, cc] = seg.node_of[regs][:, pat.order_k]
    if seg.params.nodes == "components":
        for n in range(seg.num_nodes):
            cells = seg.node_cells(n)
            node_map[cells[:, 0], cells[:, 1]] = n
    on_border = node_map >= 0
    img[on_border] = 0.45 * colours[node_map[on_border]] + 0.55
    zero = (m == 0) & ~occ
    img[zero] = 0.55 * img[zero] + 0.45 * np.array([0.95, 0.25, 0.2])
    img[occ] = 0.0
    img[occ & on_border] = 0.25 * colours[node_map[occ & on_border]]

    if small:
        fig, (ax, axc) = plt.subplots(1, 2, figsize=(14, 7), gridspec_kw={"width_ratios": [1, 1]})
    else:
        fig, ax = plt.subplots(figsize=(9, 9))
    ax.imshow(img, extent=(0, W, H, 0), interpolation="nearest")
    if H * W <= 128 * 128:
        rc = np.argwhere(zero)
        ax.add_collection(PatchCollection([Rectangle((c, r), 1, 1) for r, c in rc], facecolor="none",
                                          edgecolor=(0.8, 0.1, 0.1), hatch="///", linewidth=0))
    # Region outlines through the centres of their perimeter cells (shared rows/columns coincide).
    s = seg.params.region - 1
    Rr, Rc = seg.grid_shape
    hrows = sorted({a * s for a in range(Rr)} | {H - 1})
    vcols = sorted({b * s for b in range(Rc)} | {W - 1})
    lw = 1.2 if small else 0.3
    for r in hrows:
        ax.plot([0.5, W - 0.5], [r + 0.5, r + 0.5], color=(0.15, 0.3, 0.8), linewidth=lw, alpha=0.8)
    for c in vcols:
        ax.plot([c + 0.5, c + 0.5], [0.5, H - 0.5], color=(0.15, 0.3, 0.8), linewidth=lw, alpha=0.8)
    if small:
        for reg in seg.regions:
            ax.text((reg.cols[0] + reg.cols[1]) / 2, (reg.rows[0] + reg.rows[1]) / 2, f"{reg.id}{reg.config}",
                    ha="center", va="center", fontsize=7, color=(0.15, 0.3, 0.8), alpha=0.7)
    rt = seg.route(world.start, world.goal)
    (sr, sc), (gr, gc) = world.start, world.goal
    if route and rt:
        pts = [(sc + 0.5, sr + 0.5)]
        for n in rt:
            cells = seg.node_cells(n)
            pts.append((cells[:, 1].mean() + 0.5, cells[:, 0].mean() + 0.5))
        pts.append((gc + 0.5, gr + 0.5))
        p = np.array(pts)
        ax.plot(p[:, 0], p[:, 1], "-o", color=(0.0, 0.6, 0.1), linewidth=2 if small else 1, markersize=4 if small else 1.5)
    ms = 10 if small else 6
    draw_endpoints(ax, (sc + 0.5, sr + 0.5), (gc + 0.5, gr + 0.5), ms, label=False)
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.set_title(f"{world.name}: N={seg.params.region}, λ={seg.params.parts}, nodes={seg.params.nodes}, "
                 f"{seg.num_regions} regions, route {'none' if rt is None else f'{len(rt)} nodes'}", fontsize=10)
    handles = [Patch(facecolor=(0.95, 0.55, 0.5), edgecolor=(0.8, 0.1, 0.1), hatch="///", label="multiplier 0"),
               Line2D([], [], color=(0.15, 0.3, 0.8), label="region borders (shared)"),
               Patch(facecolor=0.45 * colours[0] + 0.55,
                     label="border pieces (colour = node)" if seg.params.nodes == "components"
                     else "border parts (colour = node)"),
               *endpoint_handles()]
    if route and rt:
        handles.append(Line2D([], [], color=(0.0, 0.6, 0.1), marker="o", label="border-part route"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=3, fontsize=8, frameon=False)
    if small:
        nb = 4 * seg.params.parts
        mosaic = np.full((Rr * (nb + 1) - 1, Rc * (nb + 1) - 1), np.nan)
        for i in range(seg.num_regions):
            a, b = divmod(i, Rc)
            mosaic[a * (nb + 1):a * (nb + 1) + nb, b * (nb + 1):b * (nb + 1) + nb] = seg.table[i]
        from matplotlib.colors import ListedColormap

        cmap = ListedColormap([(0.95, 0.3, 0.25), (0.3, 0.7, 0.35)])
        cmap = cmap.with_extremes(bad=(1, 1, 1))
        axc.imshow(np.ma.masked_invalid(mosaic), cmap=cmap, vmin=0, vmax=1, interpolation="nearest")
        for i in range(seg.num_regions):
            a, b = divmod(i, Rc)
            axc.text(b * (nb + 1) + nb / 2 - 0.5, a * (nb + 1) - 0.7, str(i), ha="center", va="bottom", fontsize=6)
        axc.set_xticks([])
        axc.set_yticks([])
        axc.set_title(f"C(i, j, k) per region i (row j, column k; borders 1..{nb} clockwise); green 1, red 0", fontsize=10, pad=14)
    _save(fig, path)
    plt.close(fig)


# ------------------------------------------------------------------------------------- reward

def cmd_reward(args: argparse.Namespace) -> int:
    world = resolve(args.world).world
    cfg = reward_config_from_args(args, world)
    gr = build_grid_reward(world, cfg)
    values = gr.phi if cfg.reading != "literal" else gr.arrive
    if args.output is not None:
        path = _prepare_output(args.output)
        draw_reward(world, values, cfg, path)
    if args.json:
        out = [[(float(v) if math.isfinite(v) else None) for v in row] for row in values.tolist()]
        print_json({"model": cfg.model, "reading": cfg.reading, "rs": cfg.rs, "reward": out})
        return 0
    free = ~world.occ
    console.print(f"{world.name}: {cfg.model} reward ({cfg.reading}, rs={cfg.rs}): free cells from "
                  f"{values[free].min():.4g} to {values[free].max():.4g}; goal {values[world.goal]:.4g}", markup=False)
    note = reward_caption(world, values, cfg)
    if note:
        console.print(f"note: {note}", markup=False)
    if args.output is not None:
        console.print(f"wrote {args.output}", markup=False)
    return 0


def reward_caption(world: World, values: np.ndarray, cfg: RewardConfig) -> str | None:
    """What the map shows that a reader would not expect: free cells that pay more than the goal."""
    free = ~world.occ & np.isfinite(values)
    free[world.goal] = False
    if not free.any() or cfg.reading == "potential":
        return None
    best, goal = float(values[free].max()), float(values[world.goal])
    if best <= goal:
        return None
    return (f"free cells pay up to {best:.4g}, more than the goal's {goal:.4g}: eq. (8) C/(d·D) beside the goal "
            f"exceeds R_reach, so the reward itself can make an agent hover (docs/rewards.md)"
            + ("; RS keeps a pocket bright wherever its region's exit toward the goal is connected" if cfg.rs != "none"
               else ""))


def draw_reward(world: World, values: np.ndarray, cfg: RewardConfig, path: Path) -> None:
    """Heat map of the reward of arriving in each cell (obstacles grey), with a colour bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    H, W = world.shape
    fig, ax = plt.subplots(figsize=(8, 7))
    data = np.ma.masked_where(world.occ, values)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad=(0.35, 0.35, 0.35))
    im = ax.imshow(data, extent=(0, W, H, 0), cmap=cmap, interpolation="nearest")
    fig.colorbar(im, ax=ax, label="potential Φ(s)" if cfg.reading != "literal" else "reward of arriving R(s')")
    (sr, sc), (gr, gc) = world.start, world.goal
    draw_endpoints(ax, (sc + 0.5, sr + 0.5), (gc + 0.5, gr + 0.5), 9)
    ax.legend(handles=endpoint_handles(), loc="upper left", bbox_to_anchor=(0.0, -0.06), ncol=2, fontsize=8,
              frameon=False)
    extra = f", rs={cfg.rs} (N={cfg.region}, λ={cfg.parts})" if cfg.rs != "none" else ""
    ax.set_title(f"{world.name}: {cfg.model} reward, {cfg.reading}{extra}; C={cfg.C:g}, l={cfg.l}", fontsize=10)
    caption = reward_caption(world, values, cfg)
    if caption:
        fig.text(0.02, 0.01, textwrap.fill(caption, 110), fontsize=8, va="bottom")
        fig.subplots_adjust(bottom=0.14)
    _save(fig, path)
    plt.close(fig)
