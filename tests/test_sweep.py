"""evaluation.sweep: detecting a sweep of one trap: parameter, the `sweep` key, and the report section."""
from __future__ import annotations

from pathlib import Path

import pytest

import eval_plugin
from evaluation.diagnosis import exact_columns, row_settings
from evaluation.experiment import parse_experiment, validate
from evaluation.report import write_report
from evaluation.runner import run_experiment
from evaluation.stats import Interval
from evaluation.store import Store
from evaluation.sweep import detect_sweep, fails_from
from worldgen.errors import FileFormatError, ParameterError
from worldgen.planning import Outcome


def spec(depth: int, seed: int, inside: int = 0, opening: int = 2) -> str:
    return f"trap:size=10,traps=1,walls=0,depth={depth},opening={opening},start_inside={inside},seed={seed}"


def test_detected_when_exactly_one_parameter_varies() -> None:
    worlds = [spec(d, s) for d in (3, 1) for s in (0, 1)]
    sw = detect_sweep(worlds)
    assert sw is not None and sw.key == "depth" and sw.levels == (1, 3) and sw.panels == ((),)
    assert sorted(sw.worlds_at((), 1)) == [spec(1, 0), spec(1, 1)]
    # seeds alone are no sweep; two varying parameters need the key; named worlds are none
    assert detect_sweep([spec(1, 0), spec(1, 1)]) is None
    assert detect_sweep([spec(1, 0), spec(3, 0, opening=1)]) is None
    assert detect_sweep(["fig13", spec(1, 0)]) is None


def test_the_key_picks_the_level_and_the_rest_make_panels() -> None:
    worlds = [spec(d, 0, i) for d in (1, 3) for i in (0, 1)]
    assert detect_sweep(worlds) is None
    sw = detect_sweep(worlds, "depth")
    assert sw.levels == (1, 3) and sw.panels == ((("start_inside", 0),), (("start_inside", 1),))
    assert sw.worlds_at((("start_inside", 1),), 3) == [spec(3, 0, 1)]
    inside = detect_sweep(worlds, "start_inside")
    assert inside.levels == (0, 1) and inside.panels == ((("depth", 1),), (("depth", 3),))


@pytest.mark.parametrize("worlds,key,needle", [
    ([spec(1, 0), spec(3, 0)], "opening", "every world has opening=2"),
    (["fig13", spec(1, 0)], "depth", "'fig13' is not a trap: world"),
    ([spec(1, 0), spec(3, 0)], "colour", "'colour': not a trap: parameter"),
    ([spec(d, 0, opening=o) for d in (1, 2) for o in (1, 2, 3, 4)], "seed", "not a trap: parameter"),
])
def test_bad_sweeps(worlds: list[str], key: str, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle):
        detect_sweep(worlds, key)


def test_too_many_panels() -> None:
    worlds = [spec(d, 0, opening=o) for d in (1, 2) for o in (1, 2, 3, 4)] + \
             [f"trap:size=12,traps=1,walls=0,depth=1,opening={o},seed=0" for o in (1, 2, 3)]
    with pytest.raises(ParameterError, match="make 7 panels; at most 6"):
        detect_sweep(worlds, "depth")


def test_fails_from_hand_checked() -> None:
    def iv(k: int, n: int) -> Interval:
        return Interval(k / n if n else float("nan"), 0.0, 1.0, n)

    levels = (1, 2, 3, 4)
    assert fails_from([iv(5, 5), iv(2, 5), iv(1, 5), iv(0, 5)], levels) == 2
    assert fails_from([iv(1, 5), iv(5, 5), iv(1, 5), iv(0, 5)], levels) == 3   # recovered at 2: fails from 3
    assert fails_from([iv(5, 5), iv(5, 5), iv(2, 5), iv(3, 5)], levels) is None  # 60 % at the top level
    assert fails_from([iv(5, 5), iv(0, 0), iv(0, 5), iv(0, 0)], levels) == 3     # unmeasured levels skipped


