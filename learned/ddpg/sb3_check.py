"""The feed-forward DDPG against Stable-Baselines3 DDPG on the same world, reward and settings.

Settings of both (SB3's DDPG with these overrides): actor and critic 2 × 64 ReLU, critic on
[o, a], Adam 1e-3 for both, τ = 0.005 every update, γ = the reward's γ (0.95), mini-batch 100,
one gradient step per environment step after 1000 uniformly random warm-up steps, Gaussian
noise σ = 0.1 in the normalised action box, crash ends the episode, step cap 2 (H + W). SB3
trains one agent per seed; the toolkit trains all its seeds as one batch (``warmup = uniform``,
σ constant). Equal environment steps per agent; one deterministic rollout each; training
episodes at the goal counted. Prints one JSON line per agent and the summary.

    nice -n 5 python -m learned.ddpg.sb3_check --world trap:size=12,traps=0,walls=0 --seeds 4 --steps 15000
"""
from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from learned.sb3_td3 import REWARDS, rollout
from learned.uavenv import UAVConfig, UAVNavEnv

from .config import preset
from .trainer import BatchedDDPGTrainer


def toolkit_config(steps: int):
    """The toolkit's feed-forward DDPG at the module docstring's settings: the ``cpu`` preset (which
    is SB3's settings) from the world's start and without the μ penalty, SB3 having neither."""
    return preset("cpu", start="fixed", mu_penalty=0.0, episodes=steps, capacity=1_000_000)


def run_toolkit(world: str, reward: str, seeds: list[int], steps: int) -> list[dict]:
    t0 = time.perf_counter()
    res = BatchedDDPGTrainer(world, toolkit_config(steps), seeds, REWARDS[reward]).run(max_env_steps=steps)
    wall = time.perf_counter() - t0
    return [{"impl": "trapbench", "world": world, "reward": reward, "seed": s, "outcome": res.rollout.outcomes[k].value,
             "train_episodes": int((res.steps[k] > 0).sum()), "train_reached": int(res.success[k].sum()),
             "wall_s": wall / len(seeds)} for k, s in enumerate(seeds)]


class _Counted(gym.Wrapper):
    """Counts finished episodes and those that ended at the goal."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.episodes_done = self.episodes_reached = 0

    def step(self, action):  # type: ignore[override]
        obs, r, term, trunc, info = self.env.step(action)
        if term or trunc:
            self.episodes_done += 1
            self.episodes_reached += bool(info.get("reached"))
        return obs, r, term, trunc, info


def run_sb3(world: str, reward: str, seed: int, steps: int) -> dict:
    from stable_baselines3 import DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    rcfg = REWARDS[reward]
    env = _Counted(UAVNavEnv(world, config=UAVConfig(reward=rcfg)))
    model = DDPG("MlpPolicy", env, learning_rate=1e-3, gamma=rcfg.gamma, tau=0.005, batch_size=100, learning_starts=1000,
                 action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)), policy_kwargs={"net_arch": [64, 64]},
                 seed=int(seed), device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=int(steps))
    wall = time.perf_counter() - t0
    outcome, _, _ = rollout(model, UAVNavEnv(world, config=UAVConfig(reward=rcfg)))
    return {"impl": "sb3", "world": world, "reward": reward, "seed": int(seed), "outcome": outcome,
            "train_episodes": int(env.episodes_done), "train_reached": int(env.episodes_reached),
            "wall_s": wall}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--world", default="trap:size=12,traps=0,walls=0")
    p.add_argument("--reward", default="cumulative-potential", choices=sorted(REWARDS))
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--steps", type=int, default=15000)
    p.add_argument("--only", choices=("sb3", "trapbench"), default=None)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    seeds = list(range(a.seeds))
    rows = [] if a.only == "sb3" else run_toolkit(a.world, a.reward, seeds, a.steps)
    for r in rows:
        print(json.dumps(r), flush=True)
    if a.only != "trapbench":
        for s in seeds:
            rows.append(run_sb3(a.world, a.reward, s, a.steps))
            print(json.dumps(rows[-1]), flush=True)
    for impl in ("trapbench", "sb3"):
        mine = [r for r in rows if r["impl"] == impl]
        if mine:
            print(impl, {o: sum(r["outcome"] == o for r in mine) for o in ("reached", "crashed", "trapped")},
                  "training episodes at the goal", sum(r["train_reached"] for r in mine), "/",
                  sum(r["train_episodes"] for r in mine))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
