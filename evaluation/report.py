"""Generated markdown reports of stored experiments, with PNG figures beside them.

A report holds, for the experiment's runs in the store:

- the experiment's scale first (runs per world for each entry, training episodes), and a plain
  warning when it is a small-scale run;
- outcome rates per planner/agent and world with Wilson 95 % intervals; why planner runs stopped
  short (their commonest reasons and the budget); the paper's Table 6 beside ours for entries
  that name a Table 6 row (``paper = "DQN-RS"``), each row labelled with whether it follows the
  paper's protocol (100 agents per world, Table 4 settings) — only those are read as agreement or
  disagreement;
- path length, optimality ratio (length / A* optimum), solve and setup time
  (:mod:`evaluation.timing`): mean and IQM with seeded bootstrap 95 % intervals, over the runs
  that reached the goal; no interval where it carries no information (n = 1, all values equal),
  no IQM below :data:`MIN_IQM_N` values, times with a unit that keeps three figures;
- for learned agents: episodes to converge, environment steps and training wall time; and,
  where the experiment trains the same agent with the traditional and a cumulative reward, the
  training-efficiency gain beside the paper's 30.8 %;
- figures: trap-rate bars with intervals, learning curves (mean ± std over agents), trajectories
  over each world;
- the experiment's config and the environment it ran on.

The report selects exactly the runs the experiment's stored config expands to (run keys), so
runs shared with other experiments are counted once and stale runs of an edited world are not.
"""
from __future__ import annotations

import math
import os
import re
import time
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from worldgen.errors import TrapbenchError, UnknownNameError

from . import figures
from .experiment import Entry, parse_experiment, run_key
from .stats import Interval, bootstrap_ci, iqm, wilson
from .store import Store, environment
from .timing import format_seconds, split_time

#: The paper's Table 6: trapped rate (%) of 100 agents per agent type, in Env1–Env4.
PAPER_TABLE6: dict[str, tuple[int, int, int, int]] = {
    "DQN": (16, 21, 24, 26), "DQN-RS": (0, 0, 0, 0),
    "DDPG": (39, 37, 42, 38), "DDPG-RS": (6, 8, 6, 8), "DDPG-RS-SD": (4, 3, 4, 4),
    "FRSVG": (11, 16, 14, 15), "FRSVG-RS": (2, 2, 4, 3), "FRSVG-RS-SD": (0, 0, 1, 0),
}
PAPER_TABLE6_WORLDS = ("env1", "env2", "env3", "env4")
PAPER_TABLE6_N = 100
#: The paper's claim (abstract, §V): training efficiency with the cumulative reward 30.8 % higher.
PAPER_EFFICIENCY_GAIN = 0.308
OUTCOMES = ("reached", "trapped", "crashed", "failed")
#: Fewest values an IQM is printed for: below it the IQM is one or two middle values, no new figure.
MIN_IQM_N = 4
#: Fewest runs per cell for the report not to call itself a small-scale run.
FULL_SCALE_N = 20


@dataclass
class Planned:
    entry: Entry
    world: str
    seed: int
    key: str | None          # None when the world never ran (no hash known)


def planned_runs(store: Store, name: str) -> tuple[Any, list[Planned]]:
    """The stored experiment's parsed config and every run it expands to, with its store key."""
    rec = store.experiment(name)
    if rec is None:
        raise UnknownNameError(f"no experiment {name!r} in {store.path}")
    exp = parse_experiment(rec["source"], rec["origin"] or name)
    skipped = {n.split(":", 1)[0] for n in rec["notes"]}
    exp.entries = [e for e in exp.entries if e.label not in skipped]
    exp.skipped = list(rec["notes"])
    hashes = dict(rec["world_hashes"])  # the world content each spec had when the experiment last ran
    out = []
    for e in exp.entries:
        for w in e.worlds:
            for s in e.seeds:
                out.append(Planned(e, w, s, run_key(e, w, hashes[w], s) if w in hashes else None))
    return exp, out


def experiment_run_keys(store: Store, name: str) -> list[str]:
    return [p.key for p in planned_runs(store, name)[1] if p.key]


