"""Train M independent FRSVG agents at once: the shared actor-critic trainer of
:mod:`learned.ddpg.trainer` (its loop, sequence replay, groups, per-agent streams) with FRSVG's
:class:`FRSVGAlgorithm`.

What FRSVG changes (docs/frsvg.md): the actor has four outputs (μ and log σ); the exploring action
is a sample of the policy itself, a = tanh(μ + σ ν) with ν from the agent's EXPLORE stream (no
added noise; ``explore_noise = "after"``, an option: clip(tanh μ + σ ν) with the same σ and ν); each update draws fresh noise for the target policy (ν', over the
T + 1 observations) and for the online policy (ν, over the T trained steps) from the agent's NOISE
stream — always as many draws as the longest possible sequence, so an agent's noise does not
depend on the length its batch-mates' episodes trim a mini-batch to. σ(h) is capped by the σ
schedule at the agent's finished-episode count, when acting and in the update (the count the
agent's replay keeps). The curves' ``epsilon`` is the policy's σ (mean of its two components) at
each episode's first observation.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import torch

from worldgen.world import World

from learned.ddpg.losses import Policy
from learned.checkpoint import Checkpoint
from learned.ddpg.trainer import Algorithm, BatchedActorCriticTrainer, gaussian, normals, train_resumable
from learned.lockstep import Progress, TrainResult
from learned.rewards import RewardConfig
from learned.rng import AgentStreams

from .config import FRSVGConfig
from .head import ACTOR_OUT, StochasticPolicy, mean_and_log_std


class FRSVGAlgorithm(Algorithm):
    """RSVG(0)'s pieces for the shared trainer (module docstring)."""

    name = "frsvg"
    config_class = FRSVGConfig
    actor_out = ACTOR_OUT

    def scale(self, raw: torch.Tensor, episodes_done: np.ndarray) -> np.ndarray:
        """The policy's σ at this step (mean of the two components), per agent."""
        return mean_and_log_std(raw, self.cfg, episodes_done)[1].exp().mean(dim=-1).numpy().astype(np.float64)

    def explore(self, raw: torch.Tensor, episodes_done: np.ndarray, streams: AgentStreams) -> np.ndarray:
        """A sample of the policy, a = tanh(μ + σ ν), ν from the agents' EXPLORE stream; with
        ``explore_noise = "after"`` the noise after the squash instead, clip(tanh μ + σ ν, −1, 1)."""
        mu, log_std = (x.numpy().astype(np.float64) for x in mean_and_log_std(raw, self.cfg, episodes_done))
        nu = gaussian(streams)
        if self.cfg.explore_noise == "after":
            return np.clip(np.tanh(mu) + np.exp(log_std) * nu, -1.0, 1.0).astype(np.float32)
        return np.tanh(mu + np.exp(log_std) * nu).astype(np.float32)

    def policy(self, episodes_done: np.ndarray) -> Policy:
        """π(h, ν) with each agent's σ cap after its ``episodes_done`` finished episodes."""
        return StochasticPolicy(self.cfg, episodes_done)

    def noise(self, streams: AgentStreams, batch: int, steps: int, t: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Fresh ν' (M, B, t + 1, 2) and ν (M, B, t, 2), drawn for ``steps`` and cut to ``t``
        (ν' = 0 with ``target_noise = False``, drawn all the same)."""
        nxt = normals(streams, (batch, steps + 1, 2))
        now = normals(streams, (batch, steps, 2))
        if not self.cfg.target_noise:
            nxt = torch.zeros_like(nxt)
        return nxt[:, :, : t + 1].contiguous(), now[:, :, :t].contiguous()


class BatchedFRSVGTrainer(BatchedActorCriticTrainer):
    """M FRSVG agents, one per seed, in groups (:class:`learned.ddpg.trainer.BatchedActorCriticTrainer`)."""

    algorithm = FRSVGAlgorithm


def train_frsvg(world: World | str, config: FRSVGConfig, seeds: Sequence[int],
                reward_config: RewardConfig | None = None,
                progress: Callable[[Progress], None] | None = None, checkpoint: Checkpoint | None = None) -> TrainResult:
    """Train one FRSVG agent per seed with the batched trainer (resumed from and saved to ``checkpoint``, if given)."""
    return train_resumable(BatchedFRSVGTrainer, world, config, seeds, reward_config, progress, checkpoint)
