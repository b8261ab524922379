"""A plain per-agent DDPG: nn.Linear / nn.LSTM modules holding one agent's weights, and its losses
written out from Algorithm 3 (misprints corrected) — the reference the batched trainer is tested
against (tests/test_ddpg.py) and timed against (benchmarks/ddpg.py); and the replay's sampling
with plain fancy indexing (:func:`ref_sample`)."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch
from torch import nn

from .nets import Net, NetShape, gate_order
from .replay import SequenceBatch, SequenceReplay


def _linear(net: Net, name: str, k: int) -> nn.Linear:
    """Agent k's layer ``name`` as an nn.Linear."""
    lin = nn.Linear(*net[f"{name}.w"].shape[1:])
    with torch.no_grad():
        lin.weight.copy_(net[f"{name}.w"][k].T)
        lin.bias.copy_(net[f"{name}.b"][k, 0])
    return lin


def _lstm(net: Net, k: int) -> nn.LSTM:
    """Agent k's LSTM as an nn.LSTM (gates back in its order; the summed bias as b_ih, b_hh = 0)."""
    w_ih = net["lstm.w_ih"][k]
    width = w_ih.shape[1] // 4
    back = torch.argsort(gate_order(width))
    cell = nn.LSTM(w_ih.shape[0], width, batch_first=True)
    with torch.no_grad():
        cell.weight_ih_l0.copy_(w_ih[:, back].T)
        cell.weight_hh_l0.copy_(net["lstm.w_hh"][k][:, back].T)
        cell.bias_ih_l0.copy_(net["lstm.b"][k, 0, back])
        cell.bias_hh_l0.zero_()
    return cell