def write_report(store: Store, name: str, out: str | os.PathLike[str]) -> Path:
    """Write ``out`` (markdown) and its figures under ``<out stem>_figures/``; returns the path."""
    out = Path(out)
    fig_dir = out.parent / f"{out.stem}_figures"
    exp, planned = planned_runs(store, name)
    keys = [p.key for p in planned if p.key]
    rows = {r["run_key"]: r for r in store.runs(keys)}
    entries = exp.entries
    worlds = sorted({p.world for p in planned}, key=figures._world_order)
    by: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    missing: Counter[str] = Counter()
    for p in planned:
        r = rows.get(p.key) if p.key else None
        if r is None:
            missing[p.entry.label] += 1
        else:
            by[(p.entry.label, p.world)].append(r)
    n_ok = sum(1 for r in rows.values() if r["status"] == "ok")
    n_err = len(rows) - n_ok

    L: list[str] = []
    L.append(f"# {exp.name}: {exp.description}" if exp.description else f"# {exp.name}")
    L.append("")
    L.append(f"Generated by `trapbench report` on {time.strftime('%Y-%m-%d %H:%M')} from `{store.path.name}`: "
             f"{n_ok} runs finished, {n_err} failed with an error, {sum(missing.values())} not run, "
             f"over {len(worlds)} worlds ({', '.join(worlds)}).")
    L.append("")
    _scale(L, entries, worlds, by)
    if exp.skipped:
        L.append("Skipped optional entries (not available in the installation that ran this): " +
                 "; ".join(exp.skipped) + ".")
        L.append("")
    if missing:
        L.append("Not (yet) run: " + ", ".join(f"{lab} ({n} runs)" for lab, n in missing.items()) +
                 ". Rerun the experiment to complete it.")
        L.append("")
    L.append("Outcomes are re-checked by the harness from each trajectory (`reached`: a collision-free "
             "trajectory ending in the goal cell). Rates: Wilson 95 % intervals. Means and IQMs: "
             "bootstrap 95 % intervals (2000 resamples, seeded).")
    L.append("")

    labels = [e.label for e in entries]
    _outcome_tables(L, labels, worlds, by)
    _short_reasons(L, entries, worlds, by)
    _paper_table6(L, entries, by)
    _rate_figure(L, labels, worlds, by, fig_dir, out.parent)
    _metric_tables(L, labels, worlds, by)
    agents = [e for e in entries if e.kind == "agent"]
    if agents:
        _training_tables(L, store, agents, worlds, by)
        _efficiency(L, agents, worlds, by)
        _curve_figures(L, store, agents, worlds, by, fig_dir, out.parent)
    _trajectory_figures(L, store, labels, worlds, by, fig_dir, out.parent)
    _errors(L, rows)
    _config_env(L, exp, rows)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(L) + "\n", encoding="utf-8")
    return out


# --------------------------------------------------------------------------------------------


def _ok(rs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rs if r["status"] == "ok"]


def _rate(rs: list[dict[str, Any]], outcome: str) -> Interval:
    ok = _ok(rs)
    return wilson(sum(1 for r in ok if r["outcome"] == outcome), len(ok))


def _pct(iv: Interval) -> str:
    return iv.fmt(100, 0, "%") if iv.n else "—"


def _outcome_tables(L: list[str], labels: list[str], worlds: list[str], by: Any) -> None:
    for oc in ("reached", "trapped"):
        L.append(f"## {oc.capitalize()} rate")
        L.append("")
        L.append("| planner / agent | " + " | ".join(worlds) + " |")
        L.append("|---|" + "---|" * len(worlds))
        for lab in labels:
            cells = []
            for w in worlds:
                rs = by.get((lab, w), [])
                iv = _rate(rs, oc)
                cells.append(f"{_pct(iv)} (n={iv.n})" if iv.n else "—")
            L.append(f"| {lab} | " + " | ".join(cells) + " |")
        L.append("")
    L.append("<details><summary>All outcome counts</summary>")
    L.append("")
    L.append("| planner / agent | world | runs | reached | trapped | crashed | failed | errors |")
    L.append("|---|---|---|---|---|---|---|---|")
    for lab in labels:
        for w in worlds:
            rs = by.get((lab, w), [])
            if not rs:
                continue
            ok = _ok(rs)
            c = Counter(r["outcome"] for r in ok)
            L.append(f"| {lab} | {w} | {len(rs)} | " + " | ".join(str(c.get(o, 0)) for o in OUTCOMES) +
                     f" | {len(rs) - len(ok)} |")
    L.append("")
    L.append("</details>")
    L.append("")


