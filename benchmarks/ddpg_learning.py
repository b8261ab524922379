"""DDPG / FRSVG learning proof and cell timing: M agents of a preset on one world and reward; prints
progress, the greedy outcomes, how often training reached the goal, and the wall time.

    python benchmarks/ddpg_learning.py --reward potential --agents 20 [--world trap:size=12,traps=0,walls=0]
    python benchmarks/ddpg_learning.py --agent frsvg --reward traditional --agents 20
    python benchmarks/ddpg_learning.py --reward potential --rs soft --world env1 --agents 100 --steps 1500

``--steps N`` stops after N lockstep steps and prints the time per lockstep step while learning
(the 100-agent cell's cost); ``--set key=value`` overrides a preset field (JSON values).
"""
from __future__ import annotations

import argparse
import json
import resource

import numpy as np
import torch

from learned import ddpg, frsvg
from learned.rewards import RewardConfig

#: --agent -> (its presets, its batched trainer).
AGENTS = {"ddpg": (ddpg.preset, ddpg.BatchedDDPGTrainer), "frsvg": (frsvg.preset, frsvg.BatchedFRSVGTrainer)}


def reward_config(reward: str, rs: str = "none") -> RewardConfig:
    """``traditional``, or ``potential``: cumulative under the potential reading with goal_phi = map."""
    if reward == "traditional":
        return RewardConfig(model="traditional", rs=rs)
    return RewardConfig(model="cumulative", reading="potential", goal_phi="map", rs=rs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent", choices=sorted(AGENTS), default="ddpg")
    ap.add_argument("--world", default="trap:size=12,traps=0,walls=0")
    ap.add_argument("--reward", choices=("traditional", "potential"), default="potential",
                    help="traditional, or cumulative under the potential reading with goal_phi = map")
    ap.add_argument("--rs", choices=("none", "hard", "soft"), default="none")
    ap.add_argument("--agents", type=int, default=20)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--save", default=None, metavar="PATH", help="torch.save the trained actors and curves here")
    a = ap.parse_args()
    torch.set_num_threads(1)
    over = {k: json.loads(v) for k, v in (s.split("=", 1) for s in a.set)}
    rc = reward_config(a.reward, a.rs)
    preset, trainer = AGENTS[a.agent]
    cfg = preset(a.preset, **over)
    marks: dict[int, float] = {}

    def progress(p) -> None:
        marks[p.env_steps] = p.elapsed_s
        print(f"t={p.elapsed_s:.0f}s steps={p.env_steps} episodes={p.episodes_done.mean():.0f} "
              f"success={p.recent_success:.2f}", flush=True)

    res = trainer(a.world, cfg, list(range(a.agents)), rc).run(progress, 500, a.steps)
    s = res.success
    print(f"{a.agent} {a.world} {a.reward} rs={a.rs} {a.agents} agents {a.preset} {over}: greedy {res.outcome_counts()}; "
          f"training episodes at the goal {int(s.sum())} / {int((res.steps > 0).sum())}; agents that ever reached "
          f"{int(s.any(1).sum())}; lockstep steps {res.env_steps}; wall {res.wall_s:.0f} s")
    late = [k for k in sorted(marks) if k > cfg.resolved(res.world).learning_starts]
    if len(late) >= 2:
        per = (marks[late[-1]] - marks[late[0]]) / (late[-1] - late[0])
        print(f"{per * 1e3:.1f} ms per lockstep step while learning; mean episode length "
              f"{np.mean(res.steps[res.steps > 0]):.1f}")
    print(f"exploration scale (σ) of the first / last episodes: {np.nanmean(res.epsilon[:, 0]):.3f} / "
          f"{np.nanmean(res.epsilon[:, -1]):.3f}; training success of the last 50 episodes {s[:, -50:].mean():.2f}")
    goal = (np.asarray(res.world.goal[::-1]) + 0.5) * res.world.cell_size   # (x, y) = (col, row) + 0.5 cells
    flown = [float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in res.rollout.paths]
    left = [float(np.linalg.norm(p[-1] - goal)) for p in res.rollout.paths]
    print(f"deterministic rollouts: median path flown {np.median(flown):.1f} m, median distance left to the goal "
          f"{np.median(left):.1f} m (cell {res.world.cell_size:g} m)")
    if a.save:
        torch.save({"params": res.params, "shape": res.extra["shape"], "success": res.success, "steps": res.steps,
                    "epsilon": res.epsilon, "config": res.config.to_dict()}, a.save)
    print(f"peak resident memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
