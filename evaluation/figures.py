"""PNG figures of the generated reports (matplotlib, headless Agg backend).

- :func:`rate_bars`: outcome rates per planner and world with Wilson 95 % error bars.
- :func:`learning_curves`: mean ± one standard deviation over agents, per episode (paper Figs. 10–12).
- :func:`trajectories`: trajectories drawn over a world's occupancy grid (paper Figs. 7, 13, 14).
- :func:`sweep_lines`: reached rate against a swept world parameter, one line per row, one panel
  per combination of the other varying parameters, with the exact optimum's share as markers.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from worldgen.style import draw_endpoints  # noqa: E402
from worldgen.world import World  # noqa: E402

from .stats import Interval, mean_std_band  # noqa: E402

_COLOURS = plt.get_cmap("tab10").colors


def _save(fig: plt.Figure, path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return p


def rate_bars(rates: dict[str, dict[str, Interval]], path: str | os.PathLike[str], *, ylabel: str = "trapped rate",
              title: str = "") -> Path:
    """Grouped bars: ``rates[label][world]`` as percentages with their interval as error bars."""
    labels = list(rates)
    worlds = sorted({w for d in rates.values() for w in d}, key=_world_order)
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(worlds) * max(1, len(labels)) * 0.35 + 2), 3.6))
    width = 0.8 / max(1, len(labels))
    x = np.arange(len(worlds))
    for i, lab in enumerate(labels):
        vals, lo, hi = [], [], []
        for w in worlds:
            iv = rates[lab].get(w)
            if iv is None or iv.n == 0:
                vals.append(np.nan), lo.append(0.0), hi.append(0.0)
            else:
                vals.append(100 * iv.value), lo.append(100 * (iv.value - iv.lo)), hi.append(100 * (iv.hi - iv.value))
        ax.bar(x + (i - (len(labels) - 1) / 2) * width, vals, width, yerr=[lo, hi], capsize=2,
               label=lab, color=_COLOURS[i % len(_COLOURS)], error_kw={"elinewidth": 0.8})
    ax.set_xticks(x, worlds)
    ax.set_ylabel(f"{ylabel} (%)")
    ax.set_ylim(0, 105)
    ax.grid(axis="y", alpha=0.3)
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small", ncol=min(4, max(1, len(labels))), loc="upper left", bbox_to_anchor=(0, -0.12))
    return _save(fig, path)


def learning_curves(curves: dict[str, np.ndarray], path: str | os.PathLike[str], *, ylabel: str = "episode return",
                    title: str = "", smooth: int = 1, ylim: tuple[float, float] | None = None) -> Path:
    """``curves[label]`` is an (agents, episodes) array; draws the mean with a ± std band per label.

    ``ylim`` fixes the axis (a success share: 0–1, so a flat 0 is not drawn on a ±0.04 axis)."""
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for i, (lab, arr) in enumerate(curves.items()):
        a = np.asarray(arr, dtype=float)
        if a.ndim != 2 or a.size == 0:
            continue
        if smooth > 1:
            a = _moving_average(a, smooth)
        mean, std = mean_std_band(a)
        ep = np.arange(1, len(mean) + 1)
        c = _COLOURS[i % len(_COLOURS)]
        ax.plot(ep, mean, color=c, lw=1.3, label=f"{lab} (n={a.shape[0]})")
        ax.fill_between(ep, mean - std, mean + std, color=c, alpha=0.2, lw=0)
    ax.set_xlabel("episode")
    ax.set_ylabel(ylabel)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    ax.legend(fontsize="small")
    return _save(fig, path)


def _moving_average(a: np.ndarray, k: int) -> np.ndarray:
    """Trailing moving average along episodes (NaN-aware), same shape."""
    filled = np.nan_to_num(a, nan=0.0)
    ok = np.isfinite(a).astype(float)
    cs = np.cumsum(filled, axis=1)
    cn = np.cumsum(ok, axis=1)
    cs[:, k:] = cs[:, k:] - cs[:, :-k]
    cn[:, k:] = cn[:, k:] - cn[:, :-k]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cn > 0, cs / np.maximum(cn, 1), np.nan)


def trajectories(world: World, trajs: dict[str, Sequence[np.ndarray]], path: str | os.PathLike[str], *,
                 title: str = "") -> Path:
    """Each label's trajectories (metres, continuous frame) over the world's grid; start and goal in the
    shared style (:mod:`worldgen.style`: red disc, blue star, never clipped)."""
    h, w = world.shape
    cs = world.cell_size
    fig, ax = plt.subplots(figsize=(5.2, 5.2 * h / w if w else 5.2))
    ax.imshow(world.occ, cmap="Greys", vmin=0, vmax=1.6, extent=(0, w * cs, h * cs, 0), interpolation="nearest")
    for i, (lab, ts) in enumerate(trajs.items()):
        c = _COLOURS[i % len(_COLOURS)]
        for j, t in enumerate(ts):
            t = np.asarray(t, dtype=float).reshape(-1, 2)
            if len(t) == 0:
                continue
            ax.plot(t[:, 0], t[:, 1], color=c, lw=1.2, alpha=0.85, label=lab if j == 0 else None)
            ax.plot(t[-1, 0], t[-1, 1], marker="x", color=c, ms=5)
    sx, sy = world.cell_to_xy(world.start)
    gx, gy = world.cell_to_xy(world.goal)
    draw_endpoints(ax, (sx, sy), (gx, gy), 8)
    ax.set_xlim(0, w * cs)
    ax.set_ylim(h * cs, 0)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or world.name)
    ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, path)


def sweep_lines(levels: Sequence[object], panels: Sequence[str], rates: dict[str, list[list[Interval]]],
                optimum: dict[str, list[list[float]]], path: str | os.PathLike[str], *, xlabel: str,
                title: str = "") -> Path:
    """``rates[label][panel][level]``: reached rates (Wilson intervals as error bars) as lines against
    the level; ``optimum[label][panel][level]``: the share of a level's worlds where an exact optimum
    reaches, drawn as black markers (one marker shape per optimum). One subplot per panel."""
    n = max(1, len(panels))
    fig, axes = plt.subplots(1, n, figsize=(4.4 * n + 1.0, 3.8), sharey=True, squeeze=False)
    x = np.arange(len(levels), dtype=float)
    offsets = (np.arange(len(rates)) - (len(rates) - 1) / 2) * min(0.06, 0.5 / max(1, len(rates)))
    for j, ax in enumerate(axes[0]):
        for i, (lab, per_panel) in enumerate(rates.items()):
            ivs = per_panel[j]
            v = np.array([100 * iv.value if iv.n else np.nan for iv in ivs])
            lo = np.array([100 * (iv.value - iv.lo) if iv.n else 0.0 for iv in ivs])
            hi = np.array([100 * (iv.hi - iv.value) if iv.n else 0.0 for iv in ivs])
            ax.errorbar(x + offsets[i], v, yerr=[lo, hi], marker="o", ms=3.5, lw=1.3, capsize=2, elinewidth=0.7,
                        color=_COLOURS[i % len(_COLOURS)], label=lab if j == 0 else None)
        for k, (lab, per_panel) in enumerate(optimum.items()):
            ax.plot(x, 100 * np.asarray(per_panel[j], dtype=float), ls="none", marker="xs^vD"[k % 5], ms=8,
                    mew=1.6, mfc="none", color="black", label=lab if j == 0 else None)
        ax.set_xticks(x, [str(lv) for lv in levels])
        ax.set_xlabel(xlabel)
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        if len(panels) > 1:
            ax.set_title(panels[j], fontsize="medium")
    axes[0][0].set_ylabel("reached rate (%)")
    if title:
        fig.suptitle(title)
    fig.legend(fontsize="small", ncol=min(3, max(1, len(rates) + len(optimum))), loc="upper center",
               bbox_to_anchor=(0.5, 0.0))
    return _save(fig, path)


def _world_order(name: str) -> tuple[int, str]:
    order = {"fig13": 0, "env1": 1, "env2": 2, "env3": 3, "env4": 4}
    return (order.get(name, 99), name)
