"""evaluation.diagnosis: the exact columns (optimum rescored by the harness, reach probability), the
positive control of a learned row, the one-line reading, and the report section."""
from __future__ import annotations

from pathlib import Path

import pytest

import eval_plugin
import numpy as np

from evaluation.diagnosis import (control_of, exact_columns, final_weights_reached, no_rs_sibling, reaches,
                                  reading_line, row_settings, shows_learning, training_rule_episodes)
from evaluation.experiment import parse_experiment, validate
from evaluation.report import write_report
from evaluation.runner import run_experiment
from evaluation.store import Store
from learned.rewards import RewardConfig
from worldgen.planning import Outcome


def test_exact_columns_rescored_by_the_harness():
    lit = exact_columns("fig13", RewardConfig(model="cumulative", reading="literal"))
    assert lit.outcome is lit.optimum.outcome is Outcome.TRAPPED
    pot = exact_columns("fig13", RewardConfig(model="cumulative", reading="potential"), "refuse", "HW", "random")
    assert pot.outcome is Outcome.REACHED and pot.optimum.moves == 32
    assert pot.reach.step_cap == 400 and pot.reach.probability == pytest.approx(0.154, abs=0.001)
    d = pot.to_json()
    assert d["optimum"]["outcome"] == "reached" and d["reach"]["start"] == "random"
    bare = exact_columns("fig13", RewardConfig(model="cumulative", reading="potential"), "refuse", "HW", "random",
                         reach=False)
    assert bare.reach is None and bare.to_json()["reach"] is None and bare.optimum.moves == 32


def test_reaches_is_half_or_more_and_learning_also_counts_beating_a_failing_control():
    assert reaches(50, 100) and not reaches(49, 100) and not reaches(0, 0)
    assert shows_learning(50, 100, None) and not shows_learning(49, 100, None)
    assert shows_learning(46, 100, (1, 100))        # one-sided Fisher p = 5e-16
    assert not shows_learning(3, 10, (1, 10))       # p = 0.29
    assert not shows_learning(0, 0, (1, 10))


def test_reading_rules_in_order():
    R, T = Outcome.REACHED, Outcome.TRAPPED
    assert reading_line(T, 5, 10, 0.1, 100, (9, 10), 0, 10).startswith("trap made by the reward")
    assert reading_line(R, 0, 10, 1e-13, 300, (9, 10), 0, 10).startswith("exploration")
    # without stored curves the probability decides: 1e-13 × 300 episodes is practically never
    assert reading_line(R, None, 10, 1e-13, 300, None, 0, 10).startswith("exploration")
    assert reading_line(R, None, 10, 0.02, 300, None, 0, 10).startswith("learning")
    assert reading_line(R, 10, 10, 0.02, 300, (2, 10), 0, 10).startswith("control fails")
    assert reading_line(R, 10, 10, 0.02, 300, (0, 10), 6, 4) == \
        "control fails (0/10 reached) but this reward learns: 6/10 reached, 4/10 trapped"
    # below half but far above a failing control (DDPG on env1: 46/100 against the control's 1/100)
    assert reading_line(R, 100, 100, None, 1000, (1, 100), 46, 47) == \
        "control fails (1/100 reached) but this reward learns: 46/100 reached (more than the control, " \
        "one-sided Fisher p = 5e-16), 47/100 trapped"
    assert reading_line(R, 10, 10, 0.02, 300, (1, 10), 3, 7).endswith("the setting does not learn, whatever the reward")
    # a no-RS row that learned is the RS rows' control even below half
    assert reading_line(R, 100, 100, None, 1000, (46, 100), 43, 46, control_learns=True) == \
        "learning: the optimum reaches and the goal is found, yet 46/100 trapped"
    assert reading_line(R, 10, 10, 0.02, 300, (8, 10), 3, 7) == \
        "learning: the optimum reaches and the goal is found, yet 7/10 trapped"
    assert reading_line(R, 10, 10, 0.02, 300, (8, 10), 10, 0) == "learns: 10/10 reached"
    assert reading_line(R, 10, 10, 0.02, 300, None, 10, 0).endswith("(no positive control in this experiment)")
    assert reading_line(R, 10, 10, 0.02, 300, None, 10, 0, control_pending=True).endswith(
        "(its positive control is not run yet)")
    # a continuous agent has no exploration probability: only its training curves say it never found the goal
    assert reading_line(R, 0, 10, None, 300, (9, 10), 0, 10) == "exploration: the goal was never found in training"
    assert reading_line(R, None, 10, None, 300, (9, 10), 0, 10).startswith("learning")


