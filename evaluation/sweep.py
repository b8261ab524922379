"""Experiments whose worlds sweep one ``trap:`` generator parameter: detection and the report section.

A *sweep* is a set of ``trap:`` worlds whose generator parameters (``metadata["params"]``, as
:func:`worldgen.generators.trap_world` records them) differ in one parameter, the *level*, besides
the seed, which only repeats a level. It is detected from the world specs when exactly one
parameter varies, or named by the experiment's ``sweep = "depth"`` key; with the key, any other
parameter that varies too splits the sweep into *panels* (for example the start position,
``start_inside = 0 | 1``), one per combination of their values.

:func:`sweep_section` puts one table and ONE figure in a report: each row's reached rate (all
seeds of a level pooled, Wilson 95 % intervals) against the level, one line per row, and, for the
learned rows, the exact optimum's outcome under the row's reward at each level (the share of the
level's worlds where it reaches), computed by :func:`evaluation.diagnosis.exact_columns`.
"""
from __future__ import annotations

import os
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from worldgen.errors import ParameterError
from worldgen.generators import TrapParams
from worldgen.planning import Outcome
from worldgen.registry import load_world

from .stats import Interval, wilson

#: The parameters a sweep can run over (every recorded trap: parameter except the seed).
SWEEP_KEYS: tuple[str, ...] = tuple(k for k in TrapParams.KEYS if k != "seed")
#: At most this many panels (combinations of the other varying parameters) in one figure.
MAX_PANELS = 6
#: A row "fails" at a level where fewer than this share of its runs reached the goal.
FAILS_BELOW = 0.5

Panel = tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class Sweep:
    """The swept parameter, its sorted levels, the panels, and each world's (panel, level)."""

    key: str
    levels: tuple[Any, ...]
    panels: tuple[Panel, ...]
    where: dict[str, tuple[Panel, Any]]

    def worlds_at(self, panel: Panel, level: Any) -> list[str]:
        return [w for w, pl in self.where.items() if pl == (panel, level)]


def panel_title(panel: Panel) -> str:
    return ", ".join(f"{k}={v}" for k, v in panel) or "all worlds"


def detect_sweep(worlds: list[str], key: str | None = None) -> Sweep | None:
    """The sweep ``worlds`` make, or None when they make none (``key`` None: exactly one parameter
    besides the seed must vary). With ``key`` given, raises :class:`ParameterError` when the worlds
    are not ``trap:`` worlds, do not vary ``key``, or need more than :data:`MAX_PANELS` panels."""
    if key is not None and key not in SWEEP_KEYS:
        raise ParameterError(f"sweep = {key!r}: not a trap: parameter ({', '.join(SWEEP_KEYS)})")
    if key is None and not all(w.strip().startswith("trap:") for w in worlds):
        return None  # without the key, only trap: specs are loaded (a named world may be a large map)
    params: dict[str, dict[str, Any]] = {}
    for w in worlds:
        meta = load_world(w).metadata
        if meta.get("generator") != "trap":
            if key is None:
                return None
            raise ParameterError(f"sweep = {key!r}: world {w!r} is not a trap: world")
        params[w] = meta["params"]
    if not params:
        return None
    varying = [k for k in SWEEP_KEYS if len({p.get(k) for p in params.values()}) > 1]
    if key is None:
        if len(varying) != 1:
            return None
        key = varying[0]
    elif key not in varying:
        values = sorted({str(p.get(key)) for p in params.values()})
        raise ParameterError(f"sweep = {key!r}: every world has {key}={values[0]}, so nothing is swept")
    others = [k for k in varying if k != key]
    where = {w: (tuple((k, p.get(k)) for k in others), p.get(key)) for w, p in params.items()}
    panels = tuple(sorted({pl[0] for pl in where.values()}, key=str))
    if len(panels) > MAX_PANELS:
        raise ParameterError(f"sweep = {key!r}: the other varying parameters ({', '.join(others)}) make "
                             f"{len(panels)} panels; at most {MAX_PANELS}")
    return Sweep(key, tuple(sorted({pl[1] for pl in where.values()})), panels, where)


def _pooled(by: Any, label: str, worlds: list[str]) -> Interval:
    ok = [r for w in worlds for r in by.get((label, w), []) if r["status"] == "ok"]
    return wilson(sum(r["outcome"] == "reached" for r in ok), len(ok))


def fails_from(rates: list[Interval], levels: tuple[Any, ...]) -> Any | None:
    """The lowest level from which the row's reached rate stays below :data:`FAILS_BELOW` at every
    measured higher level (None: it never fails so, or nothing was measured)."""
    first = None
    for lvl, iv in zip(levels, rates):
        if not iv.n:
            continue
        if iv.value < FAILS_BELOW:
            first = lvl if first is None else first
        else:
            first = None
    return first


