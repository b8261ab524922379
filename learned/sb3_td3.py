"""Stable-Baselines3 TD3 on the continuous world: the proof that it can be learned, and the
feed-forward reference the toolkit's own DDPG must match.

Settings (SB3's TD3 defaults unless listed): feed-forward actor and critics ``net_arch`` 2 × 64
ReLU (2 × 256 did not reach the goal in 16k steps in the previous attempt's runs), Gaussian action
noise σ = 0.1 in SB3's normalised action space (the SB3 documentation's TD3 example), mini-batch
100 (the TD3 paper's; SB3's 256 costs 2.5× per update on this CPU), γ = the
reward's γ (0.95, paper Table 4; the potential reading needs the learner's γ), 1000 uniformly
random warm-up steps, one gradient step per environment step (``train_freq = gradient_steps
= 1``), policy delay 2, fused Adam (same update, ~30 % cheaper per optimiser step), CPU, one thread.
Rewards: ``traditional``, and ``cumulative-potential`` = the potential reading with
``goal_phi = map`` (arriving earns ``R_reach + γ Φ(goal) − Φ(s)``; with the zero goal potential,
kept as ``cumulative-potential-phi0``, arriving pays about ``1 − 4.5`` and the agent learns to hover).
The env is :class:`learned.uavenv.UAVNavEnv` with the paper's episode rules by default (crash ends
the episode, step cap 2 (H + W); ``--crash refuse`` and ``--step-cap`` are the env's options).

Cost: the env step is about 0.25 ms; one TD3 gradient step (two critics, batch 100, delayed actor)
about 5 ms with one torch thread on this CPU, so a run is ~150–185 env steps per second of a calm
core. Grouping updates (``train_freq = gradient_steps = 10`` or 50) saves only 10–20 %: SB3's
per-call overhead is not where the time goes; fewer gradient steps per env step would be.

Evaluation: one deterministic rollout of the trained actor from the start: ``reached``,
``crashed`` or ``trapped`` (neither within the step cap: the deterministic policy in a
deterministic world hovers or loops). Training episodes that ended at the goal are counted too
(a trap rate means something only where exploration finds the goal at all, DESIGN.md), and every
training crash (refused ones too). Nothing is saved but the figures (no model files).

Run: ``OMP_NUM_THREADS=1 nice -n 5 python -m learned.sb3_td3 --world trap:size=12,traps=0,walls=0
--world fig13 --seeds 10 --steps 12000 -o td3.json`` (the JSON is rewritten after every run).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import torch

from worldgen.errors import ParameterError

from .modes import check_start
from .rewards import RewardConfig
from .uavenv import UAVConfig, UAVNavEnv

#: The two rewards of the learnability proof: traditional, and cumulative under the potential reading.
#: ``cumulative-potential`` takes ``goal_phi = map`` (the issue-13 fix; ``-phi0`` is the old zero goal potential).
REWARDS = {"traditional": RewardConfig(model="traditional"),
           "cumulative-potential": RewardConfig(model="cumulative", reading="potential", goal_phi="map"),
           "cumulative-potential-phi0": RewardConfig(model="cumulative", reading="potential", goal_phi="zero")}


@dataclass(frozen=True)
class TD3Settings:
    """SB3 TD3 settings of one run (module docstring); ``crash``/``step_cap`` are the env's options."""

    steps: int = 12000
    net: tuple[int, ...] = (64, 64)
    sigma: float = 0.1
    learning_starts: int = 1000
    batch_size: int = 100
    train_freq: int = 1
    gradient_steps: int = 1
    crash: str = "end"
    step_cap: int | None = None
    start: str = "fixed"          # training episodes: the world's start or exploring starts (the rollout: the world's)

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "train_freq", "gradient_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        if int(self.learning_starts) != self.learning_starts or self.learning_starts < 0:
            raise ParameterError(f"learning_starts must be a non-negative integer, got {self.learning_starts!r}")
        if not self.sigma >= 0:
            raise ParameterError(f"sigma must be >= 0, got {self.sigma!r}")
        check_start(self.start)


@dataclass
class TD3Run:
    """One trained agent: its greedy outcome and training counts."""

    world: str
    reward: str
    seed: int
    outcome: str
    eval_steps: int
    train_steps: int
    train_episodes: int
    train_reached: int
    train_crashed: int
    wall_s: float
    settings: dict[str, Any]


def rollout(model: Any, env: UAVNavEnv) -> tuple[str, int, np.ndarray]:
    """Deterministic rollout: (outcome, steps, trajectory (K, 2) metres)."""
    obs, info = env.reset()
    traj = [info["position"]]
    while True:
        act, _ = model.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(act)
        traj.append(info["position"])
        if info["reached"]:
            return "reached", info["steps"], np.asarray(traj)
        if info["crashed"] and term:
            return "crashed", info["steps"], np.asarray(traj)
        if term or trunc:
            return "trapped", info["steps"], np.asarray(traj)


