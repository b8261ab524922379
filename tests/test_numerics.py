"""Flush-to-zero in the DQN trainer: it removes the denormals that slow Adam and changes no bit."""
from __future__ import annotations

import contextlib

import torch

import learned.dqn.trainer as trainer_mod
from learned.dqn import DQNConfig
from learned.dqn.numerics import flush_denormals
from learned.dqn.trainer import BatchedDQNTrainer, agent_seeds
from learned.rewards import RewardConfig
from worldgen.registry import load_world

STEPS = 2500


def _denormal_fraction(t: BatchedDQNTrainer) -> float:
    tiny = torch.finfo(torch.float32).tiny
    m = t.opt.state[t.online[2]]["exp_avg"]
    return ((m != 0) & (m.abs() < tiny)).float().mean().item()


def _train(monkeypatch, ftz: bool) -> tuple[BatchedDQNTrainer, object]:
    if not ftz:
        monkeypatch.setattr(trainer_mod, "flush_denormals", contextlib.nullcontext)
    t = BatchedDQNTrainer(load_world("fig13"), DQNConfig(episodes=300), agent_seeds(5, 4),
                          reward_config=RewardConfig(model="cumulative", rs="hard"))
    return t, t.run(max_env_steps=STEPS)


def test_flush_to_zero_removes_denormals_and_changes_nothing_else(monkeypatch) -> None:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)   # FTZ is a per-thread flag: the trainer's one-thread setting
    try:
        _compare(monkeypatch)
    finally:
        torch.set_num_threads(threads)


def _compare(monkeypatch) -> None:
    plain, r_plain = _train(monkeypatch, ftz=False)
    monkeypatch.undo()
    ftz, r_ftz = _train(monkeypatch, ftz=True)
    # the slow case is real: without FTZ dead units leave Adam moments stuck at denormals
    assert _denormal_fraction(plain) > 0.01
    assert _denormal_fraction(ftz) == 0.0
    for a, b in zip(plain.online, ftz.online):
        assert torch.equal(a.detach(), b.detach())
    assert (r_plain.returns == r_ftz.returns).all()


def test_flush_denormals_restores_the_default() -> None:
    tiny = torch.finfo(torch.float32).tiny
    x = torch.tensor([tiny])
    with flush_denormals():
        assert (x / 4).item() == 0.0
    assert (x / 4).item() > 0.0