SWEEP_EXP = """
name = "sw"
description = "sweep report test"
plugins = ["eval_plugin"]
sweep = "depth"
worlds = [WORLDS]
[[planner]]
name = "astar"
label = "A*"
[[planner]]
name = "evaltest-line"
label = "line"
[[agent]]
algo = "qlearning"
label = "q traditional"
agents = 1
config = { reward = "traditional", episodes = 20, crash = "refuse", step_cap = "HW" }
[[agent]]
algo = "qlearning"
label = "q literal"
agents = 1
config = { reward = "cumulative", reading = "literal", episodes = 20, crash = "refuse", step_cap = "HW" }
"""
WORLDS = [spec(d, s, i) for i in (0, 1) for d in (1, 3) for s in (0, 1)]


def test_experiment_key_is_checked() -> None:
    text = SWEEP_EXP.replace("WORLDS", ", ".join(f'"{w}"' for w in WORLDS))
    with pytest.raises(FileFormatError, match=r"`sweep` must name a trap: parameter .*got 'pocket'"):
        parse_experiment(text.replace('sweep = "depth"', 'sweep = "pocket"'), "sw.toml")
    with pytest.raises(FileFormatError, match="got 3"):
        parse_experiment(text.replace('sweep = "depth"', "sweep = 3"), "sw.toml")
    assert parse_experiment(text, "sw.toml").sweep == "depth"
    assert parse_experiment(text.replace('sweep = "depth"\n', ""), "sw.toml").sweep is None
    with pytest.raises(ParameterError, match="sw.toml: sweep = 'opening': every world has opening=2"):
        validate(parse_experiment(text.replace('sweep = "depth"', 'sweep = "opening"'), "sw.toml"))


def test_report_section_and_its_one_figure(tmp_path: Path) -> None:
    text = SWEEP_EXP.replace("WORLDS", ", ".join(f'"{w}"' for w in WORLDS))
    exp = validate(parse_experiment(text, "sw.toml"))
    store = Store(tmp_path / "s.db")
    run_experiment(exp, store, jobs=1, show_progress=False)
    md = write_report(store, "sw", tmp_path / "sw.md").read_text()
    section = md.split("## Reached rate against depth")[1].split("![reached rate against depth]")[0]
    panels = section.split("**start_inside=")[1:]
    assert [p[0] for p in panels] == ["0", "1"]
    rows = {i: {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")[1:]]
                for line in p.splitlines() if line.startswith("| ") and not line.startswith("| row")}
            for i, p in enumerate(panels)}
    # A* reaches everywhere: 2 of 2 worlds per level, Wilson [34, 100] (hand-computed)
    assert rows[0]["A*"] == ["100% [34, 100] (n=2)", "100% [34, 100] (n=2)", "—"]
    # the straight line, counted again from the store: pooled over the level's seeds
    by_world = {r["world"]: r["outcome"] for r in store.runs(_keys(store, "line"))}
    for i in (0, 1):
        for j, d in enumerate((1, 3)):
            k = sum(by_world[spec(d, s, i)] == "reached" for s in (0, 1))
            assert rows[i]["line"][j].startswith(f"{50 * k}% ") and rows[i]["line"][j].endswith("(n=2)")
    # the agents: 1 agent × 2 seeds per level
    assert all(c.endswith("(n=2)") for c in rows[0]["q literal"][:2])
    # the exact optimum of each learned row's reward, per level: traditional always reaches
    assert rows[1]["exact optimum (q traditional)"][:2] == ["2/2 worlds reach", "2/2 worlds reach"]
    lit = row_settings(next(e for e in exp.entries if e.label == "q literal"))
    for i in (0, 1):
        for j, d in enumerate((1, 3)):
            hits = sum(exact_columns(spec(d, s, i), lit.reward, lit.crash, lit.step_cap, lit.start).outcome
                       is Outcome.REACHED for s in (0, 1))
            assert rows[i]["exact optimum (q literal)"][j] == f"{hits}/2 worlds reach"
    # ONE sweep figure instead of the per-world bars; the per-world figures for one world per level
    figs = sorted(p.name for p in (tmp_path / "sw_figures").iterdir())
    assert "sweep_depth.png" in figs and "trapped_rates.png" not in figs
    assert "![reached rate against depth](sw_figures/sweep_depth.png)" in md
    assert sum(f.startswith("trajectories_") for f in figs) == 4
    assert "\n## Reached rate\n" not in md and "All outcome counts" in md
    assert eval_plugin is not None


def _keys(store: Store, label: str) -> list[str]:
    from evaluation.planned import planned_runs

    return [p.key for p in planned_runs(store, "sw")[1] if p.entry.label == label]