def _cell_sizes(e: Entry, worlds: list[str], by: Any) -> list[int]:
    return [len(_ok(by.get((e.label, w), []))) for w in worlds if by.get((e.label, w))]


def _episodes(e: Entry, worlds: list[str], by: Any) -> int | None:
    eps = [r["train_episodes"] for w in worlds for r in _ok(by.get((e.label, w), [])) if r.get("train_episodes")]
    return max(eps) if eps else None


def _scale(L: list[str], entries: list[Entry], worlds: list[str], by: Any) -> None:
    """State the experiment's scale first: runs per cell for each entry, episodes for agents."""
    parts = []
    smallest = None
    for e in entries:
        sizes = _cell_sizes(e, worlds, by)
        if not sizes:
            continue
        lo, hi = min(sizes), max(sizes)
        n = f"{lo}" if lo == hi else f"{lo}–{hi}"
        if e.kind == "agent":
            eps = _episodes(e, worlds, by)
            parts.append(f"{e.label} {n} agents" + (f" × {eps} episodes" if eps else ""))
        else:
            parts.append(f"{e.label} {n} seed{'s' if hi > 1 else ''}")
        if hi > 1:  # an entry run with one seed everywhere is a deterministic planner (A*, APF)
            smallest = lo if smallest is None else min(smallest, lo)
    if not parts:
        return
    L.append("**Scale** (runs per world): " + "; ".join(parts) + ".")
    L.append("")
    if smallest is not None and smallest < FULL_SCALE_N:
        L.append(f"**A small-scale run.** Some cells of a seeded planner or agent hold fewer than {FULL_SCALE_N} "
                 "runs, so their rates carry "
                 "wide intervals; read it as a check that every planner and agent runs end to end, not as "
                 "evidence for or against the paper. The comparison with the paper's figures is made only "
                 "for rows that follow the paper's protocol, and labelled where a row does not.")
        L.append("")


def _reason_kind(reason: str) -> str:
    """A reason with its numbers blanked, so runs stopped for the same cause group together."""
    return re.sub(r"-?\d+(\.\d+)?", "#", reason or "no reason recorded").strip()


def _budget_text(e: Entry) -> str:
    b = e.budget
    parts = ([f"{b.time_s:g} s"] if b.time_s is not None else []) + \
            ([f"{b.steps} steps (collision checks for OMPL)"] if b.steps is not None else [])
    return " and ".join(parts) or "the planner's default"


def _short_reasons(L: list[str], entries: list[Entry], worlds: list[str], by: Any) -> None:
    """Why runs did not reach the goal, per planner cell: the commonest reasons and the budget."""
    lines = []
    for e in entries:
        if e.kind != "planner":
            continue
        for w in worlds:
            short = [r for r in _ok(by.get((e.label, w), [])) if r["outcome"] != "reached"]
            if not short:
                continue
            kinds = Counter((r["outcome"], _reason_kind(r.get("reason") or "")) for r in short)
            said = "; ".join(f"{n} {oc}: {why}" for (oc, why), n in kinds.most_common(2))
            more = len(kinds) - 2
            lines.append(f"- {e.label} on {w} ({len(short)} of {len(_ok(by[(e.label, w)]))} runs, budget "
                         f"{_budget_text(e)}): {said}" + (f"; and {more} other reasons" if more > 0 else ""))
    if not lines:
        return
    L.append("## Why planner runs stopped short")
    L.append("")
    L.append("Numbers in the reasons are replaced by #. An OMPL approximate solution (the budget ran out before "
             "start and goal were joined) is `failed`, never `trapped`: `trapped` is a planner stopping on its own "
             "short of the goal (docs/planners.md, \"Outcomes\").")
    L.append("")
    L.extend(lines)
    L.append("")