def test_continuous_rows_are_marked_so_their_exact_columns_read_as_the_grid_mdps():
    exp = validate(parse_experiment(EXP.replace('algo = "evaltest-toy"', 'algo = "ddpg"'), "diag.toml"))
    settings = {e.label: row_settings(e) for e in exp.entries if e.kind == "agent"}
    assert settings["toy"].continuous and settings["toy"].start == "random"   # the cpu preset's exploring starts
    assert not any(settings[k].continuous for k in settings if k != "toy")


EXP = """
name = "diag"
description = "diagnosis section test"
worlds = ["evaltest-open"]
[[agent]]
algo = "qlearning"
label = "q traditional"
agents = 2
config = { reward = "traditional", episodes = 30, crash = "refuse", step_cap = "HW" }
[[agent]]
algo = "qlearning"
label = "q literal"
agents = 2
config = { reward = "cumulative", reading = "literal", episodes = 30, crash = "refuse", step_cap = "HW" }
[[agent]]
algo = "qlearning"
label = "q potential, crash ends"
agents = 2
config = { reward = "cumulative", reading = "potential", episodes = 30 }
[[agent]]
algo = "qlearning"
label = "q traditional, best kept"
agents = 2
config = { reward = "traditional", episodes = 30, crash = "refuse", step_cap = "HW", eval_every = 5, keep = "best" }
[[agent]]
algo = "evaltest-toy"
label = "toy"
agents = 2
config = { reward = "traditional", episodes = 10 }
"""


def test_control_is_the_same_learner_and_settings_with_the_traditional_reward():
    exp = validate(parse_experiment(EXP, "diag.toml"))
    entries = [e for e in exp.entries if e.kind == "agent"]
    settings = {e.label: row_settings(e) for e in entries}
    trad, lit, pot, best, toy = entries
    assert settings["q traditional, best kept"].keep == "best" and settings["q traditional"].keep == "final"
    assert settings["toy"] is None                       # not a grid-MDP backend: no exact columns
    assert settings["q literal"].crash == "refuse" and settings["q literal"].step_cap == "HW"
    assert control_of(lit, settings, entries) is trad
    assert control_of(trad, settings, entries) is trad   # a traditional row is its own control
    assert control_of(pot, settings, entries) is None    # crash mode and cap differ


def test_report_section(tmp_path: Path):
    store = Store(tmp_path / "d.db")
    run_experiment(validate(parse_experiment(EXP, "diag.toml")), store, jobs=1, show_progress=False)
    text = write_report(store, "diag", tmp_path / "diag.md").read_text()
    assert "## What the trapped agents are evidence of" in text
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
            for line in text.split("## What the trapped agents are evidence of")[1].splitlines()
            if line.startswith("| q ")}
    assert set(rows) == {"q traditional", "q literal", "q potential, crash ends", "q traditional, best kept"}
    lit = rows["q literal"]
    assert lit[7].startswith("trapped") and lit[10].startswith("trap made by the reward")
    assert lit[6].endswith("/2") and rows["q traditional"][6] == "this row"
    assert rows["q potential, crash ends"][6] == "—" and rows["q potential, crash ends"][7].startswith("reached")
    # kept weights, and the final weights' greedy outcome where a greedy curve was stored
    assert lit[4] == "final" and lit[5] == "—"
    best = rows["q traditional, best kept"]
    runs = [r for r in store.runs() if r["label"] == "q traditional, best kept"]
    last = [c["greedy"][-1] for c in store.curves(r["run_key"] for r in runs).values()]
    assert best[4] == "best" and best[5] == f"{int(np.sum(np.asarray(last) == 1.0))}/2"
    assert eval_plugin is not None


class _Curves:
    def __init__(self, curves):
        self._c = curves

    def curves(self, keys):
        return {k: self._c[k] for k in keys if k in self._c}


