"""Experiment files: parsing, clear errors, seeds, run keys, validation against what exists."""
from __future__ import annotations

from pathlib import Path

import pytest

import eval_plugin  # noqa: F401  (registers the test worlds and planners)
from evaluation.experiment import load_experiment, parse_experiment, preset_names, preset_text, validate
from worldgen.errors import FileFormatError, ParameterError, TrapbenchError, UnknownNameError

BASIC = """
name = "basic"
worlds = ["evaltest-open", "evaltest-wall"]
plugins = ["eval_plugin"]
seed = 7
chunk = 2
[budget]
time_s = 2.0
[[planner]]
name = "evaltest-line"
seeds = 5
[[planner]]
name = "evaltest-walk"
label = "walk"
seeds = [3, 1, 4]
budget = { steps = 50 }
worlds = ["evaltest-open"]
[[agent]]
algo = "evaltest-toy"
label = "toy-cum"
paper = "DQN-RS"
agents = 4
seed = 100
config = { reward = "cumulative", episodes = 30 }
"""


def test_parse_expands_seeds_budgets_and_worlds() -> None:
    exp = parse_experiment(BASIC, "basic.toml")
    line, walk, toy = exp.entries
    assert line.seeds == (7, 8, 9, 10, 11) and line.budget.time_s == 2.0 and line.budget.steps is None
    assert walk.seeds == (3, 1, 4) and walk.budget.time_s == 2.0 and walk.budget.steps == 50
    assert walk.worlds == ("evaltest-open",) and line.worlds == ("evaltest-open", "evaltest-wall")
    assert toy.kind == "agent" and toy.seeds == (100, 101, 102, 103) and toy.paper == "DQN-RS"
    assert line.label == "evaltest-line" and exp.n_runs() == 10 + 3 + 8


def test_cells_chunk_planners_but_not_agents() -> None:
    exp = validate(parse_experiment(BASIC, "basic.toml"))
    cells = exp.cells()
    line_cells = [c for c in cells if c.entry.name == "evaltest-line"]
    assert [c.seeds for c in line_cells if c.world == "evaltest-open"] == [(7, 8), (9, 10), (11,)]
    toy = [c for c in cells if c.entry.kind == "agent"]
    assert len(toy) == 2 and all(c.seeds == (100, 101, 102, 103) for c in toy)
    # every run key is distinct and stable
    keys = [c.run_key(s) for c in cells for s in c.seeds]
    assert len(keys) == len(set(keys)) == exp.n_runs()
    again = validate(parse_experiment(BASIC, "basic.toml")).cells()
    assert keys == [c.run_key(s) for c in again for s in c.seeds]


def test_agent_batch_splits_cells_and_enters_the_run_key() -> None:
    batched = BASIC.replace("agents = 4\n", "agents = 4\nbatch = 3\n")
    exp = validate(parse_experiment(batched, "b.toml"))
    toy = [c for c in exp.cells() if c.entry.kind == "agent" and c.world == "evaltest-open"]
    assert [c.seeds for c in toy] == [(100, 101, 102), (103,)]
    whole = [c for c in validate(parse_experiment(BASIC, "b.toml")).cells()
             if c.entry.kind == "agent" and c.world == "evaltest-open"][0]
    # another batching rounds differently, so it is another run; no batch keeps the old keys
    assert toy[0].run_key(100) != whole.run_key(100)
    assert "batch" not in whole.entry.config() and toy[0].entry.config()["batch"] == 3
    with pytest.raises(FileFormatError, match="batch must be at least 1"):
        parse_experiment(BASIC.replace("agents = 4\n", "agents = 4\nbatch = 0\n"), "b.toml")
    with pytest.raises(FileFormatError, match="unknown key"):
        parse_experiment(BASIC.replace("seeds = 5\n", "seeds = 5\nbatch = 2\n"), "b.toml")