def train_td3(world: str, reward: str, seed: int, settings: TD3Settings = TD3Settings(),
              config: UAVConfig | None = None) -> tuple[Any, TD3Run]:
    """Train one SB3 TD3 agent for ``settings.steps`` environment steps; returns (model, run)."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    if reward not in REWARDS:
        raise ParameterError(f"unknown reward {reward!r}; expected one of {', '.join(REWARDS)}")
    if not isinstance(settings, TD3Settings):
        raise ParameterError(f"settings must be a TD3Settings, got {type(settings).__name__}")
    torch.set_num_threads(1)
    rcfg = REWARDS[reward]
    cfg = replace(config or UAVConfig(), reward=rcfg, crash=settings.crash, step_cap=settings.step_cap, start="fixed")
    env = UAVNavEnv(world, config=replace(cfg, start=settings.start))   # SB3 seeds its first reset
    counts = {"episodes": 0, "reached": 0, "crashed": 0}

    class _Count(BaseCallback):
        def _on_step(self) -> bool:
            info = self.locals["infos"][0]
            counts["crashed"] += bool(info.get("crashed"))  # every crash, refused ones too
            if self.locals["dones"][0]:
                counts["episodes"] += 1
                counts["reached"] += bool(info.get("reached"))
            return True

    noise = NormalActionNoise(np.zeros(2), settings.sigma * np.ones(2))
    # fused Adam: about 30 % less time per optimiser step than the default loop on this CPU (measured)
    policy_kwargs = {"net_arch": list(settings.net), "optimizer_kwargs": {"fused": True}}
    model = TD3("MlpPolicy", env, gamma=rcfg.gamma, action_noise=noise, learning_starts=int(settings.learning_starts),
                batch_size=int(settings.batch_size), train_freq=int(settings.train_freq),
                gradient_steps=int(settings.gradient_steps), policy_kwargs=policy_kwargs, seed=int(seed),
                device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=int(settings.steps), callback=_Count())
    wall = time.perf_counter() - t0
    outcome, n, _ = rollout(model, UAVNavEnv(world, config=cfg))
    return model, TD3Run(world, reward, int(seed), outcome, int(n), int(settings.steps), counts["episodes"],
                         counts["reached"], counts["crashed"], wall, asdict(settings))


def summary(runs: list[TD3Run]) -> dict[str, dict[str, int]]:
    """reached / crashed / trapped counts per (world, reward)."""
    out: dict[str, dict[str, int]] = {}
    for r in runs:
        row = out.setdefault(f"{r.world} | {r.reward}", {"reached": 0, "crashed": 0, "trapped": 0})
        row[r.outcome] += 1
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="SB3 TD3 on trapbench/UAVNav-v0 (learnability proof)")
    p.add_argument("--world", action="append", required=True, help="world name (repeatable)")
    p.add_argument("--reward", action="append", choices=sorted(REWARDS), help="reward (repeatable; default both)")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--first-seed", type=int, default=0, help="seeds are first-seed .. first-seed + seeds - 1")
    d = TD3Settings()
    p.add_argument("--steps", type=int, default=d.steps)
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--sigma", type=float, default=d.sigma, help="Gaussian action noise in SB3's [-1, 1] action space")
    p.add_argument("--learning-starts", type=int, default=d.learning_starts)
    p.add_argument("--train-freq", type=int, default=d.train_freq, help="environment steps between updates")
    p.add_argument("--gradient-steps", type=int, default=d.gradient_steps, help="gradient steps per update")
    p.add_argument("--crash", choices=("end", "refuse"), default=d.crash)
    p.add_argument("--step-cap", type=int, default=d.step_cap, help="default: 2 (H + W)")
    p.add_argument("--start", choices=("fixed", "random"), default=d.start,
                   help="training starts: the world's start or exploring starts (the rollout always starts at the world's)")
    p.add_argument("-o", "--output", help="JSON file for the runs (written after every run)")
    args = p.parse_args(argv)
    try:
        settings = TD3Settings(args.steps, d.net, args.sigma, args.learning_starts, args.batch_size, args.train_freq,
                               args.gradient_steps, args.crash, args.step_cap, args.start)
        return _sweep(args, settings)
    except ParameterError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


def _sweep(args: argparse.Namespace, settings: TD3Settings) -> int:
    """Train every (seed, world, reward) of the command line, writing the JSON after every run."""
    runs: list[TD3Run] = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):  # seeds outermost: an interrupted sweep stays balanced
        for world in args.world:
            for reward in args.reward or ["traditional", "cumulative-potential"]:
                _, run = train_td3(world, reward, seed, settings)
                runs.append(run)
                print(json.dumps(asdict(run)), flush=True)
                if args.output:
                    with open(args.output, "w") as f:
                        json.dump({"runs": [asdict(r) for r in runs], "summary": summary(runs)}, f, indent=1)
    print(json.dumps(summary(runs), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
