"""Why does a DDPG / FRSVG agent hover? Train M agents, then probe each trained actor and critic at
the world's start: the actor's speed output before the squash (|μ_v| ≫ 1 means tanh's flat end,
where ∂a/∂μ = 1 − tanh²μ vanishes and the critic can no longer move the actor), and the critic's
Q(h₀, a) over a grid of speeds × headings against hovering (v = 0).

    python benchmarks/ddpg_diagnosis.py --reward traditional --agents 6 --set start='"random"'
    python benchmarks/ddpg_diagnosis.py --reward traditional --agents 6 --set start='"random"' \\
        --set batch_size=32 --set mu_penalty=0.001 --set episodes=600

Prints one line per agent and a summary; ``--set key=value`` overrides a preset field (JSON values).
"""
from __future__ import annotations

import argparse
import json
import math

import numpy as np
import torch

from ddpg_learning import AGENTS, reward_config   # the sibling benchmark (this script's directory is on sys.path)

from learned.batched_uav import BatchedUAVEnv
from learned.ddpg.nets import actor_raw, critic_head, critic_history
from learned.ddpg.trainer import uav_config
#: The probed normalised speeds u₀ (−1: hover, +1: v_max) and headings u₁ (ϑ = π u₁).
SPEEDS = (-1.0, -0.5, 0.0, 0.5, 1.0)
HEADINGS = np.linspace(-1.0, 1.0, 17)[:-1]


def probe(res, k: int, obs0: torch.Tensor) -> dict:
    """Agent k's raw actor outputs and its critic's Q at the start observation ``obs0`` (1, 1, 1, d)."""
    shape = res.extra["shape"]
    a = {n: v[k:k + 1] for n, v in res.params.items()}
    c = {n: v[k:k + 1] for n, v in res.extra["critic"].items()}
    grid = torch.tensor([[u0, u1] for u0 in SPEEDS for u1 in HEADINGS], dtype=torch.float32)
    with torch.no_grad():
        raw, _ = actor_raw(a, shape, obs0)
        z, _ = critic_history(c, shape, obs0)
        q = critic_head(c, shape, z.expand(1, len(grid), 1, z.shape[-1]).contiguous(),
                        grid[None, :, None, :]).reshape(len(SPEEDS), len(HEADINGS)).numpy()
        q_mu = float(critic_head(c, shape, z, torch.tanh(raw[..., :2])).item())
    i, j = np.unravel_index(q.argmax(), q.shape)
    return {"agent": k, "outcome": res.rollout.outcomes[k].value, "train_reached": int(res.success[k].sum()),
            "mu_v": float(raw[0, 0, 0, 0]), "mu_theta": float(raw[0, 0, 0, 1]),
            "v_over_vmax": float((math.tanh(raw[0, 0, 0, 0]) + 1) / 2), "Q_mu": q_mu,
            "Q_hover": float(q[0].mean()), "Q_best_flying": float(q[1:].max()),
            "argmax": [SPEEDS[i], float(HEADINGS[j])]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent", choices=sorted(AGENTS), default="ddpg")
    ap.add_argument("--world", default="trap:size=12,traps=0,walls=0")
    ap.add_argument("--reward", choices=("traditional", "potential"), default="traditional",
                    help="traditional, or cumulative under the potential reading with goal_phi = map")
    ap.add_argument("--agents", type=int, default=6)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    torch.set_num_threads(1)
    over = {k: json.loads(v) for k, v in (s.split("=", 1) for s in a.set)}
    rc = reward_config(a.reward)
    make, trainer = AGENTS[a.agent]
    cfg = make(a.preset, **over)
    res = trainer(a.world, cfg, list(range(a.agents)), rc).run()
    env = BatchedUAVEnv(a.world, 1, uav_config(make(a.preset, **{**over, "start": "fixed"}), rc), seeds=[0])
    obs0 = torch.from_numpy(env.reset())[:, None, None, :]
    rows = [probe(res, k, obs0) for k in range(a.agents)]
    for r in rows:
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()}))
    mu_v = np.array([r["mu_v"] for r in rows])
    hover = np.array([r["Q_hover"] for r in rows])
    fly = np.array([r["Q_best_flying"] for r in rows])
    print(f"{a.agent} {a.world} {a.reward} {a.agents} agents {a.preset} {over}: greedy {res.outcome_counts()}; "
          f"training episodes at the goal {int(res.success.sum())} / {int((res.steps > 0).sum())}; training success "
          f"of the last 50 episodes {res.success[:, -50:].mean():.2f}")
    print(f"at the start: pre-squash speed mean μ_v in [{mu_v.min():.2f}, {mu_v.max():.2f}] "
          f"(|μ_v| > 2.5, tanh' < 0.03: {(np.abs(mu_v) > 2.5).sum()} agents); median speed "
          f"{np.median([r['v_over_vmax'] for r in rows]):.3f} v_max; Q hover in [{hover.min():.2f}, {hover.max():.2f}], "
          f"best flying Q in [{fly.min():.2f}, {fly.max():.2f}]; critic prefers flying by > 0.05 in "
          f"{(fly > hover + 0.05).sum()} agents")


if __name__ == "__main__":
    main()
