"""Checks the continuous world's actor-critic agents (DDPG, FRSVG) share: an experiment entry runs
through the harness and stores the trainer's own rollouts; bad CLI input is one error line, exit 2."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from worldgen.registry import load_world


def assert_entry_stores_trainer_rollouts(tmp_path: Any, toml: str, algo: str, direct: Any, world: str) -> Any:
    """Run the one-entry experiment ``toml`` (2 agents, seeds 0 and 1) through the harness; its
    stored outcomes and trajectories must be ``direct``'s (the trainer's batched rollouts). Returns the experiment."""
    from evaluation.experiment import parse_experiment, validate
    from evaluation.runner import run_experiment
    from evaluation.store import Store

    store = Store(tmp_path / "t.db")
    exp = validate(parse_experiment(toml, f"{algo}.toml"))
    summary = run_experiment(exp, store, jobs=1, show_progress=False)
    assert summary.done_runs == 2 and summary.error_runs == 0
    rows = sorted(store.runs(trajectories=True), key=lambda r: r["seed"])
    for k, r in enumerate(rows):
        # the planner's rollout (through ContinuousAgentPlanner, re-checked by the harness) is the batched one
        assert r["planner"] == algo and r["outcome"] == direct.rollout.outcomes[k].value
        np.testing.assert_allclose(np.asarray(r["trajectory"])[: len(direct.rollout.paths[k]), :2],
                                   direct.rollout.paths[k] / load_world(world).cell_size, atol=1e-9)
    return exp


def assert_cli_exits_2(argv: list[str], capsys: Any) -> None:
    """``trapbench train ARGV`` exits 2 with an error line and no traceback."""
    from evaluation.cli.main import main

    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["train", *argv]))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err
