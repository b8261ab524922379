"""DDPG / FRSVG update throughput: the batched trainer's update (groups of G agents stacked, bmm LSTM)
against a per-agent loop of plain nn.LSTM / nn.Linear modules (learned/ddpg/reference.py, DDPG's),
in the same run. ``--agent frsvg`` times FRSVG's update (its 4-output actor, the stochastic policy,
the fresh noise drawn from the agents' streams) beside the same DDPG loop.

One update = critic and actor loss on B sequences of T steps per agent, backward, Adam step (the
target pass included). Random data of the real shapes; sizes from the presets (:data:`SIZES`).
Prints updates per second for ``--agents`` agents (agent-updates/s divided by the agents), the
ratio, the group-size sweep, and the peak resident memory of the process.

    python benchmarks/ddpg.py [--agents 100] [--preset cpu --preset cpu-recurrent --preset paper] [--groups 1,5,10,20,100]
    python benchmarks/ddpg.py --agent frsvg --preset cpu --groups 10,50
"""
from __future__ import annotations

import argparse
import resource
import time
from typing import Callable

import numpy as np
import torch

from learned import ddpg, frsvg
from learned.ddpg.losses import ddpg_losses
from learned.ddpg.nets import NetShape, init_nets
from learned.ddpg.reference import RefActor, RefCritic, ref_losses
from learned.ddpg.trainer import make_optimizer
from learned.frsvg.losses import frsvg_losses
from learned.rng import NOISE, AgentStreams

#: (B sequences, T steps) per preset: cpu, feed-forward, 100 single transitions; cpu-recurrent and
#: cpu-v1, 16 and 8 windows of 8 steps after a burn-in of 4; paper: Table 5's 2N = 40 sequences of
#: 100 steps (whole episodes on a 25 × 25 world).
SIZES = {"cpu": (100, 1), "cpu-recurrent": (16, 12), "cpu-v1": (8, 12), "paper": (40, 100)}


def _data(m: int, b: int, t: int, d: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    return (torch.rand(m, b, t + 1, d, generator=g), torch.rand(m, b, t, 2, generator=g) * 2 - 1,
            torch.randn(m, b, t, generator=g), torch.zeros(m, b, t), torch.ones(m, b, t))


def batched_rate(shape: NetShape, cfg, m: int, group: int, b: int, t: int, repeat: int, agent: str = "ddpg") -> float:
    """Agent-updates per second of ``m`` agents in stacks of ``group`` (``agent``: whose update)."""
    stacks = []
    for i in range(0, m, group):
        n = min(group, m - i)
        a, c = init_nets(shape, range(i, i + n), range(m + i, m + i + n))
        for p in list(a.values()) + list(c.values()):
            p.requires_grad_(True)
        at, ct = ({k: v.detach().clone() for k, v in x.items()} for x in (a, c))
        stacks.append((a, c, at, ct, make_optimizer(a, c, cfg), _data(n, b, t, shape.obs_dim),
                       AgentStreams(np.arange(i, i + n), NOISE)))

    def once() -> None:
        for a, c, at, ct, opt, data, streams in stacks:
            if agent == "frsvg":
                noise = frsvg.FRSVGAlgorithm(cfg).noise(streams, b, t, t)
                lc, la = frsvg_losses(a, c, at, ct, shape, cfg, *data, *noise, np.zeros(len(streams.keys)))
            else:
                lc, la = ddpg_losses(a, c, at, ct, shape, *data, cfg.gamma)
            opt.zero_grad(set_to_none=True)
            (lc.sum() + la.sum()).backward()
            opt.step()

    return _rate(once, m, repeat)


def _rate(once: Callable[[], None], m: int, repeat: int) -> float:
    """Agent-updates per CPU second of ``once`` (an update of ``m`` agents), after one untimed call."""
    once()
    t0 = time.process_time()
    for _ in range(repeat):
        once()
    return m * repeat / (time.process_time() - t0)


def reference_rate(shape: NetShape, cfg, m: int, b: int, t: int, repeat: int) -> float:
    """Agent-updates per second of the per-agent nn.LSTM loop (one Adam per agent)."""
    a, c = init_nets(shape, range(m), range(m, 2 * m))
    data = _data(1, b, t, shape.obs_dim)
    agents = []
    for k in range(m):
        ra, rc, rat, rct = RefActor(a, shape, k), RefCritic(c, shape, k), RefActor(a, shape, k), RefCritic(c, shape, k)
        opt = torch.optim.Adam([{"params": ra.parameters(), "lr": cfg.lr_actor},
                                {"params": rc.parameters(), "lr": cfg.lr_critic}])
        agents.append((ra, rc, rat, rct, opt))
    obs, act, rew, term, train = (x[0] for x in data)

    def once() -> None:
        for ra, rc, rat, rct, opt in agents:
            lc, la = ref_losses(ra, rc, rat, rct, obs, act, rew, term, train, cfg.gamma, (None, None), 0)
            opt.zero_grad(set_to_none=True)
            (lc + la).backward()
            opt.step()

    return _rate(once, m, repeat)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent", choices=("ddpg", "frsvg"), default="ddpg", help="whose batched update (default ddpg)")
    ap.add_argument("--agents", type=int, default=100)
    ap.add_argument("--preset", action="append", choices=sorted(SIZES), help="repeatable; default cpu, cpu-recurrent and paper")
    ap.add_argument("--groups", default="1,5,10,20,50,100", help="group sizes to sweep (every preset but paper)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--paper-agents", type=int, default=10,
                    help="agents actually timed at the paper size (rates are per agent, so they scale)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    import os

    print(f"load average {os.getloadavg()[0]:.1f} (CPU time of this process; one thread)")
    for name in a.preset or ["cpu", "cpu-recurrent", "paper"]:
        cfg = (frsvg if a.agent == "frsvg" else ddpg).preset(name)
        shape = NetShape(40, cfg.actor_hidden, cfg.lstm, cfg.critic_pre, cfg.critic_hidden)
        own = NetShape(40, cfg.actor_hidden, cfg.lstm, cfg.critic_pre, cfg.critic_hidden, 4 if a.agent == "frsvg" else 2)
        b, t = SIZES[name]
        small = name != "paper"
        m = a.agents if small else min(a.agents, a.paper_agents)
        groups = [int(g) for g in a.groups.split(",")] if small else [cfg.group_size]
        ref = reference_rate(shape, cfg, m, b, t, a.repeat if small else 1)
        print(f"[{name}] LSTM {cfg.lstm}, actor {cfg.actor_hidden}, B={b} sequences × T={t} steps, {m} agents timed")
        print(f"  per-agent nn.LSTM / nn.Linear loop (DDPG's update): {ref:8.2f} agent-updates/s = {ref / a.agents:.4f} updates/s for "
              f"{a.agents} agents ({1 / ref:.3f} s per agent-update)")
        for g in groups:
            r = batched_rate(own, cfg, m, min(g, m), b, t, a.repeat if small else 1, a.agent)
            print(f"  batched {a.agent}, groups of {g:3d}: {r:8.2f} agent-updates/s = {r / a.agents:.4f} updates/s for "
                  f"{a.agents} agents ({r / ref:.2f}× the loop)")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory {peak:.0f} MB")


if __name__ == "__main__":
    main()
