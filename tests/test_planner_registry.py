"""The planner registry: names, schemas, typed parameters, errors, and validated A*."""
from __future__ import annotations

import numpy as np
import pytest

from evaluation import planner_registry as reg
from evaluation.planner_registry import make_planner, planner_names, planner_spec
from reference_geometry import dense_path_ok
from worldgen.errors import ParameterError, UnknownNameError
from worldgen.planning import Budget, Outcome, Planner
from worldgen.world import World

EXPECTED = {"astar", "rrt", "rrtstar", "rrtconnect", "prm", "prmstar", "bitstar", "informedrrtstar", "apf", "apf-rs"}


def test_every_planner_is_registered_with_a_schema() -> None:
    assert set(planner_names()) == EXPECTED
    for name in planner_names():
        spec = planner_spec(name)
        schema = spec.schema()
        assert schema["name"] == name and schema["summary"]
        assert "radius" in schema["params"]
        for p in schema["params"].values():
            assert {"type", "default", "help"} <= set(p)
        assert isinstance(make_planner(name, {}), Planner)


def test_parameters_are_parsed_from_strings_and_numbers() -> None:
    p = make_planner("rrtconnect", {"range": "5", "simplify": "no", "checker": "fcl", "radius": 0.3})
    assert p.range == 5.0 and p.simplify is False and p.checker == "fcl" and p.radius == 0.3
    a = make_planner("apf-rs", {"step": 0.1, "max_steps": "300", "region": 4, "parts": "1"})
    assert a.config.step == 0.1 and a.config.max_steps == 300 and a.config.region == 4
    assert make_planner("apf", {"max_steps": 12.0}).config.max_steps == 12


@pytest.mark.parametrize("name,params,match", [
    ("rrt", {"bogus": "1"}, "unknown parameter"),
    ("rrt", {"range": "far"}, "expected a number"),
    ("rrt", {"range": "-2"}, "must be >="),
    ("rrt", {"goal_bias": "1.5"}, "must be <="),
    ("rrt", {"range": "nan"}, "finite"),
    ("rrt", {"simplify": "maybe"}, "boolean"),
    ("rrt", {"checker": "gpu"}, "one of"),
    ("apf", {"max_steps": "1.5"}, "integer"),
    ("apf", {"max_steps": 2.5}, "integer"),
    ("apf", {"step": True}, "number"),
    ("apf", {"region": 4}, "unknown parameter"),  # RS options only on apf-rs
])
def test_bad_parameters_raise_parameter_error(name: str, params: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        make_planner(name, params)


def test_unknown_and_unavailable_planners(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(UnknownNameError, match="unknown planner 'dijkstra'"):
        make_planner("dijkstra", {})
    with pytest.raises(UnknownNameError):
        planner_spec("dijkstra")
    spec = planner_spec("bitstar")
    ghost = reg.PlannerSpec("bitstar", spec.summary, spec.params, spec.factory, False, "not provided by the bindings")
    monkeypatch.setitem(reg._specs(), "bitstar", ghost)
    with pytest.raises(UnknownNameError, match="not provided"):
        make_planner("bitstar", {})


def test_astar_through_the_registry_is_validated_for_the_disc() -> None:
    occ = np.zeros((12, 12), dtype=bool)
    occ[2:10, 6] = True
    world = World(occ, (5, 1), (5, 10), cell_size=2.0)
    res = make_planner("astar", {}).plan(world, Budget(), seed=0)
    assert res.outcome is Outcome.REACHED and res.cells is not None
    assert dense_path_ok(world, res.trajectory, 0.25 * 2.0)
    assert res.stats["min_clearance_m"] >= 1.0 - 1e-9
    # a disc wider than a cell cannot follow the grid path: the validator says so
    big = make_planner("astar", {"radius": "0.5"}).plan(world, Budget(), seed=0)
    assert big.outcome is Outcome.REACHED
    occ2 = np.zeros((7, 7), dtype=bool)
    occ2[0:3, 3] = occ2[4:7, 3] = True  # a one-cell gap at (3, 3)
    w2 = World(occ2, (3, 1), (3, 5))
    crash = make_planner("astar", {"radius": "0.6"})
    res2 = crash.plan(w2, Budget(), seed=0)
    assert res2.outcome is Outcome.CRASHED and "clearance" in res2.stats["invalid_reason"]


def _apf_rs_key(params: str) -> str:
    from evaluation.experiment import parse_experiment, run_key

    text = f'name = "e"\n[budget]\ntime_s = 1.0\n[[planner]]\nname = "apf-rs"\nworlds = ["fig13"]\nseeds = 1\n{params}'
    entry = parse_experiment(text).entries[0]
    return run_key(entry, "fig13", "5c57bfd590389784", 0)     # fig13's content hash, as stored


def test_added_planner_parameters_keep_old_run_keys_only_for_the_old_behaviour() -> None:
    # keys stored in results/table6.db before APF-RS had `nodes` and `escape` (then: paper, off)
    assert _apf_rs_key('params = { refine = false, nodes = "paper", escape = false }') == "027a9b93de636c91989b"
    assert _apf_rs_key('params = { nodes = "paper", escape = "off" }') == "29a840c7a1c874652c6d"
    # the new defaults (components, escape on) are another behaviour: another key
    assert _apf_rs_key("") != "29a840c7a1c874652c6d"
    assert _apf_rs_key("params = { refine = false }") != "027a9b93de636c91989b"
    assert _apf_rs_key('params = { refine = false, escape = false }') not in ("027a9b93de636c91989b",
                                                                            _apf_rs_key("params = { refine = false }"))
