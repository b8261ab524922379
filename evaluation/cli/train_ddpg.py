"""``trapbench train WORLD --agent ddpg|frsvg``: the batched (recurrent) DDPG or FRSVG on the continuous
POMDP world.

The options map onto an ``[[agent]]`` config table of the ``ddpg`` or ``frsvg`` learned backend
(:class:`evaluation.learned_backends.DDPGBackend`, :class:`~evaluation.learned_backends.FRSVGBackend`),
split as the harness splits it: ``--preset
paper|cpu`` (default cpu) under the other options; ``--lr`` sets the actor's and the critic's
learning rate, ``--target-update`` the soft-update period K, ``--batch-size`` the sequences per
update, ``--map known|observed`` the map region segmentation reads, ``--bptt episode|window`` the
BPTT mode, ``--start fixed|random`` where training episodes start (evaluation always at the
world's start). The grid agents' ε, head and greedy-evaluation options are refused. ``-o DIR``
writes ``actors.pt`` (the stacked actor weights, the resolved config, reward and seeds; no
critics), ``curves.npz`` (with σ as ``epsilon``: DDPG's exploration noise, FRSVG's policy σ at
each episode's start) and ``summary.json``.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from worldgen.errors import ParameterError

#: Grid-agent options the continuous agents refuse (dest, flag).
GRID_ONLY = (("head", "--head"), ("eps_start", "--eps-start"), ("eps_min", "--eps-end"),
             ("eps_step", "--eps-step"), ("eval_every", "--eval-every"), ("converge_on", "--converge-on"),
             ("keep", "--keep"), ("alpha", "--alpha"), ("jobs", "--jobs"))
#: Options given as config keys (option dest -> config key).
KEYS = {"reading": "reading", "goal_phi": "goal_phi", "rs": "rs", "C": "C", "l": "l", "omega": "omega",
        "rho": "rho", "region": "region", "parts": "parts", "gamma": "gamma", "episodes": "episodes",
        "crash": "crash", "step_cap": "step_cap", "update_every": "update_every", "batch_size": "batch_size",
        "target_update": "target_every", "bptt": "bptt", "map": "map", "start": "start",
        "inputs": "inputs"}


def backend(agent: str) -> Any:
    """The learned backend of ``--agent ddpg`` or ``--agent frsvg``."""
    from evaluation.learned_backends import DDPGBackend, FRSVGBackend

    return FRSVGBackend(agent) if agent == "frsvg" else DDPGBackend(agent)


def configs(args: argparse.Namespace) -> tuple[Any, Any]:
    """(agent config, RewardConfig) the options ask for (DDPGConfig or FRSVGConfig)."""
    flag = f"--agent {args.agent}"
    given = [f for dest, f in GRID_ONLY if getattr(args, dest, None) is not None]
    if given:
        raise ParameterError(f"{', '.join(given)}: grid-agent options; {flag} does not take them")
    if args.settings != "paper":
        raise ParameterError(f"--settings names the grid agents' settings; {flag} takes --preset paper|cpu|cpu-recurrent|cpu-v1")
    if args.rs_reading != "markov":
        raise ParameterError("the continuous world implements only the markov RS reading")
    if isinstance(args.step_cap, str):
        raise ParameterError(f"{flag} takes --step-cap as a number of steps")
    config: dict[str, Any] = {"reward": args.reward, "preset": args.preset or "cpu"}
    config.update({key: getattr(args, dest) for dest, key in KEYS.items() if getattr(args, dest) is not None})
    if args.lr is not None:
        config["lr_actor"] = config["lr_critic"] = args.lr
    return backend(args.agent).split(config)


def train(args: argparse.Namespace, world: Any, cfg: Any, rcfg: Any, seeds: list[int], bar: Any, task: Any) -> Any:
    """Train with a progress bar (the train command's)."""
    from learned.ddpg import BatchedDDPGTrainer
    from learned.frsvg import BatchedFRSVGTrainer

    def progress(p: Any) -> None:
        done = int(np.minimum(p.episodes_done, p.total_episodes).sum())
        sps = p.agent_steps / p.elapsed_s if p.elapsed_s > 0 else 0.0
        bar.update(task, completed=done, info=f"{sps:,.0f} agent-steps/s · success {100 * p.recent_success:.0f}%")

    trainer = BatchedFRSVGTrainer if args.agent == "frsvg" else BatchedDDPGTrainer
    return trainer(world, cfg, seeds, rcfg).run(progress, progress_every=50)


def save_actors(path: Path, result: Any, agent: str = "ddpg") -> None:
    """The stacked actors of a run (``agent``: ddpg or frsvg) with what is needed to rebuild their policies."""
    import torch

    torch.save({"format": f"trapbench-{agent}-actors", "version": 1, "params": result.params,
                "config": result.config.to_dict(), "reward": result.reward_config, "seeds": list(result.seeds),
                "world": result.world.name, "obs_dim": result.extra["shape"].obs_dim}, path)
