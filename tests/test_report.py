"""Harness re-check and metrics, and the generated report (tables, paper figures, PNGs, config, environment)."""
from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import numpy as np

import eval_plugin
from evaluation.experiment import parse_experiment, validate
from evaluation.harness import WorldContext, first_collision, recheck, stall_index, world_context
from evaluation.report import _most_common, write_report
from evaluation.runner import run_experiment
from evaluation.store import Store
from worldgen.planning import Outcome, PlanResult, cells_to_trajectory


def _ctx(name: str) -> WorldContext:
    return world_context(name)


def test_recheck_overrides_false_claims() -> None:
    ctx = _ctx("evaltest-wall")
    w = ctx.world
    straight = np.array([w.cell_to_xy(w.start), w.cell_to_xy(w.goal)])
    assert first_collision(w, straight) == 0
    res = PlanResult("x", Outcome.REACHED, straight, 9.0, 0.0)
    assert recheck(ctx, res)[0] is Outcome.CRASHED
    # around the wall through the bottom row: valid and reached
    cells = [(r, 0) for r in range(10)] + [(9, c) for c in range(1, 10)] + [(r, 9) for r in range(8, -1, -1)]
    traj = cells_to_trajectory(w, cells)
    assert first_collision(w, traj) is None
    assert recheck(ctx, PlanResult("x", Outcome.TRAPPED, traj, 0.0, 0.0, cells))[0] is Outcome.REACHED
    # stops short: the planner's claim decides between trapped / failed / crashed
    short = traj[:5]
    assert recheck(ctx, PlanResult("x", Outcome.REACHED, short, 0.0, 0.0))[0] is Outcome.TRAPPED
    assert recheck(ctx, PlanResult("x", Outcome.FAILED, short, 0.0, 0.0))[0] is Outcome.FAILED
    assert recheck(ctx, PlanResult("x", Outcome.CRASHED, short, 0.0, 0.0))[0] is Outcome.CRASHED
    assert recheck(ctx, PlanResult("x", Outcome.REACHED, np.empty((0, 2)), 0.0, 0.0))[0] is Outcome.FAILED
    # a grid path that cuts a corner is a crash even though its centreline only touches the corner
    occ_ctx = _ctx("evaltest-open")
    assert recheck(occ_ctx, PlanResult("x", Outcome.REACHED, traj, 0.0, 0.0, [(0, 0), (2, 2)]))[0] is Outcome.CRASHED
    # optimum: the A* length around the wall
    assert ctx.optimum_m == ctx.field[w.start] * w.cell_size and np.isfinite(ctx.optimum_m)


def test_stall_index_hand_checked() -> None:
    ctx = _ctx("evaltest-open")
    w = ctx.world
    # 3 steps of progress, then 60 points oscillating between two cells: stall at the last gain
    cells = [(0, 0), (1, 1), (2, 2), (3, 3)] + [(3, 2), (3, 3)] * 30
    traj = cells_to_trajectory(w, cells)
    assert stall_index(w, ctx.field, traj, window=50) == 3
    assert stall_index(w, ctx.field, traj[:40], window=50) is None


REPORT_EXP = """
name = "rep"
description = "report test"
plugins = ["eval_plugin"]
worlds = ["evaltest-open", "evaltest-wall"]
[[planner]]
name = "evaltest-walk"
label = "walk"
seeds = 4
budget = { steps = 400 }
[[planner]]
name = "evaltest-line"
label = "line"
seeds = 1
[[agent]]
algo = "evaltest-toy"
label = "toy traditional"
paper = "DQN"
agents = 8
config = { reward = "traditional", episodes = 40 }
[[agent]]
algo = "evaltest-toy"
label = "toy cumulative"
paper = "DQN-RS"
agents = 8
config = { reward = "cumulative", reading = "literal", episodes = 40 }  # paired with traditional all the same
[[planner]]
name = "not-there-yet"
optional = true
"""