class RefActor(nn.Module):
    """Agent k's actor as plain modules."""

    def __init__(self, net: Net, shape: NetShape, k: int) -> None:
        super().__init__()
        self.fc = nn.ModuleList(_linear(net, f"fc{i}", k) for i in range(len(shape.actor_hidden)))
        self.lstm = _lstm(net, k) if shape.lstm else None
        self.out = _linear(net, "out", k)

    def raw(self, obs: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:  # obs (B, T, d)
        """The output layer before squashing (FRSVG's μ and raw log σ)."""
        x = obs
        for f in self.fc:
            x = torch.relu(f(x))
        if self.lstm is not None:
            x, state = self.lstm(x, state)
        return self.out(x), state

    def forward(self, obs: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        """The deterministic action tanh(μ) (DDPG's μ(h); FRSVG's mean action)."""
        out, state = self.raw(obs, state)
        return torch.tanh(out[..., :2]), state


class RefCritic(nn.Module):
    """Agent k's critic as plain modules: ``history`` gives z_t, ``head`` Q([z_t, a_t])."""

    def __init__(self, net: Net, shape: NetShape, k: int) -> None:
        super().__init__()
        self.pre = nn.ModuleList(_linear(net, f"pre{i}", k) for i in range(len(shape.critic_pre))) if shape.lstm else []
        self.lstm = _lstm(net, k) if shape.lstm else None
        self.fc = nn.ModuleList(_linear(net, f"fc{i}", k) for i in range(len(shape.critic_hidden)))
        self.out = _linear(net, "out", k)

    def history(self, obs: torch.Tensor, state: Any = None) -> tuple[torch.Tensor, Any]:
        if self.lstm is None:
            return obs, None
        x = obs
        for f in self.pre:
            x = torch.relu(f(x))
        return self.lstm(x, state)

    def head(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        x = torch.cat([z, a], -1)
        for f in self.fc:
            x = torch.relu(f(x))
        return self.out(x)[..., 0]


def _run(fn: Callable[..., Any], obs: torch.Tensor, state: Any, split: int) -> torch.Tensor:
    """``fn`` over the time axis (dim 1), the state detached after ``split`` steps."""
    if split <= 0 or split >= obs.shape[1]:
        return fn(obs, state)[0]
    a, s = fn(obs[:, :split], state)
    s = None if s is None else (s[0].detach(), s[1].detach())
    return torch.cat([a, fn(obs[:, split:], s)[0]], 1)


def ref_losses(a: RefActor, c: RefCritic, at: RefActor, ct: RefCritic, obs: torch.Tensor, act: torch.Tensor,
               rew: torch.Tensor, term: torch.Tensor, train: torch.Tensor, gamma: float, states: Any,
               split: int, mu_penalty: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """One agent's critic and actor loss, written from Algorithm 3 (corrected) with plain modules;
    ``mu_penalty`` λ adds λ (μ_v² + μ_ϑ²) / 4 of the pre-squash mean per trained step to the actor loss."""
    t = act.shape[1]
    sa, sc = states
    with torch.no_grad():
        mu_t = _run(at, obs, sa, 0)
        z_t = _run(ct.history, obs, sc, 0)
        y = rew + gamma * (1 - term) * ct.head(z_t[:, 1:], mu_t[:, 1:])
    z = _run(c.history, obs[:, :t], sc, split)
    raw = _run(a.raw, obs[:, :t], sa, split)[..., :2]
    mu = torch.tanh(raw)
    n = train.sum().clamp(min=1)
    lc = (train * (c.head(z, act) - y) ** 2).sum() / n
    for p in c.parameters():
        p.requires_grad_(False)
    la = (train * (mu_penalty * (raw ** 2).sum(dim=-1) / 4 - c.head(z.detach(), mu))).sum() / n
    for p in c.parameters():
        p.requires_grad_(True)
    return lc, la


def stacked_name(name: str) -> str:
    """The stacked tensor's name of a plain module's parameter."""
    fixed = {"lstm.weight_ih_l0": "lstm.w_ih", "lstm.weight_hh_l0": "lstm.w_hh", "lstm.bias_ih_l0": "lstm.b"}
    if name in fixed:
        return fixed[name]
    layer, kind = name.rsplit(".", 1)
    return layer.replace(".", "") + (".w" if kind == "weight" else ".b")


def stacked_grad(name: str, grad: torch.Tensor) -> torch.Tensor:
    """A plain module parameter's gradient in the stacked tensor's layout (transposed weights, one
    (1, out) bias row, LSTM gates in :func:`learned.ddpg.nets.gate_order`)."""
    g = grad.T if grad.dim() == 2 else grad[None]
    if name.startswith("lstm."):
        g = g[:, gate_order(g.shape[1] // 4)]
    return g


def ref_sample(r: SequenceReplay, u: np.ndarray, mode: str, length: int, burn_in: int = 0) -> SequenceBatch:
    """:meth:`SequenceReplay.sample` written with plain (rows, slots) fancy indexing: the reference its
    flat gathers are tested (tests/test_ddpg.py) and timed (benchmarks/replay.py) against."""
    a = r.allocated
    rows = np.arange(r.agents)[:, None]
    slot = np.floor(u * r.size[:, None]).astype(np.int64)
    slot = np.where(r.valid[rows, slot] == 1, slot, (slot - 1) % a)
    ep = r.ep[rows, slot]
    start = (slot - r.t[rows, slot]) % a if mode == "episode" else slot
    steps = int(length) if mode == "episode" else int(length) + int(burn_in)
    offset = np.arange(steps + 1)
    idx = (start[:, :, None] + offset) % a
    newest = ((r.pos[:, None] - 1) % a - start) % a
    r3 = rows[:, :, None]
    same = (r.ep[r3, idx] == ep[:, :, None]) & (offset <= newest[:, :, None])
    mask = same[:, :, :-1] & (r.valid[r3, idx[:, :, :-1]] == 1)
    if mode == "episode":
        last = int(np.flatnonzero(mask.any(axis=(0, 1))).max()) + 1 if mask.any() else 1
        idx, mask = idx[:, :, : last + 1], mask[:, :, :last]
        train = mask
    else:
        train = mask & ((r.t[rows, start] == 0)[:, :, None] | (np.arange(steps) >= burn_in))
    ti = idx[:, :, :-1]
    state = r.state[rows, start] if (r.state is not None and mode == "window") else None
    return SequenceBatch(r.obs[r3, idx], r.act[r3, ti], r.rew[r3, ti], r.term[r3, ti].astype(np.float32),
                         mask, train, state)
