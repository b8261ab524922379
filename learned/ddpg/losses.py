"""The actor-critic losses of M agents on their sequence batches: DDPG's (Algorithm 3 with its
misprints corrected) and, with a stochastic ``policy`` and its noise, FRSVG's (:mod:`learned.frsvg.losses`).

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

With a stochastic policy a = π(h, ν) (FRSVG, RSVG(0)) the target reads π'(h_{t+1}, ν'_{t+1}) and
the actor loss Q(h_t, π(h_t, ν_t)), each with its own given noise; DDPG's policy ignores the noise.
A policy may return more than the two action components: the extra channels are per-step penalties
(FRSVG's optional regularisers, docs/frsvg.md) added to the actor loss, ``Σ train (p_t − Q) / Σ train``,
and ignored in the target.

Window BPTT: the sequence starts from the stored state; the first ``split`` steps (the burn-in)
are run, then the state is detached (no gradient flows from the trained steps into the burn-in,
as in R2D2) and the rest is run.
"""
from __future__ import annotations

from typing import Callable

import torch

from .nets import ACTION_DIM, Net, NetShape, State, actor, actor_raw, critic_head, critic_history

#: An actor over sequences: (net, shape, obs (M, B, T, d), first state, noise (M, B, T, 2) or None)
#: → (actions in [-1, 1]² (M, B, T, 2), last state); channels after the first two are per-step actor-loss
#: penalties (module docstring).
Policy = Callable[[Net, NetShape, torch.Tensor, "State | None", "torch.Tensor | None"],
                  tuple[torch.Tensor, "State | None"]]


def deterministic(net: Net, shape: NetShape, obs: torch.Tensor, state: State | None,
                  noise: torch.Tensor | None) -> tuple[torch.Tensor, State | None]:
    """DDPG's μ(h): the actor's deterministic action (``noise`` unused)."""
    return actor(net, shape, obs, state)


def mu_penalty_term(mu: torch.Tensor, mu_penalty: float) -> torch.Tensor:
    """The per-step μ penalty λ · ½ mean_i μ_i² of pre-squash means μ (…, 2) → (…) (DDPG's and FRSVG's)."""
    return mu_penalty * 0.5 * (mu ** 2).mean(dim=-1)


def penalised(mu_penalty: float) -> Policy:
    """DDPG's μ(h) with the per-step actor-loss penalty λ · ½ mean_i μ_i² on the pre-squash mean μ
    (``mu_penalty`` λ; original SAC's regulariser) as its third channel: it keeps μ off tanh's flat
    ends, where ∂a/∂μ = 1 − tanh²μ vanishes and the critic's gradient no longer moves the actor."""
    def policy(net: Net, shape: NetShape, obs: torch.Tensor, state: State | None,
               noise: torch.Tensor | None) -> tuple[torch.Tensor, State | None]:
        raw, state = actor_raw(net, shape, obs, state)
        mu = raw[..., :ACTION_DIM]
        return torch.cat([torch.tanh(mu), mu_penalty_term(mu, mu_penalty)[..., None]], dim=-1), state
    return policy


def _cut(x: torch.Tensor | None, lo: int, hi: int | None) -> torch.Tensor | None:
    return None if x is None else x[:, :, lo:hi]


def unroll(fn: Callable[..., tuple[torch.Tensor, State | None]], obs: torch.Tensor, state: State | None,
           split: int, noise: torch.Tensor | None = None) -> torch.Tensor:
    """``fn(obs, state, noise)`` over the time axis, the state detached after the first ``split`` steps."""
    if split <= 0 or split >= obs.shape[2]:
        return fn(obs, state, noise)[0]
    first, s = fn(obs[:, :, :split], state, _cut(noise, 0, split))
    s = None if s is None else (s[0].detach(), s[1].detach())
    return torch.cat([first, fn(obs[:, :, split:], s, _cut(noise, split, None))[0]], dim=2)