def optimum_share(sweep: Sweep, panel: Panel, level: Any, settings: Any) -> tuple[int, int]:
    """How many of the level's worlds the exact optimum of a learned row's reward reaches, of how many."""
    from .diagnosis import exact_columns

    ws = sweep.worlds_at(panel, level)
    hits = sum(exact_columns(w, settings.reward, settings.crash, settings.step_cap, settings.start,
                             reach=False).outcome
               is Outcome.REACHED for w in ws)
    return hits, len(ws)


def sweep_section(L: list[str], exp: Any, entries: list[Any], worlds: list[str], by: Any, fig_dir: Path,
                  base: Path) -> Sweep | None:
    """Append "Reached rate against <key>" (a table and one figure) when ``worlds`` make a sweep."""
    from . import figures
    from .diagnosis import row_settings

    sweep = detect_sweep(worlds, getattr(exp, "sweep", None))
    if sweep is None:
        return None
    run = [e for e in entries if any(by.get((e.label, w)) for w in worlds)]
    rates = {(e.label, pn): [_pooled(by, e.label, sweep.worlds_at(pn, lv)) for lv in sweep.levels]
             for e in run for pn in sweep.panels}
    # learned rows sharing a reward (and crash mode, step cap, start mode) share one exact optimum
    optima: dict[tuple[Any, ...], list[str]] = defaultdict(list)
    settings_of: dict[tuple[Any, ...], Any] = {}
    for e in run:
        s = row_settings(e) if e.kind == "agent" else None
        if s is not None:
            k = (s.reward, s.crash, repr(s.step_cap), s.start)
            optima[k].append(e.label)
            settings_of[k] = s
    opt = {(k, pn): [optimum_share(sweep, pn, lv, settings_of[k]) for lv in sweep.levels]
           for k in optima for pn in sweep.panels}

    L.append(f"## Reached rate against {sweep.key}")
    L.append("")
    L.append(f"The worlds sweep the trap: parameter `{sweep.key}` over {', '.join(map(str, sweep.levels))}"
             + (f", in {len(sweep.panels)} panels ({'; '.join(panel_title(p) for p in sweep.panels)})"
                if len(sweep.panels) > 1 else "")
             + "; every other parameter is fixed, and the seeds of a level (different layouts of the same "
               "difficulty) are pooled: a rate is reached runs / runs over all of them, with its Wilson 95 % "
               f"interval. *Fails from*: the lowest level from which the rate stays below {100 * FAILS_BELOW:.0f} %. "
               "*Exact optimum*: of the level's worlds, how many the optimal policy of the learned rows' reward "
               "(value iteration on the grid MDP under the row's crash mode and step cap, its greedy path scored "
               "like an agent's) reaches; where it does not, the reward itself makes the trap.")
    L.append("")
    for pn in sweep.panels:
        if len(sweep.panels) > 1:
            L.append(f"**{panel_title(pn)}**")
            L.append("")
        L.append("| row | " + " | ".join(f"{sweep.key}={lv}" for lv in sweep.levels) + " | fails from |")
        L.append("|---|" + "---|" * (len(sweep.levels) + 1))
        for e in run:
            ivs = rates[(e.label, pn)]
            cells = [f"{iv.fmt(100, 0, '%')} (n={iv.n})" if iv.n else "—" for iv in ivs]
            ff = fails_from(ivs, sweep.levels)
            L.append(f"| {e.label} | " + " | ".join(cells) + f" | {'—' if ff is None else ff} |")
        for k, labs in optima.items():
            cells = [f"{h}/{n} worlds reach" for h, n in opt[(k, pn)]]
            L.append(f"| exact optimum ({', '.join(labs)}) | " + " | ".join(cells) + " | |")
        L.append("")
    series = {(e.label, pn): rates[(e.label, pn)] for e in run for pn in sweep.panels}
    opt_series = {(f"exact optimum ({', '.join(labs)})", pn): [h / n if n else float("nan") for h, n in opt[(k, pn)]]
                  for k, labs in optima.items() for pn in sweep.panels}
    p = figures.sweep_lines(sweep.levels, [panel_title(pn) for pn in sweep.panels],
                            {lab: [series[(lab, pn)] for pn in sweep.panels] for lab in [e.label for e in run]},
                            {lab: [opt_series[(lab, pn)] for pn in sweep.panels]
                             for lab in dict.fromkeys(lab for lab, _ in opt_series)},
                            fig_dir / f"sweep_{sweep.key}.png", xlabel=sweep.key,
                            title=f"Reached rate against {sweep.key} (Wilson 95 % intervals)")
    L.append(f"![reached rate against {sweep.key}]({os.path.relpath(p, base).replace(os.sep, '/')})")
    L.append("")
    return sweep
