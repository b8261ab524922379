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
from typing import NamedTuple, Sequence, Union

import numpy as np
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


class HotInput(NamedTuple):
    """A 0/1 network input given by the columns of its ones: ``cols`` (M, K, n) int64 of an
    input of width ``width``, column block j below block j + 1 (:class:`InputTable`)."""

    cols: torch.Tensor
    width: int


NetInput = Union[torch.Tensor, HotInput]


def _stacked_columns(x: HotInput) -> torch.Tensor:
    """(M·K, n) row indices of the ones into the agents' weights stacked as (M·width, ·)."""
    m, k, n = x.cols.shape
    return (x.cols + (torch.arange(m) * x.width).view(m, 1, 1)).reshape(m * k, n)


def first_layer(w: torch.Tensor, b: torch.Tensor, x: NetInput) -> torch.Tensor:
    """``b + x @ w`` for the stacked agents: a matrix product, or for a :class:`HotInput` the sum
    of ``w``'s rows at its ones, then the bias, which are the same numbers (the product's terms at
    the zeros are exact zeros; ``tests/test_dqn.py`` checks the bits against it)."""
    if not isinstance(x, HotInput):
        return torch.baddbmm(b, x, w)
    m, k, n = x.cols.shape
    flat = _stacked_columns(x)
    rows = w.reshape(m * x.width, -1)
    h = rows.index_select(0, flat[:, 0])
    for j in range(1, n):
        h = h + rows.index_select(0, flat[:, j])
    return h.view(m, k, -1).add_(b)


def first_layer_grad(x: NetInput, g: torch.Tensor) -> torch.Tensor:
    """``xᵀ g`` per agent (the first weight's gradient): a matrix product, or for a
    :class:`HotInput` the rows of ``g`` added at the ones' columns in batch order (the same sums
    in the same order, as the disjoint column blocks make each column's terms come from one block)."""
    if not isinstance(x, HotInput):
        return torch.bmm(x.transpose(1, 2), g)
    m, k, n = x.cols.shape
    flat = _stacked_columns(x)
    out = torch.zeros(m * x.width, g.shape[-1])
    gf = g.reshape(m * k, -1)
    for j in range(n):
        out.index_add_(0, flat[:, j], gf)
    return out.view(m, x.width, -1)


def mlp(params: Params, x: NetInput) -> torch.Tensor:
    """Stacked MLP with ReLU between layers: x (M, K, in) -> (M, K, out)."""
    n = len(params) // 2
    x = first_layer(params[0], params[1], x)
    for i in range(1, n):
        x = torch.relu(x)
        x = torch.baddbmm(params[2 * i + 1], x, params[2 * i])
    return x


class InputTable:
    """The network input of every state id: the observation table (num_states, d) and, when the
    head is ``action-out`` and the table is 0/1 with its ones in fixed, disjoint column blocks
    (the one-hot row-and-column input), those columns, so the first layer is a row lookup
    (:func:`first_layer`: same numbers, a fifth of the update's time at M = 50 on env2)."""

    def __init__(self, table: torch.Tensor, head: str) -> None:
        self.table = table
        self.cols = hot_columns(table.numpy()) if head == "action-out" else None

    def __call__(self, states: torch.Tensor) -> NetInput:
        """Inputs at state ids ``states`` (M, K) int64 -> (M, K, d) or a :class:`HotInput`."""
        if self.cols is None:
            return self.table[states]
        return HotInput(self.cols[states], self.table.shape[1])

    def every_state(self, m: int) -> NetInput:
        """Every state's input for each of ``m`` agents: (m, num_states, d)."""
        return self(torch.arange(self.table.shape[0]).expand(m, -1))


def hot_columns(table: np.ndarray) -> torch.Tensor | None:
    """(num_states, n) columns of the ones of a 0/1 ``table`` with n ones in every row, the j-th
    one of every row left of every row's (j + 1)-th; None for any other table."""
    ones = table == 1
    if not (ones | (table == 0)).all():
        return None
    n = ones.sum(1)
    if n.size == 0 or n.min() != n.max() or n[0] == 0:
        return None
    cols = np.nonzero(ones)[1].reshape(len(table), int(n[0]))
    if (cols[:, :-1].max(0) >= cols[:, 1:].min(0)).any():
        return None
    return torch.from_numpy(cols.astype(np.int64))


_DXDY = torch.from_numpy(MOVE_DXDY)


def head_input(head: str, pos: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """Network input for Q(s, a) of the taken actions: the observations pos (M, K, d) (action-out)
    or [pos, dx, dy] (M, K, d + 2) (action-in)."""
    return pos if head == "action-out" else torch.cat([pos, _DXDY[actions]], dim=-1)


def forward(params: Params, x: NetInput) -> tuple[list[NetInput], torch.Tensor]:
    """The stacked MLP's forward pass keeping what the backward pass needs: (the input of every
    layer, the output (M, K, out))."""
    n = len(params) // 2
    acts: list[NetInput] = [x]
    h = first_layer(params[0], params[1], x)
    for i in range(1, n):
        h = h.relu_()
        acts.append(h)
        h = torch.baddbmm(params[2 * i + 1], h, params[2 * i])
    return acts, h


def _rows(x: NetInput, b: int) -> NetInput:
    """The first ``b`` rows (second axis) of a layer input."""
    return HotInput(x.cols[:, :b], x.width) if isinstance(x, HotInput) else x[:, :b]


def td_grads(params: Params, head: str, x: NetInput, actions: torch.Tensor, y: torch.Tensor,
             loss: str = "squared", fwd: tuple[list[NetInput], torch.Tensor] | None = None
             ) -> tuple[torch.Tensor, Params]:
    """Per-agent mean TD loss and its exact gradient, by a hand-written backward pass.

    x is :func:`head_input`, actions (M, B) int64, y (M, B) the TD targets. Returns the (M,)
    losses (squared error, eq. 4, or Huber with δ = 1) and the gradient of their sum with
    respect to every stacked parameter. Same numbers as autograd on :func:`q_taken` (the
    equivalence test checks it against a plain nn.Module); written out because it skips
    autograd's graph bookkeeping (a third of the update time at M = 100). ``fwd``: the
    :func:`forward` pass of ``x`` already made, possibly of more rows (the first B are used).
    """
    n = len(params) // 2
    b = y.shape[1]
    acts, h = forward(params, x) if fwd is None else fwd
    acts, h = [_rows(a, b) for a in acts], h[:, :b]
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
        grads[2 * i] = first_layer_grad(acts[0], g) if i == 0 else torch.bmm(acts[i].transpose(1, 2), g)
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
