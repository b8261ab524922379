"""What a learned row's trap rate is evidence of: the exact columns beside every learned row.

For a world and a learned row's settings (reward configuration, crash mode, step cap, start mode):

- the exact optimum's outcome under the row's reward (:func:`learned.optimum.solve`), its greedy
  path rescored by the harness (:func:`evaluation.harness.recheck`) exactly as a trained agent's;
- the exact probability that the ε = 1 behaviour finds the goal in one training episode
  (:func:`learned.reach.reach_probability`).

Both are cached per process: a report asks for the same (world, settings) many times.
:func:`evidence_section` puts them in a report beside each grid-MDP learned row, with the row's
positive control (the same learner and agent settings with the traditional reward, when the
experiment has it), how many agents found the goal in training, which weights the row's outcome
is of and how many agents the final weights bring to the goal (:func:`final_weights_reached`),
and a one-line reading.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from learned.optimum import Optimum, solve
from learned.reach import Reach, reach_probability
from learned.rewards import RewardConfig
from worldgen.errors import TrapbenchError
from worldgen.planning import Outcome, PlanResult, cells_to_trajectory, trajectory_length

from .harness import recheck, world_context


@dataclass(frozen=True)
class ExactColumns:
    """The optimum (outcome as the harness scores it, the solver's result) and the reach probability
    (None where it was not asked for: a continuous agent's exploration is not the grid's walk)."""

    world: str
    outcome: Outcome
    optimum: Optimum
    reach: Reach | None

    def to_json(self) -> dict[str, Any]:
        opt = self.optimum.summary()
        opt["outcome"] = self.outcome.value
        opt["astar_cells"] = opt["astar_cells"] if math.isfinite(opt["astar_cells"]) else None
        opt["path"] = [[int(r), int(c)] for r, c in self.optimum.path]
        return {"world": self.world, "optimum": opt, "reach": None if self.reach is None else self.reach.summary()}


def harness_outcome(spec: str, opt: Optimum) -> Outcome:
    """The optimum's greedy rollout scored by the harness like a trained agent's rollout."""
    ctx = world_context(spec)
    cells = [(int(r), int(c)) for r, c in opt.path]
    traj = cells_to_trajectory(ctx.world, cells)
    reason = {"trapped": "greedy policy revisits a state or hits the step cap",
              "crashed": "greedy policy moves into an obstacle or off the map"}.get(opt.outcome.value, "")
    result = PlanResult("optimum", opt.outcome, traj, trajectory_length(traj), 0.0, cells,
                        {"reason": reason} if reason else {})
    return recheck(ctx, result)[0]


@functools.lru_cache(maxsize=256)
def _optimum(spec: str, reward: RewardConfig, crash: str, step_cap: Any) -> tuple[Outcome, Optimum]:
    opt = solve(world_context(spec).world, reward, crash=crash, step_cap=step_cap)
    return harness_outcome(spec, opt), opt


@functools.lru_cache(maxsize=256)
def _reach(spec: str, crash: str, step_cap: Any, start: str) -> Reach:
    return reach_probability(world_context(spec).world, crash=crash, step_cap=step_cap, start=start)


def exact_columns(spec: str, reward: RewardConfig, crash: str = "end", step_cap: Any = None,
                  start: str = "fixed", *, reach: bool = True) -> ExactColumns:
    """The exact optimum of ``spec`` under these settings and (``reach``) the random walk's reach
    probability; each is cached on its own, so a caller without ``reach`` shares the others' optimum."""
    outcome, opt = _optimum(spec, reward, crash, step_cap)
    return ExactColumns(spec, outcome, opt, _reach(spec, crash, step_cap, start) if reach else None)


# --------------------------------------------------------------------------------------------
# the report section


#: A control "reaches" when at least this share of its agents reached the goal greedily.
CONTROL_REACHES = 0.5
#: Below that share, a row still shows that its setting learns when it reached significantly more
#: often than the failing control: one-sided Fisher exact test, p below this.
BEATS_CONTROL_P = 0.05


def reaches(reached: int, n: int) -> bool:
    """Whether ``reached`` of ``n`` agents is "reaches" in the readings: at least ``CONTROL_REACHES``."""
    return n > 0 and reached >= CONTROL_REACHES * n


def beats_control(reached: int, n: int, control: tuple[int, int] | None) -> float | None:
    """The one-sided Fisher exact p that a row with ``reached`` of ``n`` reached more often than
    ``control`` (reached, runs), or None without a control."""
    if control is None or not control[1] or not n:
        return None
    from scipy.stats import fisher_exact

    table = [[reached, n - reached], [control[0], control[1] - control[0]]]
    return float(fisher_exact(table, alternative="greater").pvalue)


def shows_learning(reached: int, n: int, control: tuple[int, int] | None) -> bool:
    """Whether a row's reached count shows that its setting learns: at least ``CONTROL_REACHES`` of
    its agents reached, or significantly more than its (failing) traditional control's did."""
    if reaches(reached, n):
        return True
    p = beats_control(reached, n, control)
    return p is not None and p < BEATS_CONTROL_P


@dataclass(frozen=True)
class RowSettings:
    """What the exact columns of a learned entry need: its reward, crash mode, step cap, start mode,
    episodes, and the agent settings a positive control must share (everything but the reward)."""

    reward: RewardConfig
    crash: str
    step_cap: Any
    start: str
    episodes: int
    agent: tuple[tuple[str, str], ...]
    keep: str = "final"
    converge: tuple[str, int, float] = ("training", 20, 0.8)   # rule, window, threshold
    continuous: bool = False   # a continuous-world agent (DDPG, FRSVG): the exact columns are the grid MDP's


def row_settings(entry: Any) -> RowSettings | None:
    """The settings of a learned ``[[agent]]`` entry, as its backend reads them (``split``: the grid
    agents' backends); None when it is not a grid-MDP agent or its backend is not installed."""
    from dataclasses import fields

    from learned.ddpg.config import ActorCriticConfig

    from .harness import _backend

    try:
        split = getattr(_backend(entry.name), "split", None)
        if split is None:
            return None
        agent, reward = split(dict(entry.params))
    except TrapbenchError:
        return None
    if not isinstance(reward, RewardConfig) or not all(hasattr(agent, k) for k in ("crash", "step_cap", "episodes")):
        return None
    key = tuple((f.name, repr(getattr(agent, f.name))) for f in fields(agent))
    return RowSettings(reward, agent.crash, agent.step_cap, getattr(agent, "start", "fixed"), int(agent.episodes),
                       (("algo", entry.name), *key), getattr(agent, "keep", "final"),
                       (getattr(agent, "converge_on", "training"), int(getattr(agent, "converge_window", 20)),
                        float(getattr(agent, "converge_threshold", 0.8))), isinstance(agent, ActorCriticConfig))


def training_rule_episodes(store: Any, runs: list[dict[str, Any]], window: int, threshold: float) -> list[int | None]:
    """Episodes to converge of each run on its stored training-success curve
    (:func:`learned.metrics.episodes_to_converge`: the moving average over ``window`` episodes reaches
    ``threshold`` and stays there), None where it never does or no curve is stored — whatever rule
    the run's own config used, so rows trained under the greedy rule compare with the others."""
    from learned.metrics import episodes_to_converge

    curves = store.curves(r["run_key"] for r in runs)
    out: list[int | None] = []
    for r in runs:
        c = curves.get(r["run_key"])
        e = -1 if c is None else int(episodes_to_converge(c["success"], window, threshold)[0])
        out.append(None if e < 0 else e)
    return out


def final_weights_reached(store: Any, runs: list[dict[str, Any]]) -> tuple[int, int] | None:
    """(agents whose greedy rollout after their last training episode reached the goal, agents with
    such an evaluation), read from the stored ``greedy`` curves; None when no run has one.

    Under ``keep = best`` a run's outcome is that of the first snapshot that reached the goal
    greedily, and that evaluation is the same deterministic rollout from the world's start as the
    scored one, so the stored outcome counts agents that reached at *any* evaluation; this counts
    those whose final weights still do (the paper's agents are their final weights)."""
    curves = store.curves(r["run_key"] for r in runs)
    last = [c["greedy"][-1] for c in curves.values() if "greedy" in c and len(c["greedy"])]
    last = [v for v in last if not np.isnan(v)]
    return (int(sum(v > 0.5 for v in last)), len(last)) if last else None


def control_of(entry: Any, settings: dict[str, RowSettings | None], entries: list[Any]) -> Any | None:
    """The positive control of ``entry``: an entry of the same learner and agent settings with the
    traditional reward (the entry itself when it is one), or None."""
    mine = settings.get(entry.label)
    if mine is None:
        return None
    for e in [entry, *entries]:
        s = settings.get(e.label)
        if s is not None and s.reward.model == "traditional" and s.agent == mine.agent:
            return e
    return None


def no_rs_sibling(entry: Any, settings: dict[str, RowSettings | None], entries: list[Any]) -> Any | None:
    """The same learner, settings and cumulative reward as ``entry`` without region segmentation (the
    entry itself when it has none), or None: the RS rows' control where the traditional one fails."""
    mine = settings.get(entry.label)
    if mine is None or mine.reward.model != "cumulative":
        return None
    want = replace(mine.reward, rs="none", rs_reading="markov")
    for e in [entry, *entries]:
        s = settings.get(e.label)
        if s is not None and s.reward == want and s.agent == mine.agent:
            return e
    return None


def reading_line(optimum: Outcome, found: int | None, n: int, p: float | None, episodes: int,
                 control: tuple[int, int] | None, reached: int, trapped: int, control_pending: bool = False,
                 control_learns: bool | None = None) -> str:
    """The one-line reading of a learned row (:func:`evidence_section` gives the rules); ``p`` is
    None for a continuous agent, whose exploration the grid's ε = 1 walk does not describe.
    ``control_learns``: whether ``control`` shows that the setting learns (default: it reached at
    least ``CONTROL_REACHES`` of the time; True for a no-RS row that beat the traditional control)."""
    if optimum is not Outcome.REACHED:
        return f"trap made by the reward: its exact optimum is {optimum.value}"
    never = found == 0 if found is not None else p is not None and p * episodes < 0.05
    if never:
        if p is None:
            return "exploration: the goal was never found in training"
        return (f"exploration: the goal was never found in training (ε = 1 finds it once in {1 / p:.2g} episodes)"
                if p > 0 else "exploration: the goal cannot be found (probability 0)")
    if control_learns is None and control is not None and control[1]:
        control_learns = reaches(*control)
    if control is not None and control[1] and not control_learns:
        head = f"control fails ({control[0]}/{control[1]} reached)"
        if reaches(reached, n):
            return f"{head} but this reward learns: {reached}/{n} reached, {trapped}/{n} trapped"
        beat = beats_control(reached, n, control)
        if beat is not None and beat < BEATS_CONTROL_P:
            return (f"{head} but this reward learns: {reached}/{n} reached (more than the control, one-sided "
                    f"Fisher p = {beat:.1g}), {trapped}/{n} trapped")
        return f"{head}: the setting does not learn, whatever the reward"
    tail = "" if control is not None else (" (its positive control is not run yet)" if control_pending
                                           else " (no positive control in this experiment)")
    if trapped:
        return f"learning: the optimum reaches and the goal is found, yet {trapped}/{n} trapped{tail}"
    return f"learns: {reached}/{n} reached{tail}"


def evidence_section(L: list[str], store: Any, agents: list[Any], worlds: list[str], by: Any) -> None:
    """Append "What the trapped agents are evidence of" for the grid-MDP learned rows of a report."""
    settings = {e.label: row_settings(e) for e in agents}
    rows = [e for e in agents if settings[e.label] is not None]
    if not rows:
        return
    L.append("## What the trapped agents are evidence of")
    L.append("")
    L.append("A trap rate measures learning only where the row's reward, maximised exactly, reaches the goal, "
             "where exploration finds the goal, and where the same learner with the traditional reward at the "
             "same settings (the positive control) reaches. Beside every learned row: the control's reached "
             "count, the outcome of the exact optimum under the row's reward (value iteration on the grid MDP, "
             "its greedy path scored like an agent's; docs/optimum.md), the exact probability that the ε = 1 "
             "random walk finds the goal in one training episode under the row's crash mode, step cap and "
             "start mode, and how many agents ended at least one training episode at the goal. "
             "*Kept*: which weights the row's outcome is of — `final` (the weights after the last episode, as "
             "the paper's agents) or `best` (SB3 EvalCallback's rule: the first snapshot that reached the goal "
             "greedily during training). A `best` row's outcome is scored by the same deterministic rollout from "
             "the world's start as the evaluations that chose the snapshot, so its *reached* counts the agents "
             "that reached at any evaluation; *final weights reached* counts those whose greedy rollout after "
             "the last training episode still reached (from the stored greedy curve; — where there is none).")
    L.append("")
    L.append("| agent | world | reached | trapped | kept | final weights reached | control reached | exact optimum | "
             "ε = 1 reach / episode | found the goal in training | reading |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")

    def ok(label: str, w: str) -> list[dict[str, Any]]:
        return [r for r in by.get((label, w), []) if r["status"] == "ok"]

    def reached_of(label: str, w: str) -> tuple[int, int] | None:
        runs = ok(label, w)
        return (sum(r["outcome"] == "reached" for r in runs), len(runs)) if runs else None

    for e in rows:
        s = settings[e.label]
        ctrl = control_of(e, settings, agents)
        for w in worlds:
            rs = ok(e.label, w)
            if not rs:
                continue
            n = len(rs)
            reached = sum(r["outcome"] == "reached" for r in rs)
            trapped = sum(r["outcome"] == "trapped" for r in rs)
            control, ctrl_s = None, "—"
            if ctrl is not None:
                control = reached_of(ctrl.label, w)
                if control is not None:
                    ctrl_s = "this row" if ctrl is e else f"{control[0]}/{control[1]}"
                else:
                    ctrl_s = "not run yet"
            ref = no_rs_sibling(e, settings, agents)
            control_learns = None
            if ref is not None and ref is not e and (control is None or not reaches(*control)):
                got = reached_of(ref.label, w)
                if got is not None and shows_learning(got[0], got[1], control):
                    control, ctrl_s, control_learns = got, f"{got[0]}/{got[1]} (no-RS row)", True
            cols = exact_columns(w, s.reward, s.crash, s.step_cap, s.start, reach=not s.continuous)
            counts = store.success_counts(r["run_key"] for r in rs)
            found = sum(1 for r in rs if counts.get(r["run_key"], (0, 0))[0] > 0) if counts else None
            opt = cols.optimum
            opt_s = f"{cols.outcome.value} ({opt.moves} moves{', grid MDP' if s.continuous else ''})"
            p = None if cols.reach is None else cols.reach.probability
            p_s = "— (continuous)" if p is None else f"{p:.2g}"
            found_s = "—" if found is None else f"{found}/{n}"
            fin = final_weights_reached(store, rs)
            fin_s = "—" if fin is None else f"{fin[0]}/{fin[1]}"
            line = reading_line(cols.outcome, found, n, p, s.episodes, control, reached, trapped,
                                control_pending=ctrl is not None, control_learns=control_learns)
            if s.keep == "best" and fin is not None and fin[0] < fin[1]:
                line += f"; by the final weights {fin[1] - fin[0]}/{fin[1]} do not reach"
            L.append(f"| {e.label} | {w} | {reached}/{n} | {trapped}/{n} | {s.keep} | {fin_s} | {ctrl_s} | {opt_s} | "
                     f"{p_s} | {found_s} | {line} |")
    L.append("")
    L.append(f"Readings, in this order: *trap made by the reward* when the exact optimum does not reach; "
             f"*exploration* when no agent ever ended a training episode at the goal (without stored curves: when "
             f"the ε = 1 walk would find it fewer than 0.05 times over the row's episodes); *control fails* when "
             f"fewer than {100 * CONTROL_REACHES:.0f} % of the control's agents reached (*but this reward learns* when "
             f"the row itself reaches that often, or significantly more often than the control: one-sided Fisher "
             f"exact test, p < {BEATS_CONTROL_P:g}); otherwise *learning* (trapped agents although the optimum "
             f"reaches and the goal was found) or *learns*. Where the traditional control fails but the same "
             f"learner's cumulative row without RS learns by that rule, that row is the "
             f"RS rows' control (marked *no-RS row*): a learner shown to learn at these settings, so their trap "
             f"rates compare RS against none rather than measure a setting that does not learn.")
    L.append("")
    if any(settings[e.label].continuous for e in rows):
        L.append("For the continuous-world agents (DDPG, FRSVG) the exact optimum is the grid MDP's (8-connected "
                 "moves between cell centres under the same reward, crash mode and step cap): a proxy for whether "
                 "the reward itself makes a trap, not the continuous optimum. No exploration probability is given "
                 "for them: their exploration (Gaussian action noise, exploring starts) is not the grid's ε = 1 "
                 "walk, so whether training found the goal is read from their stored training curves.")
        L.append("")