def test_final_weights_reached_reads_the_last_greedy_evaluation():
    nan = np.nan
    store = _Curves({"a": {"greedy": np.array([nan, 1.0, nan, 0.0])},     # reached once, not at the end
                     "b": {"greedy": np.array([nan, 0.0, nan, 1.0])},     # reaches at the end
                     "c": {"greedy": np.array([1.0, nan, nan, nan])},     # no evaluation after the last episode
                     "d": {"success": np.array([1.0, 1.0])}})             # no greedy curve
    assert final_weights_reached(store, [{"run_key": k} for k in "abcd"]) == (1, 2)
    assert final_weights_reached(store, [{"run_key": "c"}, {"run_key": "d"}]) is None


def test_training_rule_episodes_from_the_stored_success_curve():
    # 5 failures then 25 successes: the 20-episode average first reaches 0.8 over episodes 2..21
    # (16 successes of 20) and stays there, so the agent converged at episode 21
    store = _Curves({"a": {"success": np.r_[np.zeros(5), np.ones(25)]},
                     "b": {"success": np.r_[np.ones(25), np.zeros(5)]}})   # falls off at the end: never
    assert training_rule_episodes(store, [{"run_key": "a"}, {"run_key": "b"}, {"run_key": "x"}], 20, 0.8) == \
        [21, None, None]


RS_EXP = """
name = "diag-rs"
description = "the no-RS row as the RS rows' control"
worlds = ["evaltest-open"]
[[agent]]
algo = "qlearning"
label = "q traditional"
agents = 2
config = { reward = "traditional", episodes = 5, crash = "refuse", step_cap = "HW" }
[[agent]]
algo = "qlearning"
label = "q potential"
agents = 2
config = { reward = "cumulative", reading = "potential", goal_phi = "map", episodes = 5, crash = "refuse", step_cap = "HW" }
[[agent]]
algo = "qlearning"
label = "q potential, hard RS"
agents = 2
config = { reward = "cumulative", reading = "potential", goal_phi = "map", rs = "hard", episodes = 5, crash = "refuse", step_cap = "HW" }
[[agent]]
algo = "qlearning"
label = "q potential, 6 episodes"
agents = 2
config = { reward = "cumulative", reading = "potential", goal_phi = "map", rs = "hard", episodes = 6, crash = "refuse", step_cap = "HW" }
"""


def test_where_the_traditional_control_fails_the_no_rs_row_is_the_rs_rows_control(tmp_path: Path):
    exp = validate(parse_experiment(RS_EXP, "diag-rs.toml"))
    entries = [e for e in exp.entries if e.kind == "agent"]
    settings = {e.label: row_settings(e) for e in entries}
    trad, pot, hard, other = entries
    assert no_rs_sibling(hard, settings, entries) is pot and no_rs_sibling(pot, settings, entries) is pot
    assert no_rs_sibling(trad, settings, entries) is None and no_rs_sibling(other, settings, entries) is None
    store = Store(tmp_path / "d.db")
    run_experiment(exp, store, jobs=1, show_progress=False)

    def table(outcomes: dict[str, str]) -> dict[str, list[str]]:
        with store.conn:
            for label, outcome in outcomes.items():
                store.conn.execute("UPDATE runs SET outcome = ? WHERE label = ?", (outcome, label))
        text = write_report(store, "diag-rs", tmp_path / "d.md").read_text()
        return {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
                for line in text.split("## What the trapped agents are evidence of")[1].splitlines()
                if line.startswith("| q ")}

    rows = table({"q traditional": "trapped", "q potential": "reached", "q potential, hard RS": "trapped",
                  "q potential, 6 episodes": "trapped"})
    assert rows["q potential, hard RS"][6] == "2/2 (no-RS row)"
    assert rows["q potential, hard RS"][10].startswith("learning: the optimum reaches")
    assert rows["q potential"][6] == "0/2" and "but this reward learns: 2/2 reached" in rows["q potential"][10]
    assert rows["q potential, 6 episodes"][6] == "—"    # other settings: neither control applies
    assert rows["q potential, 6 episodes"][10].endswith("(no positive control in this experiment)")
    rows = table({"q traditional": "reached"})           # a control that reaches stays the control
    assert rows["q potential, hard RS"][6] == "2/2" and rows["q potential, hard RS"][10].startswith("learning")
    rows = table({"q traditional": "trapped", "q potential": "trapped"})   # neither learns
    assert rows["q potential, hard RS"][6] == "0/2" and rows["q potential, hard RS"][10].startswith("control fails")
