"""FRSVG's losses of M agents on their sequence batches: RSVG(0) on the shared actor-critic losses.

Per agent (docs/frsvg.md), with π(h, ν) = tanh(μ(h) + σ(h) ν) (:mod:`learned.frsvg.head`):

* target ``y_t = r_t + γ (1 − terminal_t) Q'(h_{t+1}, π'(h_{t+1}, ν'_{t+1}))`` with fresh noise ν';
* critic loss ``Σ train (y_t − Q(h_t, a_t))² / Σ train`` on the stored actions a_t (as DDPG's);
* actor loss ``−Σ train Q(h_t, π(h_t, ν_t)) / Σ train`` with fresh noise ν and the critic held
  fixed: its gradient is the stochastic value gradient ∂Q/∂a · ∂π/∂θ (SVG(0)), by BPTT.

The computation is :func:`learned.ddpg.losses.actor_critic_losses` with this policy and noise.
"""
from __future__ import annotations

import numpy as np
import torch

from learned.ddpg.losses import actor_critic_losses
from learned.ddpg.nets import Net, NetShape, State

from .config import FRSVGConfig
from .head import StochasticPolicy


def frsvg_losses(online_actor: Net, online_critic: Net, target_actor: Net, target_critic: Net, shape: NetShape,
                 cfg: FRSVGConfig, obs: torch.Tensor, act: torch.Tensor, rew: torch.Tensor, term: torch.Tensor,
                 train: torch.Tensor, noise_next: torch.Tensor, noise_now: torch.Tensor, episodes_done: np.ndarray,
                 states: tuple[State | None, State | None] = (None, None), split: int = 0
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-agent (critic loss, actor loss), each (M,). obs (M, B, T + 1, d), act (M, B, T, 2), rew,
    term, train (M, B, T); noise_next (M, B, T + 1, 2) the target policy's ν', noise_now (M, B, T, 2)
    the online policy's ν; ``episodes_done`` (M,) the agents' finished episodes (their σ caps);
    ``states`` the actor's and critic's first states (None: zero)."""
    return actor_critic_losses(online_actor, online_critic, target_actor, target_critic, shape, obs, act, rew, term,
                               train, cfg.gamma, states, split, StochasticPolicy(cfg, episodes_done),
                               (noise_next, noise_now))
