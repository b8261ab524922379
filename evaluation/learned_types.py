"""The types a learned backend speaks: what it is (:class:`LearnedBackend`) and what it returns
(:class:`AgentRun`). Below the backends and the registries, so neither imports the other's module
to name them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from worldgen.planning import Budget, PlanResult
from worldgen.world import World


@dataclass
class AgentRun:
    """What a learned backend returns for one agent of a batch."""

    seed: int
    result: PlanResult                       # the greedy evaluation rollout, through the planner interface
    train_episodes: int
    env_steps: int
    train_wall_s: float                      # the batch's wall time divided among its agents
    episodes_to_converge: int | None
    curve: dict[str, np.ndarray]             # per-episode arrays: return, success, steps, epsilon
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Checkpointing:
    """Where the learned cells of a run save their trainers mid-training (:mod:`learned.checkpoint`):
    one file per batch in ``directory``, every ``every_s`` seconds of training."""

    directory: str
    every_s: float = 600.0

    def path(self, key: str) -> Path:
        """The file of the batch with run-key digest ``key``."""
        return Path(self.directory) / f"{key[:32]}.pt"


@dataclass(frozen=True)
class CheckpointSpec:
    """One batch's checkpoint as the harness hands it to a backend: its file, its key (a digest of
    the batch's run keys) and the save interval."""

    path: str
    key: str
    every_s: float


class LearnedBackend(Protocol):
    """Trains a batch of independent agents on one world and evaluates each greedily."""

    def check(self, config: dict[str, Any]) -> None:
        """Raise a :class:`TrapbenchError` naming any bad key or value of the agent config."""

    def train(self, world: World, config: dict[str, Any], seeds: tuple[int, ...], budget: Budget,
              checkpoint: CheckpointSpec | None = None) -> list[AgentRun]:
        """Train one agent per seed (in one batch) and return them in seed order; with ``checkpoint``,
        resume the batch from it if it was saved there and save it there while training (a backend
        whose trainer cannot resume may ignore it)."""
