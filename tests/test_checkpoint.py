"""A trainer killed after a checkpoint and resumed from it gives the same bits as one that ran through."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
import torch

from learned.checkpoint import Checkpoint
from learned.ddpg import preset as ddpg_preset
from learned.ddpg import train_ddpg
from learned.dqn import DQNConfig, train_agents
from learned.frsvg import preset as frsvg_preset
from learned.frsvg import train_frsvg
from learned.rewards import RewardConfig
from worldgen.registry import load_world

OPEN = "trap:size=12,traps=0,walls=0"


class Killed(Exception):
    """Stands for the process being killed right after a save."""


class KillAfterSave(Checkpoint):
    """Due at the ``at``-th lockstep step only; raises :class:`Killed` once it has saved."""

    def __init__(self, path: Path, key: str, at: int) -> None:
        super().__init__(path, key, every_s=0.0)
        self.at, self.calls = at, 0

    def due(self) -> bool:
        self.calls += 1
        return self.calls == self.at

    def save(self, trainer: Any) -> None:
        super().save(trainer)
        raise Killed


def _same(a: Any, b: Any) -> None:
    """Every result array, every parameter tensor and the rollouts of two TrainResults are bitwise equal."""
    for name in ("returns", "success", "crashed", "steps", "epsilon", "losses", "episodes_to_converge"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.env_steps, a.agent_steps) == (b.env_steps, b.agent_steps)
    pa = a.params.values() if isinstance(a.params, dict) else a.params
    pb = b.params.values() if isinstance(b.params, dict) else b.params
    for x, y in zip(pa, pb, strict=True):
        assert torch.equal(x, y)
    assert a.rollout.outcomes == b.rollout.outcomes
    for p, q in zip(a.rollout.paths, b.rollout.paths, strict=True):
        np.testing.assert_array_equal(np.asarray(p), np.asarray(q))
    for name in ("greedy", "kept_episode"):
        if getattr(a, name, None) is not None:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _interrupted(train: Callable[[Checkpoint | None], Any], tmp_path: Path, kills: list[int]) -> Any:
    """``train`` killed after a save at each lockstep step of ``kills`` (counted from where it resumed), then run to the end."""
    path = tmp_path / "batch.pt"
    for at in kills:
        with pytest.raises(Killed):
            train(KillAfterSave(path, "k", at))
        assert path.exists()
    final = Checkpoint(path, "k", every_s=1e9)
    out = train(final)
    assert final.saves == 0
    return out


def test_dqn_resumes_bit_for_bit(tmp_path: Path) -> None:
    world = load_world("fig13")
    cfg = DQNConfig(algo="ddqn", hidden=(16,), episodes=8, crash="refuse", step_cap=100, eps_step=0.05,
                    update_every=2, eval_every=3, keep="best", converge_on="greedy", inputs="rowcol")
    rc = RewardConfig(model="cumulative", reading="potential", goal_phi="map", rs="hard", rs_reading="entry")
    seeds = [3, 1, 4, 1592]

    def train(ck: Checkpoint | None) -> Any:
        return train_agents(world, cfg, seeds, reward_config=rc, checkpoint=ck)

    whole = train(None)
    assert whole.env_steps > 100
    _same(whole, _interrupted(train, tmp_path, [whole.env_steps // 3, whole.env_steps // 3]))


def test_dqn_resumes_after_agents_left_the_batch(tmp_path: Path) -> None:
    world = load_world(OPEN)
    cfg = DQNConfig(hidden=(16,), episodes=4, crash="end", eps_step=0.2)
    seeds = list(range(9))

    def train(ck: Checkpoint | None) -> Any:
        return train_agents(world, cfg, seeds, checkpoint=ck)

    whole = train(None)
    steps = whole.steps.sum(axis=1)
    assert steps.min() < steps.max()          # agents finish at different lockstep steps
    _same(whole, _interrupted(train, tmp_path, [int(steps.min()) + 1]))


@pytest.mark.parametrize("extra", [{"lstm": 0, "batch_size": 16}, {"lstm": 8, "bptt": "window", "window": 4, "burn_in": 2, "batch_size": 4}])
def test_ddpg_resumes_bit_for_bit(tmp_path: Path, extra: dict[str, Any]) -> None:
    cfg = ddpg_preset("cpu", episodes=5, learning_starts=20, group_size=2, **extra)
    rc = RewardConfig(model="cumulative", reading="potential", goal_phi="map")

    def train(ck: Checkpoint | None) -> Any:
        return train_ddpg(OPEN, cfg, [4, 5, 6], rc, checkpoint=ck)

    whole = train(None)
    resumed = _interrupted(train, tmp_path, [whole.env_steps // 2])
    _same(whole, resumed)
    for k, v in whole.extra["critic"].items():
        assert torch.equal(v, resumed.extra["critic"][k])


def test_frsvg_resumes_bit_for_bit(tmp_path: Path) -> None:
    cfg = frsvg_preset("cpu", episodes=4, learning_starts=20, lstm=8, batch_size=4, update_every=2)

    def train(ck: Checkpoint | None) -> Any:
        return train_frsvg(OPEN, cfg, [0, 1], checkpoint=ck)

    whole = train(None)
    _same(whole, _interrupted(train, tmp_path, [whole.env_steps // 4, whole.env_steps // 4]))


def test_a_checkpoint_of_another_batch_or_unreadable_is_ignored(tmp_path: Path) -> None:
    path = tmp_path / "b.pt"
    Checkpoint(path, "one").save({"x": 1})
    assert Checkpoint(path, "one").load() == {"x": 1}
    assert Checkpoint(path, "two").load() is None
    path.write_bytes(b"not a checkpoint")
    assert Checkpoint(path, "one").load() is None
    path.with_name(path.name + ".tmp").write_bytes(b"a save killed midway")
    Checkpoint(path, "one").clear()
    assert not path.exists() and not tmp_path.exists()     # file, leftover temporary and empty folder
    with pytest.raises(ValueError):
        Checkpoint(path, "one", every_s=float("nan"))


def test_saves_only_when_due(tmp_path: Path) -> None:
    ck = Checkpoint(tmp_path / "c.pt", "k", every_s=3600)
    assert not ck.due()
    assert Checkpoint(tmp_path / "c.pt", "k", every_s=0).due()


def test_a_stopped_learned_batch_resumes_through_the_runner(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A batch killed after a save resumes from it when the experiment is run again, stores the same
    runs as a run that went through, and leaves no checkpoint behind."""
    from evaluation.experiment import parse_experiment, validate
    from evaluation.harness import batch_checkpoint
    from evaluation.learned_backends import DQNBackend
    from evaluation.learned_types import Checkpointing
    from evaluation.runner import run_experiment
    from evaluation.store import Store

    text = """
name = "ck"
worlds = ["trap:size=12,traps=0,walls=0"]
[[agent]]
algo = "dqn"
agents = 3
seed = 5
config = { reward = "traditional", episodes = 6, hidden = "16", crash = "refuse" }
"""
    exp = validate(parse_experiment(text, "ck"))
    with Store(tmp_path / "a.db") as a:
        run_experiment(exp, a, jobs=1, show_progress=False)
        want = {r["run_key"]: (r["outcome"], r["env_steps"], np.asarray(r["trajectory"]).tolist())
                for r in a.runs(trajectories=True)}
    cell = exp.cells()[0]
    ckpt = Checkpointing(str(tmp_path / "ckpt"))
    spec = batch_checkpoint(cell, cell.seeds, ckpt)
    agent, rew = DQNBackend("dqn").split(dict(cell.entry.params))
    world = load_world(cell.world)
    with pytest.raises(Killed):
        train_agents(world, agent, list(cell.seeds), reward_config=rew, checkpoint=KillAfterSave(Path(spec.path), spec.key, 40))
    loaded = []
    real_load = Checkpoint.load
    monkeypatch.setattr(Checkpoint, "load", lambda self: loaded.append(real_load(self)) or loaded[-1])
    with Store(tmp_path / "b.db") as b:
        run_experiment(validate(parse_experiment(text, "ck")), b, jobs=1, show_progress=False, checkpointing=ckpt)
        got = {r["run_key"]: (r["outcome"], r["env_steps"], np.asarray(r["trajectory"]).tolist())
               for r in b.runs(trajectories=True)}
    assert len(loaded) == 1 and loaded[0] is not None       # it resumed from the save
    assert got == want and len(got) == 3
    assert not (tmp_path / "ckpt").exists()                  # the batch is stored: its checkpoint is gone


@pytest.mark.parametrize("args, says", [(["--checkpoint-every", "0"], "--checkpoint-every must be a positive"),
                                        (["--checkpoints", "x", "--no-checkpoints"], "not both")])
def test_bad_checkpoint_options_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    args: list[str], says: str) -> None:
    from evaluation.cli.main import main

    assert main(["run", "quick", "--db", str(tmp_path / "x.db"), "--no-report", *args]) == 2
    assert says in capsys.readouterr().err
    assert not (tmp_path / "x.db").exists()