def test_report_has_every_section_and_figure(tmp_path: Path) -> None:
    store = Store(tmp_path / "r.db")
    run_experiment(validate(parse_experiment(REPORT_EXP, "rep.toml")), store, jobs=1, show_progress=False)
    out = write_report(store, "rep", tmp_path / "reports" / "rep.md")
    text = out.read_text()
    for needle in ("# rep: report test", "## Reached rate", "## Trapped rate", "Beside the paper's Table 6",
                   "16% [10, 24]", "## Path quality and time", "## Training", "## Training efficiency",
                   "30.8%", "## Learning curves", "## Trajectories", "## Experiment config", "```toml",
                   'name = "rep"', "## Environment", "cores", "not-there-yet: skipped"):
        assert needle in text, needle
    # the toy agents trapped exactly when seed % 4 == 3: 2 of 8 per world
    assert "| toy cumulative | 25% [7, 59] (n=8) | 25% [7, 59] (n=8) |" in text
    # training successes from the stored curves: the toy agent of seed s succeeds from episode conv(s) on
    convs = [int(np.random.default_rng(s).integers(10, 30)) for s in range(8)]
    at_goal = sum(40 - c for c in convs)
    assert f"| toy traditional | evaltest-open | 8 | 8/8 | {at_goal} of 320 ({100 * at_goal / 320:.2f}%) |" in text
    # cumulative converges in half the episodes of traditional for the same seeds
    eff = next(line for line in text.splitlines() if line.startswith("| toy traditional | toy cumulative | evaltest-open"))
    cols = [c.strip() for c in eff.strip("|").split("|")]
    assert cols[3] == "6/8 / 6/8"   # converged agents: the trapped ones (seed % 4 == 3) never do
    e_trad, e_cum, fewer = float(cols[4]), float(cols[5]), cols[6]
    assert e_cum < e_trad and abs(float(fewer.split("%")[0]) - 100 * (1 - e_cum / e_trad)) < 0.5
    figs = sorted(p.name for p in (tmp_path / "reports" / "rep_figures").iterdir())
    assert "trapped_rates.png" in figs and "trajectories_evaltest-wall.png" in figs
    assert "curve_return_evaltest-open.png" in figs and "curve_success_evaltest-open.png" in figs
    for f in figs:
        assert (tmp_path / "reports" / "rep_figures" / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"rep_figures/{f}" in text
    assert eval_plugin is not None
    # the scale first; the Table 6 rows labelled as not following the paper's protocol
    assert text.index("**Scale**") < text.index("## Reached rate")
    assert "walk 4 seeds" in text and "toy traditional 8 agents × 40 episodes" in text and "A small-scale run" in text
    assert "**not the paper's** (not run on every one of env1, env2, env3, env4, 40 training episodes" in text
    assert "for orientation only" in text and "disagree beyond sampling noise" not in text
    # no information-free intervals or zero times: n = 1 and all-equal values print bare, IQM needs n >= 4
    import re

    assert not re.search(r"(\d[\d.]*) \[\1, \1\]", text) and "0.000" not in text
    quality = text.split("## Path quality")[1].split("\n## ")[0]
    line_row = next(r for r in quality.splitlines() if r.startswith("| line | evaltest-open |"))
    assert "(n=1)" in line_row and "| — |" in line_row
    assert "solve time, mean" in text and "setup time, mean" in text


def test_efficiency_is_not_measurable_when_no_agent_converged(tmp_path: Path) -> None:
    never = REPORT_EXP.replace('name = "rep"', 'name = "never"').replace("agents = 8", "seeds = [3, 7, 11]")
    store = Store(tmp_path / "n.db")
    run_experiment(validate(parse_experiment(never, "never.toml")), store, jobs=1, show_progress=False)
    text = write_report(store, "never", tmp_path / "never.md").read_text()
    eff = next(line for line in text.splitlines() if line.startswith("| toy traditional | toy cumulative | evaltest-open"))
    assert "0/3 / 0/3" in eff and "not measurable: no agent converged" in eff


def test_report_counts_only_the_experiments_runs(tmp_path: Path) -> None:
    store = Store(tmp_path / "r.db")
    run_experiment(validate(parse_experiment(REPORT_EXP, "rep.toml")), store, jobs=1, show_progress=False)
    smaller = REPORT_EXP.replace('name = "rep"', 'name = "small"').replace("seeds = 4", "seeds = 2")
    summary = run_experiment(validate(parse_experiment(smaller, "small.toml")), store, jobs=1, show_progress=False)
    assert summary.done_runs == 0  # every run is shared with the first experiment
    text = write_report(store, "small", tmp_path / "small.md").read_text()
    assert "| walk | evaltest-open | 2 |" in text


def test_report_of_an_experiment_file_reads_the_store_without_registering(tmp_path: Path) -> None:
    """``trapbench report --config FILE``: the runs a file plans, found by run key in a store that
    never ran that file; the store is left as it was (read-only)."""
    from evaluation.cli.main import main

    store = Store(tmp_path / "r.db")
    run_experiment(validate(parse_experiment(REPORT_EXP, "rep.toml")), store, jobs=1, show_progress=False)
    store.close()
    smaller = REPORT_EXP.replace('name = "rep"', 'name = "small"').replace("seeds = 4", "seeds = 2")
    (tmp_path / "small.toml").write_text(smaller)
    before = (tmp_path / "r.db").read_bytes()
    out = tmp_path / "small.md"
    assert main(["report", "--db", str(tmp_path / "r.db"), "--config", str(tmp_path / "small.toml"), "-o", str(out)]) == 0
    text = out.read_text()
    assert "# small: report test" in text and "| walk | evaltest-open | 2 |" in text and "not run" in text
    assert "0 not run" in text
    assert (tmp_path / "r.db").read_bytes() == before
    with Store(tmp_path / "r.db", read_only=True) as s:
        assert [e["name"] for e in s.experiments()] == ["rep"]
    assert main(["report", "--db", str(tmp_path / "r.db"), "--config", str(tmp_path / "small.toml"),
                 "--experiment", "rep", "-o", str(tmp_path / "x.md")]) == 2


def test_a_named_setting_other_than_paper_is_not_the_papers_protocol() -> None:
    from evaluation.experiment import Entry
    from evaluation.report import PAPER_TABLE6_N, PAPER_TABLE6_WORLDS, _follows_table6_protocol
    from worldgen.planning import Budget

    runs = {w: [{"status": "ok"}] * PAPER_TABLE6_N for w in PAPER_TABLE6_WORLDS}
    paper = Entry("agent", "dqn", "DQN", {"reward": "cumulative"}, tuple(range(100)), Budget(), PAPER_TABLE6_WORLDS)
    by = {("DQN", w): r for w, r in runs.items()}
    assert _follows_table6_protocol(paper, by) == (True, "")
    comp = Entry("agent", "dqn", "DQN", {"reward": "cumulative", "settings": "competent"}, tuple(range(100)),
                 Budget(), PAPER_TABLE6_WORLDS)
    ok, why = _follows_table6_protocol(comp, by)
    assert not ok and "`competent` learned-agent setting" in why


def test_report_of_several_stores_equals_the_report_of_their_merge(tmp_path: Path) -> None:
    """``trapbench report --db A --db B --config FILE``: the runs of one experiment file split across
    two stores (one world each) give the report a single store holding all of them gives, bar the
    header naming the stores; the inputs are left as they were; a missing store is a clear error."""
    from evaluation.cli.main import main

    (tmp_path / "rep.toml").write_text(REPORT_EXP)
    for world in ("evaltest-open", "evaltest-wall"):
        part = REPORT_EXP.replace('name = "rep"', f'name = "{world}"').replace(
            'worlds = ["evaltest-open", "evaltest-wall"]', f'worlds = ["{world}"]')
        with Store(tmp_path / f"{world}.db") as s:
            run_experiment(validate(parse_experiment(part, f"{world}.toml")), s, jobs=1, show_progress=False)
        with Store(tmp_path / "all.db") as s:
            run_experiment(validate(parse_experiment(part, f"{world}.toml")), s, jobs=1, show_progress=False)
    before = (tmp_path / "evaltest-open.db").read_bytes()
    both = ["--db", str(tmp_path / "evaltest-open.db"), "--db", str(tmp_path / "evaltest-wall.db")]
    assert main(["report", *both, "--config", str(tmp_path / "rep.toml"), "-o", str(tmp_path / "two" / "rep.md")]) == 0
    assert main(["report", "--db", str(tmp_path / "all.db"), "--config", str(tmp_path / "rep.toml"),
                 "-o", str(tmp_path / "one" / "rep.md")]) == 0
    two, one = ((tmp_path / n / "rep.md").read_text().splitlines() for n in ("two", "one"))
    timeless = (lambda lines: [re.sub(r"[\d.]+ (µs|ms|s)\b", "T", x) for i, x in enumerate(lines) if i != 2])
    assert "from `evaltest-open.db` + `evaltest-wall.db`: " in two[2] and "from `all.db`: " in one[2]
    assert "0 not run" in two[2]
    assert timeless(two) == timeless(one)   # the runs were made twice: only their timings differ
    assert (tmp_path / "evaltest-open.db").read_bytes() == before
    assert main(["report", *both, "--db", str(tmp_path / "nope.db"), "--config", str(tmp_path / "rep.toml"),
                 "-o", str(tmp_path / "x.md")]) == 2
    assert not (tmp_path / "x.md").exists()


def test_provenance_lists_say_how_many_they_leave_out():
    revs = Counter({f"r{i}": 10 - i for i in range(7)})
    assert _most_common(revs, "`{}`", "revisions", k=5) == \
        "`r0` (10 runs), `r1` (9 runs), `r2` (8 runs), `r3` (7 runs), `r4` (6 runs) and 2 more revisions (9 runs)"
    assert _most_common(Counter({"vm": 3}), "{}", "hosts") == "vm (3 runs)"
