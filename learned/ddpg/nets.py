"""M independent actors and critics as stacked tensors: linear layers and an LSTM by bmm over agents.

Every parameter is one tensor with the agent first: a linear layer's weight (M, in, out) and bias
(M, 1, out), applied by ``torch.baddbmm``; the LSTM's input weight (M, in, 4H), recurrent weight
(M, H, 4H) and one bias (M, 1, 4H) (``nn.LSTM``'s two biases summed), gates in the order (input,
forget, output, cell) (:func:`gate_order`), its time loop with a hand-written backward pass
(:class:`_SequenceLSTM`). Nothing couples agents: every loss is a sum of per-agent losses.

Actor μ(h) (paper Fig. 9): o_t (40) → FC → FC (ReLU) → LSTM → linear (2) → tanh, a point of the
normalised box [-1, 1]² (:func:`to_env_action` maps it to v ∈ [0, v_max], ϑ ∈ [−π, π]). Feed-forward
(``lstm = 0``): the FC layers on o_t alone.

Critic Q(h, a) (the paper does not say how the critic sees the history): the history enters
through the critic's own LSTM over the observations, z_t = LSTM(FC(o_1..o_t)), and the action
after it: Q = MLP([z_t, a_t]). So z_t is computed once per sequence for both Q(h_t, a_t) and
Q(h_t, μ(h_t)); the previous actions are in the history through the speed input (the last v).
Feed-forward: z_t = o_t, i.e. Q = MLP([o_t, a_t]), SB3's TD3/DDPG critic.

Initialisation: PyTorch's defaults (nn.Linear's and nn.LSTM's U(±1/sqrt(fan))) from the agent's
own seed, so the plain-module reference in the tests is a copy of the same numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

Net = dict[str, torch.Tensor]      # name -> stacked (M, ...) tensor
State = tuple[torch.Tensor, torch.Tensor]   # (h, c), each (M, B, H)

ACTION_DIM = 2


@dataclass(frozen=True)
class NetShape:
    """Layer widths of one agent's actor and critic."""

    obs_dim: int
    actor_hidden: tuple[int, ...]
    lstm: int
    critic_pre: tuple[int, ...]
    critic_hidden: tuple[int, ...]
    actor_out: int = ACTION_DIM     # the actor's output width: μ (DDPG) or μ and log σ (FRSVG, 2 × 2)

    def actor_layers(self) -> list[tuple[str, int, int]]:
        """(name, in, out) of the actor's parameters, in initialisation order."""
        out, w = [], self.obs_dim
        for i, h in enumerate(self.actor_hidden):
            out.append((f"fc{i}", w, h))
            w = h
        if self.lstm:
            out.append(("lstm", w, self.lstm))
            w = self.lstm
        out.append(("out", w, self.actor_out))
        return out

    def critic_layers(self) -> list[tuple[str, int, int]]:
        out, w = [], self.obs_dim
        if self.lstm:
            for i, h in enumerate(self.critic_pre):
                out.append((f"pre{i}", w, h))
                w = h
            out.append(("lstm", w, self.lstm))
            w = self.lstm
        w += ACTION_DIM
        for i, h in enumerate(self.critic_hidden):
            out.append((f"fc{i}", w, h))
            w = h
        out.append(("out", w, 1))
        return out


def _init(layers: list[tuple[str, int, int]], seed: int) -> Net:
    """One agent's parameters from its own seed (PyTorch's default laws, module docstring)."""
    g = torch.Generator().manual_seed(int(seed))
    net: Net = {}
    for name, fan_in, width in layers:
        if name == "lstm":
            k = 1.0 / math.sqrt(width)
            net["lstm.w_ih"] = torch.empty(fan_in, 4 * width).uniform_(-k, k, generator=g)
            net["lstm.w_hh"] = torch.empty(width, 4 * width).uniform_(-k, k, generator=g)
            b_ih = torch.empty(1, 4 * width).uniform_(-k, k, generator=g)
            b_hh = torch.empty(1, 4 * width).uniform_(-k, k, generator=g)
            net["lstm.b"] = b_ih + b_hh
            order = gate_order(width)
            for key in ("lstm.w_ih", "lstm.w_hh", "lstm.b"):
                net[key] = net[key][:, order].contiguous()
        else:
            k = 1.0 / math.sqrt(fan_in)
            net[f"{name}.w"] = torch.empty(fan_in, width).uniform_(-k, k, generator=g)
            net[f"{name}.b"] = torch.empty(1, width).uniform_(-k, k, generator=g)
    return net