def test_run_key_depends_on_what_determines_the_result() -> None:
    exp = validate(parse_experiment(BASIC, "x"))
    c = exp.cells()[0]
    other = validate(parse_experiment(BASIC.replace("time_s = 2.0", "time_s = 3.0"), "x")).cells()[0]
    renamed = validate(parse_experiment(BASIC.replace('name = "basic"', 'name = "other"'), "x")).cells()[0]
    assert c.run_key(7) != c.run_key(8)
    assert c.run_key(7) != other.run_key(7)          # budget changed
    assert c.run_key(7) == renamed.run_key(7)        # experiment name does not matter: shared runs


@pytest.mark.parametrize("text, needle, line", [
    ('name = "x"\nworlds = ["a"]\n[[planner]]\nname = "p"\nbogus = 1\n', "unknown key(s) bogus", 5),
    ('name = "x"\nworlds = ["a"]\n[[planner]]\nname = "p"\nseeds = 0\n', "seeds must be at least 1", 5),
    ('name = "x"\nworlds = ["a"]\n[[planner]]\nname = "p"\nseeds = [1, 1]\n', "lists a seed twice", 5),
    ('name = "x"\nworlds = ["a"]\n[[planner]]\nname = "p"\n[[planner]]\nname = "p"\n', "duplicate label", None),
    ('name = "x"\nworlds = ["a"]\n[[planner]]\nname = "p"\nbudget = { time_s = -1 }\n', "positive number", 5),
    ('name = "x"\n[[planner]]\nname = "p"\n', "no worlds", None),
    ('name = "x y"\nworlds = ["a"]\n[[planner]]\nname = "p"\n', "`name` must be", 1),
    ('name = "x"\nworlds = ["a"]\n', "no [[planner]] or [[agent]]", None),
    ('name = "x"\nworlds = ["a"]\n[[planner]]\nname = "p"\nparams = { r = [1] }\n', "params.r must be", 5),
    ('name = "x"\nworlds = ["a"]\n[[agent]]\nalgo = "a"\nagents = 2\nseeds = [1]\n', "not both", 5),
    ('name = "x"\nworlds = ["a"\n', "invalid TOML", 3),
])
def test_structure_errors_name_the_file_and_line(text: str, needle: str, line: int | None) -> None:
    with pytest.raises(FileFormatError) as ei:
        parse_experiment(text, "exp.toml")
    assert needle in str(ei.value) and str(ei.value).startswith("exp.toml")
    if line is not None:
        assert ei.value.line == line


def test_validate_unknown_planner_and_bad_params_and_missing_world(tmp_path) -> None:
    base = 'name = "x"\nplugins = ["eval_plugin"]\nworlds = ["evaltest-open"]\n'
    with pytest.raises(UnknownNameError, match="planner 'nope' is not available"):
        validate(parse_experiment(base + '[[planner]]\nname = "nope"\n', "e.toml"))
    with pytest.raises(TrapbenchError, match="unknown parameter"):
        validate(parse_experiment(base + '[[planner]]\nname = "evaltest-line"\nparams = { x = 1 }\n', "e.toml"))
    with pytest.raises(TrapbenchError, match="reward must be"):
        validate(parse_experiment(base + '[[agent]]\nalgo = "evaltest-toy"\nconfig = { reward = "x" }\n', "e.toml"))
    with pytest.raises(UnknownNameError, match="agent algo 'nope' is not available"):
        validate(parse_experiment(base + '[[agent]]\nalgo = "nope"\n', "e.toml"))
    missing = tmp_path / "missing.json"
    with pytest.raises(TrapbenchError, match="missing"):
        validate(parse_experiment(f'name = "x"\nplugins = ["eval_plugin"]\nworlds = ["file:{missing}"]\n'
                                  '[[planner]]\nname = "evaltest-line"\n', "e.toml"))


def test_optional_entries_are_skipped_with_a_notice() -> None:
    exp = validate(parse_experiment('name = "x"\nplugins = ["eval_plugin"]\nworlds = ["evaltest-open"]\n'
                                    '[[planner]]\nname = "evaltest-line"\n'
                                    '[[planner]]\nname = "not-yet"\noptional = true\n', "e.toml"))
    assert [e.name for e in exp.entries] == ["evaltest-line"]
    assert len(exp.skipped) == 1 and "not-yet" in exp.skipped[0]
    with pytest.raises(ParameterError, match="nothing to run"):
        validate(parse_experiment('name = "x"\nworlds = ["evaltest-open"]\n'
                                  '[[planner]]\nname = "not-yet"\noptional = true\n', "e.toml"))


