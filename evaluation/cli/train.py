"""``trapbench train WORLD``: train M independent grid agents (DQN, Double DQN, SB3 DQN, or tabular
Q-learning, the control without function approximation: :mod:`learned.tabular`).

Shows a progress bar (finished episodes, agent-steps/s, current success rate) on stderr, then a
summary of the agents' greedy rollouts: reached / trapped / crashed with Wilson 95 % intervals,
and the median episodes to converge. ``--json`` prints the summary as one JSON object on stdout.
``-o DIR`` writes ``agents.pt`` (weights + config, :mod:`learned.agent_io`), ``curves.npz``
(per agent and episode: return, success, crashed, steps, ε) and ``summary.json``; for
``--agent qlearning`` ``qtables.npz`` (the Q tables, agents × states × 8, and the seeds) instead
of ``agents.pt``.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from worldgen.errors import ParameterError

from .console import console, err_console, print_json
from .outputs import check_output_dir

AGENTS = ("dqn", "ddqn", "sb3-dqn", "qlearning")
#: Options that set a network trainer's hyper-parameters (not the tabular agent's).
NETWORK_OPTIONS = (("head", "--head"), ("batch_size", "--batch-size"), ("lr", "--lr"),
                   ("target_update", "--target-update"))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train independent DQN / DDQN / SB3-DQN / tabular Q-learning agents on a grid world",
                       description=__doc__)
    p.add_argument("world", metavar="WORLD", help="world name (trapbench worlds list)")
    p.add_argument("--agent", choices=AGENTS, default="dqn", help="algorithm (default dqn)")
    p.add_argument("--reward", choices=("traditional", "cumulative"), default="cumulative",
                   help="reward model: traditional (crash and reach only) or the paper's cumulative map, eq. (8)")
    p.add_argument("--reading", choices=("literal", "potential"), default="literal",
                   help="how the cumulative map becomes a step reward (default literal)")
    p.add_argument("--rs", choices=("none", "hard", "soft"), default="none", help="region segmentation decision")
    p.add_argument("--rs-reading", choices=("markov", "entry"), default="markov",
                   help="which connectivity C(i, j, k) RS uses: markov (per cell, default) or entry (j = the border "
                        "the agent entered its region through; j joins the observation); needs --rs hard or soft")
    p.add_argument("--C", type=float, dest="C", default=None, help="cumulative reward constant C ≤ R_reach/2 (default 0.5)")
    p.add_argument("--l", type=int, dest="l", default=None, help="safety range l: the (2l+1)² square (default 1)")
    p.add_argument("--omega", type=float, default=None, help="soft RS decision ω in (0, 1), eq. (11) (default 0.5)")
    p.add_argument("--rho", type=float, default=None, help="soft RS decision ρ in (0, 1), eq. (11) (default 0.5)")
    p.add_argument("--region", type=int, default=None, help="RS region side N")
    p.add_argument("--parts", type=int, default=None, help="RS parts per side λ")
    p.add_argument("--agents", type=int, default=100, help="number of independent agents (default 100)")
    p.add_argument("--episodes", type=int, default=None, help="training episodes per agent (default 300)")
    p.add_argument("--seed", type=int, default=0, help="master seed; agent seeds derive from it")
    p.add_argument("--head", choices=("action-in", "action-out"), default=None,
                   help="Q head: the paper's 4-in/1-out Q(x,y,dx,dy) (default for dqn/ddqn) or 2-in/8-out "
                        "(the only one for sb3-dqn)")
    p.add_argument("--crash", choices=("end", "refuse"), default="end",
                   help="a crash ends the episode (default) or the move is refused and R_crash paid")
    p.add_argument("--step-cap", type=int, default=None, help="steps per episode (default 2 (H + W))")
    p.add_argument("--batch-size", type=int, default=None, help="mini-batch (default 2N, N = max side)")
    p.add_argument("--lr", type=float, default=None, help="Adam learning rate (default 1e-3)")
    p.add_argument("--target-update", type=int, default=None, help="gradient updates between target copies (default 250)")
    p.add_argument("--alpha", type=float, default=None,
                   help="qlearning: learning rate α of the tabular update, in (0, 1] (default 0.1)")
    p.add_argument("--threads", type=int, default=1, help="torch threads of the trapbench trainer (default 1)")
    p.add_argument("--jobs", type=int, default=None, help="sb3-dqn: parallel processes (default: one per core)")
    p.add_argument("-o", "--output", type=Path, default=None, help="run directory to write")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(handler=run)


def _reward_config(args: argparse.Namespace) -> Any:
    from learned.rewards import RewardConfig

    if args.rs_reading != "markov" and args.rs == "none":
        raise ParameterError(f"--rs-reading {args.rs_reading} chooses how region segmentation is read; "
                             "it needs --rs hard or --rs soft")
    kw: dict[str, Any] = {"model": args.reward, "reading": args.reading, "rs": args.rs, "rs_reading": args.rs_reading}
    for name in ("C", "l", "omega", "rho", "region", "parts"):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    return RewardConfig(**kw)


def _agent_config(args: argparse.Namespace) -> Any:
    """The DQNConfig, or for ``--agent qlearning`` the QLearningConfig, the options ask for."""
    if args.agent == "qlearning":
        from learned.tabular import QLearningConfig

        given = [flag for name, flag in NETWORK_OPTIONS if getattr(args, name) is not None]
        if given:
            raise ParameterError(f"{', '.join(given)}: network options; --agent qlearning has no network")
        kw: dict[str, Any] = {"crash": args.crash}
        for name in ("episodes", "step_cap", "alpha"):
            if getattr(args, name) is not None:
                kw[name] = getattr(args, name)
        return QLearningConfig(**kw)
    if args.alpha is not None:
        raise ParameterError("--alpha is the tabular learning rate; it needs --agent qlearning")
    return _dqn_config(args)


def _dqn_config(args: argparse.Namespace) -> Any:
    from learned.dqn import DQNConfig

    algo = "ddqn" if args.agent == "ddqn" else "dqn"
    head = args.head or ("action-out" if args.agent == "sb3-dqn" else "action-in")
    if args.agent == "sb3-dqn" and head != "action-out":
        raise ParameterError("--agent sb3-dqn supports only --head action-out (SB3's Q network outputs one value per action)")
    kw: dict[str, Any] = {"algo": algo, "head": head, "crash": args.crash}
    for name, key in (("episodes", "episodes"), ("step_cap", "step_cap"), ("batch_size", "batch_size"),
                      ("lr", "lr"), ("target_update", "target_update")):
        v = getattr(args, name)
        if v is not None:
            kw[key] = v
    return DQNConfig(**kw)


def summarize(result: Any, agent: str) -> dict[str, Any]:
    """The run summary (the ``--json`` object)."""
    from evaluation.stats import wilson

    counts = result.outcome_counts()
    m = result.agents
    conv = np.asarray(result.episodes_to_converge)
    done = conv[conv >= 0]
    out: dict[str, Any] = {
        "world": result.world.name, "agent": agent, "agents": m,
        "reached": counts["reached"], "trapped": counts["trapped"], "crashed": counts["crashed"],
    }
    for k in ("reached", "trapped", "crashed"):
        ci = wilson(counts[k], m)
        out[f"{k}_rate"] = ci.value
        out[f"{k}_ci95"] = [ci.lo, ci.hi]
    out["converged"] = int(done.size)
    out["median_episodes_to_converge"] = float(np.median(done)) if done.size else None
    out["episodes"] = int(result.config.episodes)
    out["agent_steps"] = int(result.agent_steps)
    out["wall_s"] = float(result.wall_s)
    sps = result.agent_steps_per_s
    out["agent_steps_per_s"] = float(sps) if math.isfinite(sps) else None
    out["final_success_rate"] = float(result.success[:, -min(result.config.converge_window, result.success.shape[1]):].mean())
    out["config"] = result.config.to_dict()
    out["reward"] = result.reward_config
    out["seeds"] = list(result.seeds)
    return out


def _print_summary(s: dict[str, Any]) -> None:
    from rich.table import Table

    t = Table(title=f"{s['agents']} {s['agent']} agents on {s['world']} ({s['episodes']} episodes each)")
    t.add_column("greedy outcome")
    t.add_column("agents", justify="right")
    t.add_column("rate [95% Wilson]", justify="right")
    for k in ("reached", "trapped", "crashed"):
        lo, hi = s[f"{k}_ci95"]
        t.add_row(k, str(s[k]), f"{100 * s[f'{k}_rate']:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]")
    console.print(t)
    med = s["median_episodes_to_converge"]
    console.print(f"converged: {s['converged']}/{s['agents']} agents, median episodes to converge: "
                  f"{'—' if med is None else f'{med:g}'}")
    sps = s["agent_steps_per_s"]
    console.print(f"{s['agent_steps']} agent steps in {s['wall_s']:.1f} s"
                  + ("" if sps is None else f" ({sps:,.0f} agent-steps/s)"))


def _save(out: Path, result: Any, summary: dict[str, Any]) -> None:
    from learned.agent_io import save_agents

    out.mkdir(parents=True, exist_ok=True)
    if summary["agent"] == "qlearning":
        np.savez_compressed(out / "qtables.npz", q=result.params[0].numpy(), seeds=np.array(result.seeds))
    else:
        save_agents(out / "agents.pt", result)
    np.savez_compressed(out / "curves.npz", returns=result.returns, success=result.success, crashed=result.crashed,
                        steps=result.steps, epsilon=result.epsilon,
                        episodes_to_converge=result.episodes_to_converge,
                        outcome=np.array([o.value for o in result.rollout.outcomes]))
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n")


def run(args: argparse.Namespace) -> int:
    from worldgen.registry import load_world

    if args.agents < 1:
        raise ParameterError(f"--agents must be at least 1, got {args.agents}")
    if args.threads < 1:
        raise ParameterError(f"--threads must be at least 1, got {args.threads}")
    if args.jobs is not None and args.jobs < 1:
        raise ParameterError(f"--jobs must be at least 1, got {args.jobs}")
    if args.output is not None:
        check_output_dir(args.output)
    world = load_world(args.world)
    rcfg = _reward_config(args)
    cfg = _agent_config(args)
    from learned.dqn import agent_seeds
    from learned.gridenv import make_grid_reward

    reward = make_grid_reward(world, rcfg)  # validates the reward/RS combination before training
    seeds = agent_seeds(args.seed, args.agents)
    result = _train(args, world, cfg, rcfg, reward, seeds)
    summary = summarize(result, args.agent)
    if args.output is not None:
        _save(args.output, result, summary)
    if args.json:
        print_json(summary)
    else:
        _print_summary(summary)
        if args.output is not None:
            weights = "qtables.npz" if args.agent == "qlearning" else "agents.pt"
            console.print(f"wrote {args.output}/{weights}, curves.npz, summary.json")
    return 0


def _train(args: argparse.Namespace, world: Any, cfg: Any, rcfg: Any, reward: Any, seeds: list[int]) -> Any:
    import torch
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("episodes"), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
               TextColumn("{task.fields[info]}")]
    total = args.agents * cfg.episodes
    with Progress(*columns, console=err_console, transient=True) as bar:
        task = bar.add_task(f"train {args.agent}", total=total, info="")
        if args.agent == "sb3-dqn":
            from learned.sb3_reference import train_sb3_agents

            bar.update(task, info="(SB3: progress per finished run)")
            return train_sb3_agents(world, cfg, seeds, reward_config=rcfg, jobs=args.jobs)
        from learned.dqn import BatchedDQNTrainer
        from learned.tabular import BatchedQLearningTrainer

        torch.set_num_threads(args.threads)

        def progress(p: Any) -> None:
            done = int(np.minimum(p.episodes_done, p.total_episodes).sum())
            sps = p.agent_steps / p.elapsed_s if p.elapsed_s > 0 else 0.0
            bar.update(task, completed=done,
                       info=f"{sps:,.0f} agent-steps/s · success {100 * p.recent_success:.0f}%")

        trainer = BatchedQLearningTrainer if args.agent == "qlearning" else BatchedDQNTrainer
        return trainer(world, cfg, seeds, reward=reward, reward_config=rcfg).run(progress, progress_every=50)