def init_nets(shape: NetShape, actor_seeds: Sequence[int], critic_seeds: Sequence[int]) -> tuple[Net, Net]:
    """Stacked actor and critic parameters of M agents, agent k initialised from its seeds."""
    actors = [_init(shape.actor_layers(), s) for s in actor_seeds]
    critics = [_init(shape.critic_layers(), s) for s in critic_seeds]
    return stack(actors), stack(critics)


def stack(per_agent: Sequence[Net]) -> Net:
    return {k: torch.stack([n[k] for n in per_agent]).contiguous() for k in per_agent[0]}


def select(net: Net, rows: torch.Tensor) -> Net:
    """The agents at ``rows`` (a copy)."""
    return {k: v[rows].detach().clone() for k, v in net.items()}


def _linear(net: Net, name: str, x: torch.Tensor) -> torch.Tensor:
    """x (M, K, in) → (M, K, out)."""
    return torch.baddbmm(net[f"{name}.b"], x, net[f"{name}.w"])


def _mlp(net: Net, prefix: str, n: int, x: torch.Tensor) -> torch.Tensor:
    for i in range(n):
        x = torch.relu(_linear(net, f"{prefix}{i}", x))
    return x


def zero_state(m: int, b: int, width: int) -> State:
    return torch.zeros(m, b, width), torch.zeros(m, b, width)


def gate_order(width: int) -> torch.Tensor:
    """Column permutation from ``nn.LSTM``'s gate order (i, f, g, o) to this module's (i, f, o, g),
    which puts the three sigmoid gates side by side (one sigmoid call per step)."""
    i = torch.arange(width)
    return torch.cat([i, i + width, i + 3 * width, i + 2 * width])


class _SequenceLSTM(torch.autograd.Function):
    """The batched LSTM's time loop with a hand-written backward pass (BPTT).

    Same numbers as autograd through the per-step ops (gradcheck in the tests), at about half the
    cost: autograd's per-op graph bookkeeping is most of the time of these small per-step kernels.
    Inputs: the input projections of all steps xg (M, B, T, 4H) (bias included), the first state
    h0, c0 (M, B, H) and the recurrent weight (M, H, 4H); outputs h of every step and the last (h, c).
    """

    @staticmethod
    def forward(ctx, xg, h0, c0, w_hh):  # type: ignore[override]
        m, b, t, g4 = xg.shape
        hw = g4 // 4
        act = torch.empty_like(xg)          # σ(i), σ(f), σ(o), tanh(g)
        cs = xg.new_empty(m, b, t, hw)
        hs = xg.new_empty(m, b, t, hw)
        h, c = h0, c0
        for k in range(t):
            g = torch.baddbmm(xg[:, :, k], h, w_hh)
            a = act[:, :, k]
            torch.sigmoid(g[..., : 3 * hw], out=a[..., : 3 * hw])
            torch.tanh(g[..., 3 * hw:], out=a[..., 3 * hw:])
            c = torch.addcmul(a[..., hw:2 * hw] * c, a[..., :hw], a[..., 3 * hw:])
            cs[:, :, k] = c
            h = a[..., 2 * hw:3 * hw] * torch.tanh(c)
            hs[:, :, k] = h
        ctx.save_for_backward(act, cs, hs, h0, c0, w_hh)
        return hs, h, c

    @staticmethod
    def backward(ctx, dout, dh_last, dc_last):  # type: ignore[override]
        act, cs, hs, h0, c0, w_hh = ctx.saved_tensors
        m, b, t, g4 = act.shape
        hw = g4 // 4
        tc = torch.tanh(cs)
        dtc = 1 - tc * tc
        deriv = torch.empty_like(act)       # derivative of each gate's activation
        s = act[..., : 3 * hw]
        torch.mul(s, 1 - s, out=deriv[..., : 3 * hw])
        gg = act[..., 3 * hw:]
        torch.sub(1, gg * gg, out=deriv[..., 3 * hw:])
        da = torch.empty_like(act)
        dh_next = dh_last if dh_last is not None else act.new_zeros(m, b, hw)
        dc_next = dc_last if dc_last is not None else act.new_zeros(m, b, hw)
        w_t = w_hh.transpose(1, 2).contiguous()
        for k in range(t - 1, -1, -1):
            a = act[:, :, k]
            dh = dout[:, :, k] + dh_next if dout is not None else dh_next
            d = da[:, :, k]
            torch.mul(dh, tc[:, :, k], out=d[..., 2 * hw:3 * hw])
            dc = torch.addcmul(dc_next, dh * a[..., 2 * hw:3 * hw], dtc[:, :, k])
            torch.mul(dc, a[..., 3 * hw:], out=d[..., :hw])
            torch.mul(dc, cs[:, :, k - 1] if k > 0 else c0, out=d[..., hw:2 * hw])
            torch.mul(dc, a[..., :hw], out=d[..., 3 * hw:])
            d.mul_(deriv[:, :, k])
            dc_next = dc * a[..., hw:2 * hw]
            dh_next = torch.bmm(d, w_t)
        h_prev = torch.cat([h0[:, :, None], hs[:, :, :-1]], 2).reshape(m, b * t, hw)
        dw = torch.bmm(h_prev.transpose(1, 2), da.reshape(m, b * t, g4))
        return da, dh_next, dc_next, dw


