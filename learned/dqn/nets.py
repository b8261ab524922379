"""M independent Q networks as stacked tensors, and an Adam that keeps them independent.

Layer ``i`` of all agents is one weight tensor (M, in, out) and one bias (M, 1, out); a forward
pass is a chain of ``torch.baddbmm``, the TD gradient a hand-written backward pass
(:func:`td_grads`). Nothing couples agents: the loss is a sum of per-agent losses, so each
agent's gradient is its own, and Adam is elementwise (all agents update at every step, so they
share its step count; agents that finish leave the stacked tensors, see the trainer).

Heads: ``action-out`` maps the observation [x, y] to 8 Q values; ``action-in`` (the paper's) maps
[x, y, dx, dy] to one Q value, evaluated for the 8 unit steps to get all Q values. Under the entry
RS reading the observation is [x, y, j] (``obs_dim`` 3): 3 inputs (action-out) or 5 (action-in).
"""
from __future__ import annotations

import math
from typing import Sequence

import torch

from learned.gridenv import MOVE_DXDY

Params = list[torch.Tensor]  # [W0, b0, W1, b1, ...]


def layer_sizes(head: str, hidden: Sequence[int], obs_dim: int = 2) -> list[int]:
    """Input, hidden and output widths of a head on observations of width ``obs_dim``."""
    return ([obs_dim + 2] if head == "action-in" else [obs_dim]) + list(hidden) + ([1] if head == "action-in" else [8])


def init_agent_params(seed: int, sizes: Sequence[int]) -> Params:
    """One agent's weights, PyTorch's nn.Linear default law U(±1/sqrt(fan_in)), from its own seed.

    Weights are (in, out) (transposed with respect to nn.Linear), biases (1, out).
    """
    g = torch.Generator().manual_seed(int(seed))
    out: Params = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        bound = 1.0 / math.sqrt(fan_in)
        out.append(torch.empty(fan_in, fan_out).uniform_(-bound, bound, generator=g))
        out.append(torch.empty(1, fan_out).uniform_(-bound, bound, generator=g))
    return out


def stack_params(per_agent: Sequence[Params]) -> Params:
    """Stack M agents' parameter lists into (M, ...) tensors."""
    return [torch.stack([p[i] for p in per_agent]).contiguous() for i in range(len(per_agent[0]))]


def mlp(params: Params, x: torch.Tensor) -> torch.Tensor:
    """Stacked MLP with ReLU between layers: x (M, K, in) -> (M, K, out)."""
    n = len(params) // 2
    for i in range(n):
        x = torch.baddbmm(params[2 * i + 1], x, params[2 * i])
        if i < n - 1:
            x = torch.relu(x)
    return x


_DXDY = torch.from_numpy(MOVE_DXDY)


def head_input(head: str, pos: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Network input for Q(s, a) of the taken actions: the observations pos (M, K, d) (action-out)
    or [pos, dx, dy] (M, K, d + 2) (action-in)."""
    return pos if head == "action-out" else torch.cat([pos, _DXDY[actions]], dim=-1)


def td_grads(params: Params, head: str, x: torch.Tensor, actions: torch.Tensor, y: torch.Tensor,
             loss: str = "squared") -> tuple[torch.Tensor, Params]:
    """Per-agent mean TD loss and its exact gradient, by a hand-written backward pass.

    x is :func:`head_input`, actions (M, B) int64, y (M, B) the TD targets. Returns the (M,)
    losses (squared error, eq. 4, or Huber with δ = 1) and the gradient of their sum with
    respect to every stacked parameter. Same numbers as autograd on :func:`q_taken` (the
    equivalence test checks it against a plain nn.Module); written out because it skips
    autograd's graph bookkeeping (a third of the update time at M = 100).
    """
    n = len(params) // 2
    acts = [x]
    h = x
    for i in range(n):
        h = torch.baddbmm(params[2 * i + 1], h, params[2 * i])
        if i < n - 1:
            h = h.relu_()
            acts.append(h)
    b = y.shape[1]
    q = h.gather(2, actions[:, :, None])[:, :, 0] if head == "action-out" else h[:, :, 0]
    td = q - y
    if loss == "huber":
        a = td.abs()
        per_agent = torch.where(a < 1.0, 0.5 * td * td, a - 0.5).mean(1)
        dq = td.clamp(-1.0, 1.0) / b
    else:
        per_agent = (td * td).mean(1)
        dq = td * (2.0 / b)
    grads: Params = [torch.empty(0)] * len(params)
    if head == "action-out":
        g = torch.zeros_like(h).scatter_(2, actions[:, :, None], dq[:, :, None])
    else:
        g = dq[:, :, None]
    for i in range(n - 1, -1, -1):
        grads[2 * i] = torch.bmm(acts[i].transpose(1, 2), g)
        grads[2 * i + 1] = g.sum(1, keepdim=True)
        if i == 0:
            break
        # ReLU backward on the layer's output (autograd's own kernel).
        g = torch.ops.aten.threshold_backward(torch.bmm(g, params[2 * i].transpose(1, 2)), acts[i], 0.0)
    return per_agent, grads


def q_all(params: Params, head: str, pos: torch.Tensor) -> torch.Tensor:
    """Q values of the 8 actions at observations pos (M, K, d) -> (M, K, 8)."""
    if head == "action-out":
        return mlp(params, pos)
    m, k, d = pos.shape
    x = torch.cat([pos[:, :, None, :].expand(m, k, 8, d), _DXDY.expand(m, k, 8, 2)], dim=-1)
    return mlp(params, x.reshape(m, k * 8, d + 2)).reshape(m, k, 8)


def q_taken(params: Params, head: str, pos: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Q(s, a) for the taken actions: observations pos (M, K, d), actions (M, K) int64 -> (M, K)."""
    if head == "action-out":
        return mlp(params, pos).gather(2, actions[:, :, None])[:, :, 0]
    x = torch.cat([pos, _DXDY[actions]], dim=-1)
    return mlp(params, x)[:, :, 0]


def make_optimizer(params: Params, lr: float, betas: tuple[float, float], eps: float) -> torch.optim.Optimizer:
    """Adam over the stacked parameters: elementwise, so each agent's update depends only on its own
    gradients and moments (no global norm clipping or other coupling). The fused CPU kernel does
    it in one pass over the weights."""
    return torch.optim.Adam(params, lr=lr, betas=betas, eps=eps, fused=True)