def _follows_table6_protocol(e: Entry, by: Any) -> tuple[bool, str]:
    """Whether a row is run as the paper's Table 6 is: 100 agents per world, the Table 4 training
    settings (no override of the episode count). Returns the verdict and, when not, why."""
    sizes = [len(_ok(by.get((e.label, w), []))) for w in PAPER_TABLE6_WORLDS]
    why = []
    if min(sizes) == 0:
        why.append(f"not run on every one of {', '.join(PAPER_TABLE6_WORLDS)}")
    elif min(sizes) < PAPER_TABLE6_N:
        why.append(f"{min(sizes)} agents per world, not {PAPER_TABLE6_N}")
    if e.params.get("episodes") is not None:
        why.append(f"{e.params['episodes']} training episodes set by the experiment")
    return not why, ", ".join(why)


def _paper_table6(L: list[str], entries: list[Entry], by: Any) -> None:
    rows = [e for e in entries if e.paper]
    if not rows:
        return
    L.append("## Beside the paper's Table 6 (trapped rate, 100 agents per cell in the paper)")
    L.append("")
    L.append("| ours | paper row | protocol | " + " | ".join(f"{w} ours | {w} paper" for w in PAPER_TABLE6_WORLDS) + " |")
    L.append("|---|---|---|" + "---|---|" * len(PAPER_TABLE6_WORLDS))
    matching = 0
    for e in rows:
        paper = PAPER_TABLE6.get(e.paper)
        follows, why = _follows_table6_protocol(e, by)
        matching += follows
        protocol = "the paper's" if follows else f"**not the paper's** ({why})"
        cells = []
        for i, w in enumerate(PAPER_TABLE6_WORLDS):
            iv = _rate(by.get((e.label, w), []), "trapped")
            ours = f"{_pct(iv)} (n={iv.n})" if iv.n else "—"
            if paper is None:
                theirs = "—"
            else:
                piv = wilson(round(paper[i] * PAPER_TABLE6_N / 100), PAPER_TABLE6_N)
                theirs = f"{paper[i]}% [{100 * piv.lo:.0f}, {100 * piv.hi:.0f}]"
            cells += [ours, theirs]
        L.append(f"| {e.label} | {e.paper if paper else e.paper + ' (not in Table 6)'} | {protocol} | " +
                 " | ".join(cells) + " |")
    L.append("")
    L.append("The paper's intervals are Wilson intervals computed here from its percentages and n = 100. "
             "The paper's protocol: 100 independently trained agents per world with the Table 4 settings.")
    if matching:
        L.append("For rows that follow it, non-overlapping intervals mean the two results disagree beyond "
                 "sampling noise.")
    if matching < len(rows):
        L.append("Rows that do not follow it (fewer agents, shorter training) are shown for orientation only: "
                 "a difference there says nothing about the paper.")
    L.append("")


def _rel(path: Path, base: Path) -> str:
    return os.path.relpath(path, base).replace(os.sep, "/")


def _rate_figure(L: list[str], labels: list[str], worlds: list[str], by: Any, fig_dir: Path, base: Path) -> None:
    rates = {lab: {w: _rate(by[(lab, w)], "trapped") for w in worlds if by.get((lab, w))} for lab in labels}
    rates = {k: v for k, v in rates.items() if v}
    if not rates:
        return
    p = figures.rate_bars(rates, fig_dir / "trapped_rates.png", ylabel="trapped rate",
                          title="Trapped rate with Wilson 95 % intervals")
    L.append(f"![trapped rates]({_rel(p, base)})")
    L.append("")


def _metric(vals: list[float], stat: str, seconds: bool = False) -> str:
    """``value [lo, hi]`` where the interval informs; the bare value (with n) where it cannot.

    n = 1 or values all equal (one batch timing shared by a batch's agents): no interval. An IQM
    of fewer than :data:`MIN_IQM_N` values: "—" (it would only repeat the middle values).
    """
    a = [v for v in vals if v is not None and math.isfinite(v)]
    if not a:
        return "—"
    if stat == "iqm" and len(a) < MIN_IQM_N:
        return "—"
    fmt = format_seconds if seconds else (lambda x: f"{x:.3f}" if abs(x) < 10 else f"{x:.1f}")
    if len(a) == 1 or max(a) == min(a):
        return f"{fmt(a[0])} (n={len(a)}{', all equal' if len(a) > 1 else ''})"
    iv = bootstrap_ci(a, stat)
    return f"{fmt(iv.value)} [{fmt(iv.lo)}, {fmt(iv.hi)}]"