def lstm(net: Net, x: torch.Tensor, state: State) -> tuple[torch.Tensor, State]:
    """The batched LSTM over a sequence: x (M, B, T, in), state (h, c) each (M, B, H) →
    outputs (M, B, T, H) and the final state. The input projection of all T steps is one bmm."""
    m, b, t, d = x.shape
    w_hh = net["lstm.w_hh"]
    xg = torch.baddbmm(net["lstm.b"], x.reshape(m, b * t, d), net["lstm.w_ih"]).reshape(m, b, t, -1)
    out, h, c = _SequenceLSTM.apply(xg, state[0], state[1], w_hh)
    return out, (h, c)


def _seq(net: Net, name: str, x: torch.Tensor) -> torch.Tensor:
    """A linear layer on (M, B, T, in)."""
    m, b, t, d = x.shape
    return _linear(net, name, x.reshape(m, b * t, d)).reshape(m, b, t, -1)


def actor_raw(net: Net, shape: NetShape, obs: torch.Tensor, state: State | None = None
              ) -> tuple[torch.Tensor, State | None]:
    """The actor's output layer before any squashing over observation sequences obs (M, B, T, obs_dim)
    → (M, B, T, actor_out), and the final LSTM state (None in feed-forward mode)."""
    m, b, t, d = obs.shape
    x = _mlp(net, "fc", len(shape.actor_hidden), obs.reshape(m, b * t, d)).reshape(m, b, t, -1)
    if shape.lstm:
        x, state = lstm(net, x, state if state is not None else zero_state(m, b, shape.lstm))
    return _seq(net, "out", x), state


def actor(net: Net, shape: NetShape, obs: torch.Tensor, state: State | None = None) -> tuple[torch.Tensor, State | None]:
    """The deterministic action tanh(μ) in [-1, 1]² (M, B, T, 2) and the final LSTM state: DDPG's
    μ(h), and FRSVG's mean action (its first two outputs are μ, the others log σ)."""
    raw, state = actor_raw(net, shape, obs, state)
    return torch.tanh(raw[..., :ACTION_DIM]), state


def critic_history(net: Net, shape: NetShape, obs: torch.Tensor, state: State | None = None
                   ) -> tuple[torch.Tensor, State | None]:
    """z_t of the critic: its LSTM over FC(o) (recurrent) or o_t itself (feed-forward)."""
    if not shape.lstm:
        return obs, None
    m, b, t, d = obs.shape
    x = _mlp(net, "pre", len(shape.critic_pre), obs.reshape(m, b * t, d)).reshape(m, b, t, -1)
    return lstm(net, x, state if state is not None else zero_state(m, b, shape.lstm))


def critic_head(net: Net, shape: NetShape, z: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Q = MLP([z_t, a_t]): z (M, B, T, Z), action (M, B, T, 2) → (M, B, T)."""
    m, b, t, _ = z.shape
    x = torch.cat([z, action], dim=-1).reshape(m, b * t, -1)
    x = _mlp(net, "fc", len(shape.critic_hidden), x)
    return _linear(net, "out", x).reshape(m, b, t)


def to_env_action(u: torch.Tensor | np.ndarray, v_max: float) -> np.ndarray:
    """Normalised actions (…, 2) in [-1, 1]² → env actions [v, ϑ]: v = (u₀ + 1) v_max / 2, ϑ = π u₁."""
    u = np.asarray(u, dtype=np.float64)
    return np.stack([(u[..., 0] + 1.0) * 0.5 * v_max, u[..., 1] * np.pi], axis=-1)


def soft_update(target: Net, online: Net, tau: float) -> None:
    """θ' ← τ θ + (1 − τ) θ' for every tensor (elementwise, so per agent)."""
    with torch.no_grad():
        for k, t in target.items():
            t.lerp_(online[k].detach(), tau)
