"""The DDPG losses of M agents on their sequence batches (Algorithm 3 with its misprints corrected).

Per agent, over its B sequences of T steps (``train`` the loss mask; docs/ddpg.md):

* target ``y_t = r_t + γ (1 − terminal_t) Q'(h_{t+1}, μ'(h_{t+1}))``, both target networks run
  over o_0 … o_T from the sequence's first state;
* critic loss ``L = Σ train (y_t − Q(h_t, a_t))² / Σ train`` (Algorithm 3 line 15 multiplies the
  error by ∂Q/∂θ inside the sum: a misprint, that factor is the loss's gradient, not the loss);
* actor loss ``−Σ train Q(h_t, μ(h_t)) / Σ train`` with the critic's parameters held fixed, whose
  gradient is eq. (7)'s ``∂Q/∂a · ∂μ/∂θ^μ`` by BPTT (line 16's ``μ(h|θ^{μ'})`` is a misprint:
  the gradient is that of the online actor θ^μ, not of the target θ^{μ'}).

Both losses come from one forward pass before either network steps (the critic's history z_t is
shared); the gradients of their sum are each network's own, since the actor loss sees the critic
through detached parameters and the critic loss sees no online actor.

Window BPTT: the sequence starts from the stored state; the first ``split`` steps (the burn-in)
are run, then the state is detached (no gradient flows from the trained steps into the burn-in,
as in R2D2) and the rest is run.
"""
from __future__ import annotations

from typing import Callable

import torch

from .nets import Net, NetShape, State, actor, critic_head, critic_history


def unroll(fn: Callable[..., tuple[torch.Tensor, State | None]], obs: torch.Tensor, state: State | None,
           split: int) -> torch.Tensor:
    """``fn(obs, state)`` over the time axis, the state detached after the first ``split`` steps."""
    if split <= 0 or split >= obs.shape[2]:
        return fn(obs, state)[0]
    first, s = fn(obs[:, :, :split], state)
    s = None if s is None else (s[0].detach(), s[1].detach())
    return torch.cat([first, fn(obs[:, :, split:], s)[0]], dim=2)


def ddpg_losses(online_actor: Net, online_critic: Net, target_actor: Net, target_critic: Net, shape: NetShape,
                obs: torch.Tensor, act: torch.Tensor, rew: torch.Tensor, term: torch.Tensor, train: torch.Tensor,
                gamma: float, states: tuple[State | None, State | None] = (None, None), split: int = 0
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-agent (critic loss, actor loss), each (M,). obs (M, B, T + 1, d); act (M, B, T, 2);
    rew, term, train (M, B, T) float; ``states``: the actor's and critic's first states (None: zero)."""
    a_state, c_state = states
    t = act.shape[2]
    with torch.no_grad():
        mu_t = unroll(lambda o, s: actor(target_actor, shape, o, s), obs, a_state, 0)
        z_t = unroll(lambda o, s: critic_history(target_critic, shape, o, s), obs, c_state, 0)
        q_next = critic_head(target_critic, shape, z_t[:, :, 1:], mu_t[:, :, 1:])
        y = rew + gamma * (1.0 - term) * q_next
    o = obs[:, :, :t]
    z = unroll(lambda x, s: critic_history(online_critic, shape, x, s), o, c_state, split)
    mu = unroll(lambda x, s: actor(online_actor, shape, x, s), o, a_state, split)
    n = train.sum(dim=(1, 2)).clamp(min=1.0)
    q = critic_head(online_critic, shape, z, act)
    critic_loss = (train * (q - y) ** 2).sum(dim=(1, 2)) / n
    frozen = {k: v.detach() for k, v in online_critic.items()}
    q_mu = critic_head(frozen, shape, z.detach(), mu)
    actor_loss = -(train * q_mu).sum(dim=(1, 2)) / n
    return critic_loss, actor_loss