def n_step_targets(rew: torch.Tensor, term: torch.Tensor, train: torch.Tensor, q_next: torch.Tensor, gamma: float,
                   n: int) -> torch.Tensor:
    """n-step targets (M, B, T): ``y_t = Σ_{i<k} γ^i r_{t+i} + γ^k (1 − terminal_{t+k−1}) Q'(h_{t+k})``
    with k = n, cut short where the sequence's trained steps end (the episode's end: a terminal
    bootstraps nothing, a step-cap end bootstraps from its last observation) or the window does
    (R2D2's n-step return inside a sequence; no off-policy correction, as R2D2). ``q_next[..., j]``
    is ``Q'(h_{j+1})``; ``train`` the loss mask, contiguous from any trained step to the sequence's
    last trained step (sequences stay inside one episode). Steps not trained get a finite filler."""
    t = rew.shape[-1]
    y = torch.zeros_like(rew)
    disc = 1.0
    alive = torch.ones_like(rew)
    boot = torch.zeros_like(rew)        # γ^k (1 − terminal) Q' at the last step taken so far
    for i in range(min(n, t)):
        r_i, term_i, q_i = (torch.nn.functional.pad(x[..., i:], (0, i)) for x in (rew, term, q_next))
        take = alive * torch.nn.functional.pad(train[..., i:], (0, i))
        y = y + take * disc * r_i
        disc = disc * gamma
        boot = torch.where(take > 0, disc * (1.0 - term_i) * q_i, boot)
        alive = take * (1.0 - term_i)
    return y + boot


def actor_critic_losses(online_actor: Net, online_critic: Net, target_actor: Net, target_critic: Net,
                        shape: NetShape, obs: torch.Tensor, act: torch.Tensor, rew: torch.Tensor, term: torch.Tensor,
                        train: torch.Tensor, gamma: float, states: tuple[State | None, State | None] = (None, None),
                        split: int = 0, policy: Policy = deterministic,
                        noise: tuple[torch.Tensor | None, torch.Tensor | None] = (None, None),
                        n_step: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-agent (critic loss, actor loss), each (M,). obs (M, B, T + 1, d); act (M, B, T, 2);
    rew, term, train (M, B, T) float; ``states``: the actor's and critic's first states (None: zero);
    ``noise``: the target policy's (M, B, T + 1, 2) and the online policy's (M, B, T, 2) (module docstring);
    ``n_step``: the critic's targets are n-step returns (:func:`n_step_targets`)."""
    a_state, c_state = states
    t = act.shape[2]
    with torch.no_grad():
        if shape.lstm:
            a_next = unroll(lambda o, s, n: policy(target_actor, shape, o, s, n), obs, a_state, 0, noise[0])[:, :, 1:]
        else:
            # Feed-forward: μ'(o_{t+1}) needs only o_1 … o_T (the rows are computed independently:
            # the same numbers as over o_0 … o_T, a third less target work).
            a_next = policy(target_actor, shape, obs[:, :, 1:], None, _cut(noise[0], 1, None))[0]
        z_t = unroll(lambda o, s, n: critic_history(target_critic, shape, o, s), obs, c_state, 0)
        q_next = critic_head(target_critic, shape, z_t[:, :, 1:], a_next[..., :ACTION_DIM])
        y = rew + gamma * (1.0 - term) * q_next if n_step == 1 else n_step_targets(rew, term, train, q_next, gamma, n_step)
    o = obs[:, :, :t]
    z = unroll(lambda x, s, n: critic_history(online_critic, shape, x, s), o, c_state, split)
    a_pi = unroll(lambda x, s, n: policy(online_actor, shape, x, s, n), o, a_state, split, noise[1])
    n = train.sum(dim=(1, 2)).clamp(min=1.0)
    q = critic_head(online_critic, shape, z, act)
    critic_loss = (train * (q - y) ** 2).sum(dim=(1, 2)) / n
    frozen = {k: v.detach() for k, v in online_critic.items()}
    q_pi = critic_head(frozen, shape, z.detach(), a_pi[..., :ACTION_DIM])
    if a_pi.shape[-1] > ACTION_DIM:
        q_pi = q_pi - a_pi[..., ACTION_DIM:].sum(dim=-1)
    actor_loss = -(train * q_pi).sum(dim=(1, 2)) / n
    return critic_loss, actor_loss


def ddpg_losses(online_actor: Net, online_critic: Net, target_actor: Net, target_critic: Net, shape: NetShape,
                obs: torch.Tensor, act: torch.Tensor, rew: torch.Tensor, term: torch.Tensor, train: torch.Tensor,
                gamma: float, states: tuple[State | None, State | None] = (None, None), split: int = 0,
                mu_penalty: float = 0.0, n_step: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """DDPG's per-agent (critic loss, actor loss): :func:`actor_critic_losses` with μ(h) (and the
    μ penalty λ = ``mu_penalty`` when it is not 0; n-step critic targets for ``n_step`` > 1)."""
    return actor_critic_losses(online_actor, online_critic, target_actor, target_critic, shape, obs, act, rew, term,
                               train, gamma, states, split, penalised(mu_penalty) if mu_penalty else deterministic,
                               (None, None), n_step)