def _metric_tables(L: list[str], labels: list[str], worlds: list[str], by: Any) -> None:
    L.append("## Path quality and time (runs that reached the goal)")
    L.append("")
    L.append("| planner / agent | world | reached | length (m), mean | optimality ratio, mean | "
             "optimality ratio, IQM | solve time, mean | solve time, IQM | setup time, mean |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    none_reached = []
    for lab in labels:
        for w in worlds:
            if not by.get((lab, w)):
                continue
            ok = [r for r in _ok(by.get((lab, w), [])) if r["outcome"] == "reached"]
            if not ok:
                none_reached.append(f"{lab} on {w}")
                continue
            times = [split_time(r["time_s"], r.get("stats")) for r in ok if r["time_s"] is not None]
            solve, setup = [t[1] for t in times], [t[0] for t in times]
            L.append(f"| {lab} | {w} | {len(ok)} | {_metric([r['length_m'] for r in ok], 'mean')} | "
                     f"{_metric([r['optimality_ratio'] for r in ok], 'mean')} | "
                     f"{_metric([r['optimality_ratio'] for r in ok], 'iqm')} | "
                     f"{_metric(solve, 'mean', True)} | {_metric(solve, 'iqm', True)} | "
                     f"{_metric(setup, 'mean', True) if any(setup) else 'not separate'} |")
    L.append("")
    L.append("Optimality ratio = path length / the A* optimum on the 8-connected grid; continuous planners "
             "that cut across cells can score below 1. Solve time: the search (for an agent, the greedy "
             "rollout); setup time: building the world's collision geometry, which a process pays once per "
             "world and the harness takes out of the timed runs with an untimed warm-up call, so it is small "
             "here while `trapbench plan` (one cold call) shows it in full. Intervals: bootstrap 95 %, "
             f"absent where n = 1 or all values are equal; IQM shown from n = {MIN_IQM_N}.")
    if none_reached:
        L.append(f"Left out (no run reached the goal, so there is no path to measure): {', '.join(none_reached)}.")
    L.append("")


def _training_tables(L: list[str], store: Store, agents: list[Entry], worlds: list[str], by: Any) -> None:
    L.append("## Training")
    L.append("")
    L.append("| agent | world | agents | found the goal in training | training episodes at the goal | converged | "
             "episodes to converge, mean | IQM | env steps, mean | train wall time / agent |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for e in agents:
        for w in worlds:
            ok = _ok(by.get((e.label, w), []))
            if not ok:
                continue
            counts = store.success_counts(r["run_key"] for r in ok)
            found = sum(1 for r in ok if counts.get(r["run_key"], (0, 0))[0] > 0)
            at_goal, episodes = (sum(c[i] for c in counts.values()) for i in (0, 1))
            at_goal_s = f"{at_goal} of {episodes} ({100 * at_goal / episodes:.2f}%)" if episodes else "—"
            conv = [r["episodes_to_converge"] for r in ok if r["episodes_to_converge"] is not None]
            L.append(f"| {e.label} | {w} | {len(ok)} | {found}/{len(ok)} | {at_goal_s} | "
                     f"{_pct(wilson(len(conv), len(ok)))} | "
                     f"{_metric(conv, 'mean')} | {_metric(conv, 'iqm')} | "
                     f"{_metric([r['env_steps'] for r in ok], 'mean')} | "
                     f"{_metric([r['train_wall_s'] for r in ok], 'mean', True)} |")
    L.append("")
    L.append("Found the goal in training: agents with at least one training episode that ended at the goal "
             "(exploration included); an agent that never found it cannot have learned to reach it. "
             "Episodes to converge: the first episode after which the moving average of episode success "
             "reaches the agent config's threshold and stays there; means are over the agents that converged.")
    L.append("")


def _censored_episodes(rs: list[dict[str, Any]]) -> np.ndarray:
    """Episodes to converge, an agent that never converged counted at its full training budget."""
    return np.array([r["episodes_to_converge"] if r["episodes_to_converge"] is not None else
                     (r["train_episodes"] or np.nan) for r in rs], dtype=float)


def _efficiency(L: list[str], agents: list[Entry], worlds: list[str], by: Any) -> None:
    def rest(e: Entry) -> dict[str, Any]:
        """The entry's settings other than the reward model and its reading (what must match)."""
        return {k: v for k, v in e.params.items() if k not in ("reward", "reading")}

    pairs = []
    for a in agents:
        if str(a.params.get("reward", "")).startswith("traditional"):
            for b in agents:
                if b.name == a.name and str(b.params.get("reward", "")).startswith("cumulative") and \
                        rest(b) == rest(a):
                    pairs.append((a, b))
    if not pairs:
        return
    L.append("## Training efficiency: traditional versus cumulative reward")
    L.append("")
    L.append("The paper defines training efficiency by the number of episodes to converge during a cold start "
             "and reports it 30.8 % higher with the cumulative reward, on average. Here: E = mean episodes to "
             "converge (an agent that never converged counts at its full budget); *fewer episodes* = "
             "1 − E_cumulative / E_traditional, *efficiency gain* = E_traditional / E_cumulative − 1 "
             "(the two readings of the paper's percentage), with bootstrap 95 % intervals (agents resampled "
             "within each group). E is a lower bound wherever some agents did not "
             "converge; where one group never converged (E = its budget), the true difference is larger than "
             "shown.")
    L.append("")
    L.append("| traditional | cumulative | world | converged (trad. / cum.) | E traditional | E cumulative | "
             "fewer episodes | efficiency gain | paper |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for a, b in pairs:
        for w in worlds:
            oa, ob = _ok(by.get((a.label, w), [])), _ok(by.get((b.label, w), []))
            ta, tb = _censored_episodes(oa), _censored_episodes(ob)
            ta, tb = ta[np.isfinite(ta)], tb[np.isfinite(tb)]
            if not len(ta) or not len(tb):
                continue
            na = sum(r["episodes_to_converge"] is not None for r in oa)
            nb = sum(r["episodes_to_converge"] is not None for r in ob)
            conv = f"{na}/{len(oa)} / {nb}/{len(ob)}"
            if na == 0 and nb == 0:
                L.append(f"| {a.label} | {b.label} | {w} | {conv} | not measurable: no agent converged in "
                         f"either group within its budget | | | | {100 * PAPER_EFFICIENCY_GAIN:.1f}% |")
                continue
            ea, eb = ta.mean(), tb.mean()
            ra = rng.choice(ta, (2000, len(ta))).mean(axis=1)
            rb = rng.choice(tb, (2000, len(tb))).mean(axis=1)
            fewer = 1 - rb / ra
            gain = ra / rb - 1
            L.append(f"| {a.label} | {b.label} | {w} | {conv} | {ea:.1f} | {eb:.1f} | "
                     f"{100 * (1 - eb / ea):.1f}% [{100 * np.quantile(fewer, 0.025):.1f}, "
                     f"{100 * np.quantile(fewer, 0.975):.1f}] | {100 * (ea / eb - 1):.1f}% "
                     f"[{100 * np.quantile(gain, 0.025):.1f}, {100 * np.quantile(gain, 0.975):.1f}] | "
                     f"{100 * PAPER_EFFICIENCY_GAIN:.1f}% |")
    L.append("")


def _curve_figures(L: list[str], store: Store, agents: list[Entry], worlds: list[str], by: Any,
                   fig_dir: Path, base: Path) -> None:
    any_fig = False
    for w in worlds:
        keys = {e.label: [r["run_key"] for r in _ok(by.get((e.label, w), []))] for e in agents}
        allk = [k for ks in keys.values() for k in ks]
        if not allk:
            continue
        curves = store.curves(allk)
        ret: dict[str, np.ndarray] = {}
        suc: dict[str, np.ndarray] = {}
        for lab, ks in keys.items():
            cs = [curves[k] for k in ks if k in curves]
            if not cs:
                continue
            n = max(len(c["return"]) for c in cs)
            ret[lab] = np.array([np.pad(c["return"], (0, n - len(c["return"])), constant_values=np.nan) for c in cs])
            suc[lab] = np.array([np.pad(c["success"], (0, n - len(c["success"])), constant_values=np.nan) for c in cs])
        if not ret:
            continue
        if not any_fig:
            L.append("## Learning curves (mean ± one standard deviation over agents)")
            L.append("")
            any_fig = True
        p1 = figures.learning_curves(ret, fig_dir / f"curve_return_{_slug(w)}.png", ylabel="episode return",
                                     title=f"{w}: episode return")
        p2 = figures.learning_curves(suc, fig_dir / f"curve_success_{_slug(w)}.png",
                                     ylabel="success (moving average, 20 episodes)", title=f"{w}: success", smooth=20,
                                     ylim=(-0.02, 1.02))
        L.append(f"![{w} return]({_rel(p1, base)}) ![{w} success]({_rel(p2, base)})")
        L.append("")
    if any_fig:
        L.append("Episode return: the sum of an episode's step rewards under the row's reward model. With a "
                 "cumulative reward every step pays (the literal reading pays R(s') on each step), so the "
                 "return grows with the steps spent in well-paid cells and can climb while success stays at 0: "
                 "a rising return is not learning to reach the goal. Success: the share of training episodes "
                 "that ended at the goal (axis fixed to 0–1).")
        L.append("")


def _trajectory_figures(L: list[str], store: Store, labels: list[str], worlds: list[str], by: Any,
                        fig_dir: Path, base: Path) -> None:
    from .world_context import world_context

    shown = False
    for w in worlds:
        keys = {lab: [r["run_key"] for r in sorted(_ok(by.get((lab, w), [])), key=lambda r: r["seed"])[:3]]
                for lab in labels}
        allk = [k for ks in keys.values() for k in ks]
        if not allk:
            continue
        try:
            world = world_context(w).world
        except TrapbenchError:
            continue
        trajs = {r["run_key"]: r["trajectory"] for r in store.runs(allk, trajectories=True)}
        drawn = {lab: [trajs[k] for k in ks if k in trajs] for lab, ks in keys.items() if ks}
        if not shown:
            L.append("## Trajectories (the first three seeds of each planner / agent; × marks where each ends)")
            L.append("")
            shown = True
        p = figures.trajectories(world, drawn, fig_dir / f"trajectories_{_slug(w)}.png", title=w)
        L.append(f"![{w} trajectories]({_rel(p, base)})")
        L.append("")


def _errors(L: list[str], rows: dict[str, dict[str, Any]]) -> None:
    errs = [r for r in rows.values() if r["status"] != "ok"]
    if not errs:
        return
    L.append("## Runs that failed with an error")
    L.append("")
    seen: Counter[tuple[str, str, str]] = Counter()
    for r in errs:
        seen[(r["label"], r["world"], (r["error"] or "").strip().splitlines()[-1][:200])] += 1
    for (lab, w, msg), n in seen.items():
        L.append(f"- {lab} on {w} ({n} runs): `{msg}`")
    L.append("")


def _config_env(L: list[str], exp: Any, rows: dict[str, dict[str, Any]]) -> None:
    L.append("## Experiment config")
    L.append("")
    L.append(f"From {exp.path}:")
    L.append("")
    L.append("```toml")
    L.append(exp.source.rstrip())
    L.append("```")
    L.append("")
    L.append("## Environment")
    L.append("")
    vers = Counter(tuple(sorted((k, v) for k, v in r["versions"].items() if v)) for r in rows.values() if r["versions"])
    revs = Counter(r["git_rev"] for r in rows.values() if r["git_rev"])
    hosts = Counter(r["host"] for r in rows.values() if r["host"])
    env = environment()
    if vers:
        L.append("Runs were produced with: " + ", ".join(f"{k} {v}" for k, v in vers.most_common(1)[0][0]) +
                 (f" (and {len(vers) - 1} other version sets)" if len(vers) > 1 else "") + ".")
    if revs:
        L.append("")
        L.append("Git revision(s): " + ", ".join(f"`{r}` ({n} runs)" for r, n in revs.most_common(5)) + ".")
    if hosts:
        L.append("")
        L.append("Host(s): " + ", ".join(f"{h} ({n} runs)" for h, n in hosts.most_common(5)) + ".")
    L.append("")
    L.append(f"Report generated on {env['host']}: {env['cores']} cores ({env['cpu']}), {env['platform']}.")


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in s)[:60]