def test_unknown_plugin_is_a_clear_error() -> None:
    with pytest.raises(UnknownNameError, match="plugin module 'no_such_mod'"):
        validate(parse_experiment('name = "x"\nplugins = ["no_such_mod"]\nworlds = ["a"]\n'
                                  '[[planner]]\nname = "p"\n', "e.toml"))


def test_presets_parse_and_load_by_name(tmp_path) -> None:
    names = preset_names()
    assert {"quick", "table6", "training-efficiency", "classical-vs-learned"} <= set(names)
    for n in names:
        exp = parse_experiment(preset_text(n), f"preset {n}")
        assert exp.name == n and exp.entries
    assert load_experiment("quick").name == "quick"
    with pytest.raises(UnknownNameError, match="unknown preset 'nope'"):
        load_experiment("nope")
    with pytest.raises(FileFormatError, match="not found"):
        load_experiment(str(tmp_path / "missing.toml"))
    f = tmp_path / "mine.toml"
    f.write_text(BASIC)
    assert load_experiment(str(f)).name == "basic"


CONFIGS = Path(__file__).resolve().parent.parent / "reports" / "configs"


def _agent_run_keys(name: str, world: str | None = None) -> list[str]:
    """The run keys of the learned runs reports/configs/NAME plans (on ``world`` only, if given)."""
    exp = validate(load_experiment(str(CONFIGS / name)))
    return [k for c in exp.cells() if c.entry.kind == "agent" and world in (None, c.world) for k in map(c.run_key, c.seeds)]


def test_the_split_competent_table6_configs_plan_exactly_the_whole_files_runs() -> None:
    """reports/configs/table6-competent-*.toml split table6-competent.toml over four stores; together
    they must plan the same runs (by run key), each exactly once, or the merged report has holes."""
    keys = _agent_run_keys
    parts = [keys(f"table6-competent-{p}.toml") for p in ("trap-worlds", "dqn-env2-4", "ddqn-trap-worlds", "ddqn-env2-4")]
    whole = keys("table6-competent.toml")
    assert len(whole) == 7000 and sum(map(len, parts)) == len(whole)
    assert set().union(*map(set, parts)) == set(whole)


@pytest.mark.parametrize("name", ["competent", "ddpg", "frsvg"])
def test_training_efficiency_shares_its_env1_runs_with_table6(name: str) -> None:
    """training-efficiency-NAME.toml's env1 cells are table6-NAME's runs (same keys), so running it
    into table6's store trains only the open world; a drift in either file would train them twice."""
    te = _agent_run_keys(f"training-efficiency-{name}.toml", "env1")
    t6 = set(_agent_run_keys(f"table6-{name}.toml", "env1"))
    assert len(te) == 200 * (2 if name == "competent" else 1) and set(te) <= t6


def test_classical_vs_learned_continuous_plans_only_runs_other_experiments_store() -> None:
    """Its planner runs are the classical-vs-learned preset's, its agents table6-ddpg's and
    table6-frsvg's (by run key): the report of the three stores has no hole a rerun would fill."""
    exp = validate(load_experiment(str(CONFIGS / "classical-vs-learned-continuous.toml")))
    cvl = validate(load_experiment("classical-vs-learned"))

    def all_keys(e) -> set[str]:
        return {k for c in e.cells() if c.entry.kind == "planner" for k in map(c.run_key, c.seeds)}

    planners = all_keys(exp)
    assert len(planners) == 5 * (1 + 20 * 4 + 3) and planners <= all_keys(cvl)
    agents = set(_agent_run_keys("classical-vs-learned-continuous.toml"))
    assert len(agents) == 4 * 5 * 100
    assert agents <= set(_agent_run_keys("table6-ddpg.toml")) | set(_agent_run_keys("table6-frsvg.toml"))
