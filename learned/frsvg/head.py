"""FRSVG's stochastic policy head: a = tanh(μ(h) + σ(h)·ν), ν ~ N(0, I) (RSVG(0)'s reparameterisation).

The actor is DDPG's network (:mod:`learned.ddpg.nets`) with four outputs instead of two: μ (the
first two, so :func:`learned.ddpg.nets.actor` is the mean action tanh(μ), used for the
deterministic evaluation rollouts) and the raw log σ (the last two). log σ = clamp(raw +
``log_std_init``, ``log_std_min``, ln cap) with the agent's cap of the σ schedule
(:meth:`learned.frsvg.FRSVGConfig.log_std_cap`; SB3's SAC clamps log σ the same way, with fixed
bounds); the noise is
added before the squash, so the action stays in the box [-1, 1]² and its gradient with respect to
μ and σ is tanh's (the reparameterisation trick: ∂a/∂θ = (1 − a²)(∂μ/∂θ + ν ∂σ/∂θ)).

With ``mu_penalty`` λ or ``entropy_coef`` α set (options, not RSVG(0)'s; docs/frsvg.md) the policy
returns a third channel, the per-step actor-loss penalty λ · ½ mean_i μ_i² + α · log π(a|h), where
log π(a|h) = Σ_i [−ν_i²/2 − log σ_i − ln(2π)/2 − ln(1 − a_i² + 1e-6)] is the Gaussian's log-density
with the tanh correction (SAC's, with SB3's ε).
"""
from __future__ import annotations

import math

import numpy as np
import torch

from learned.ddpg.losses import mu_penalty_term
from learned.ddpg.nets import ACTION_DIM, Net, NetShape, State, actor_raw

from .config import FRSVGConfig

#: The actor's outputs: μ and log σ for each of the two action components.
ACTOR_OUT = 2 * ACTION_DIM


def mean_and_log_std(raw: torch.Tensor, cfg: FRSVGConfig, episodes_done: np.ndarray
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """(μ, log σ) of the raw actor outputs (M, …, 4) of agents with ``episodes_done`` (M,) finished
    episodes, log σ clamped to [``log_std_min``, ln cap(episodes)]."""
    mu = raw[..., :ACTION_DIM]
    cap = torch.from_numpy(cfg.log_std_cap(episodes_done).astype(np.float32))
    cap = cap.reshape((-1,) + (1,) * (raw.dim() - 1))
    log_std = torch.minimum(torch.clamp(raw[..., ACTION_DIM:] + cfg.log_std_init, min=cfg.log_std_min), cap)
    return mu, log_std


def squash(mu: torch.Tensor, log_std: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """a = tanh(μ + σ ν)."""
    return torch.tanh(mu + log_std.exp() * noise)


def log_prob(log_std: torch.Tensor, noise: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
    """log π(a|h) of a = tanh(μ + σν) (…, 2) → (…): the Gaussian's log-density at ν with the tanh correction."""
    gauss = -0.5 * noise ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    return (gauss - torch.log(1.0 - a ** 2 + 1e-6)).sum(dim=-1)


class StochasticPolicy:
    """The reparameterised policy π(h, ν) over sequences (the losses' ``policy``, :data:`learned.ddpg.losses.Policy`)."""

    def __init__(self, cfg: FRSVGConfig, episodes_done: np.ndarray) -> None:
        self.cfg, self.episodes_done = cfg, np.asarray(episodes_done)

    def __call__(self, net: Net, shape: NetShape, obs: torch.Tensor, state: State | None,
                 noise: torch.Tensor | None) -> tuple[torch.Tensor, State | None]:
        """Actions (M, B, T, 2) in [-1, 1]² of observation sequences (M, B, T, d) with noise (M, B, T, 2)."""
        if noise is None:
            raise ValueError("the stochastic policy needs its noise ν")
        raw, state = actor_raw(net, shape, obs, state)
        mu, log_std = mean_and_log_std(raw, self.cfg, self.episodes_done)
        a = squash(mu, log_std, noise)
        cfg = self.cfg
        if not (cfg.mu_penalty or cfg.entropy_coef):
            return a, state
        penalty = mu_penalty_term(mu, cfg.mu_penalty)
        if cfg.entropy_coef:
            penalty = penalty + cfg.entropy_coef * log_prob(log_std, noise, a)
        return torch.cat([a, penalty[..., None]], dim=-1), state
