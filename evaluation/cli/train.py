"""``trapbench train WORLD``: train M independent grid agents (DQN, Double DQN, SB3 DQN, or tabular
Q-learning, the control without function approximation: :mod:`learned.tabular`), or continuous
(recurrent) DDPG or FRSVG agents on the continuous POMDP world (``--agent ddpg|frsvg``:
:mod:`evaluation.cli.train_ddpg`).

``--settings paper|competent`` picks a named set of learned-agent settings (:mod:`learned.settings`);
every other option overrides it.

Shows a progress bar (finished episodes, agent-steps/s, current success rate) on stderr, then a
summary of the agents' greedy rollouts: reached / trapped / crashed with Wilson 95 % intervals,
and the median episodes to converge. ``--json`` prints the summary as one JSON object on stdout.
``-o DIR`` writes ``agents.pt`` (weights + config, :mod:`learned.agent_io`), ``curves.npz``
(per agent and episode: return, success, crashed, steps, ε, and the greedy evaluations with
``--eval-every``) and ``summary.json``; for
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

from learned.settings import NAMED_SETTINGS

from .console import console, err_console, print_json
from .outputs import check_output_dir

AGENTS = ("dqn", "ddqn", "sb3-dqn", "qlearning", "ddpg", "frsvg")
#: The continuous world's actor-critic agents (:mod:`evaluation.cli.train_ddpg`).
CONTINUOUS = ("ddpg", "frsvg")
#: Options that set a network trainer's hyper-parameters (not the tabular agent's).
NETWORK_OPTIONS = (("head", "--head"), ("batch_size", "--batch-size"), ("lr", "--lr"),
                   ("target_update", "--target-update"), ("update_every", "--update-every"),
                   ("inputs", "--inputs"))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train independent DQN / DDQN / SB3-DQN / tabular Q-learning agents on a grid world, "
                                     "or DDPG / FRSVG agents on the continuous world",
                       description=__doc__)
    p.add_argument("world", metavar="WORLD", help="world name (trapbench worlds list)")
    p.add_argument("--agent", choices=AGENTS, default="dqn", help="algorithm (default dqn)")
    p.add_argument("--settings", choices=tuple(NAMED_SETTINGS), default="paper",
                   help="named learned-agent settings the other options override (learned.settings; default paper: "
                        "Table 4 as read in DESIGN.md; competent: crash refused, cap HW, 600 episodes, ε step 0.002, "
                        "action-out head, update every 4 steps, greedy evaluation every 10 episodes, best snapshot "
                        "kept, potential reading with goal-phi map, one-hot row/column inputs; competent-v1: the "
                        "same with the [x, y] input)")
    p.add_argument("--reward", choices=("traditional", "cumulative"), default="cumulative",
                   help="reward model: traditional (crash and reach only) or the paper's cumulative map, eq. (8) "
                        "(default cumulative)")
    p.add_argument("--reading", choices=("literal", "potential", "increment"), default=None,
                   help="how the cumulative map becomes a step reward (default: literal; competent: potential)")
    p.add_argument("--goal-phi", choices=("zero", "map"), default=None,
                   help="the goal's potential under the potential/increment reading: zero (textbook) or map (its own "
                        "map value; = traditional with R_reach + γΦ(goal)) (default: zero for potential, map for "
                        "increment; competent: map)")
    p.add_argument("--rs", choices=("none", "hard", "soft"), default="none", help="region segmentation decision (default none)")
    p.add_argument("--rs-reading", choices=("markov", "entry"), default="markov",
                   help="which connectivity C(i, j, k) RS uses: markov (per cell, default) or entry (j = the border "
                        "the agent entered its region through; j joins the observation); needs --rs hard or soft")
    p.add_argument("--C", type=float, dest="C", default=None, help="cumulative reward constant C ≤ R_reach/2 (default 0.5)")
    p.add_argument("--l", type=int, dest="l", default=None, help="safety range l: the (2l+1)² square (default 1)")
    p.add_argument("--omega", type=float, default=None, help="soft RS decision ω in (0, 1), eq. (11) (default 0.5)")
    p.add_argument("--rho", type=float, default=None, help="soft RS decision ρ in (0, 1), eq. (11) (default 0.5)")
    p.add_argument("--region", type=int, default=None, help="RS region side N (default 6)")
    p.add_argument("--parts", type=int, default=None, help="RS parts per side λ (default 2)")
    p.add_argument("--gamma", type=float, default=None,
                   help="discount γ of the agent and of the potential shaping, one value for both (default 0.95)")
    p.add_argument("--agents", type=int, default=100, help="number of independent agents (default 100)")
    p.add_argument("--episodes", type=int, default=None, help="training episodes per agent (default 300; competent 600)")
    p.add_argument("--seed", type=int, default=0, help="master seed; agent seeds derive from it (default 0)")
    p.add_argument("--head", choices=("action-in", "action-out"), default=None,
                   help="Q head: the paper's 4-in/1-out Q(x,y,dx,dy) (default for dqn/ddqn) or 2-in/8-out "
                        "(competent; the only one for sb3-dqn)")
    p.add_argument("--crash", choices=("end", "refuse"), default=None,
                   help="a crash ends the episode (default) or the move is refused and R_crash paid (competent)")
    p.add_argument("--step-cap", type=_step_cap, default=None, metavar="N|HW",
                   help="steps per episode: a number or HW (= H·W) (default 2 (H + W); competent HW)")
    p.add_argument("--start", choices=("fixed", "random"), default=None,
                   help="training episodes start at the world's start (default) or on a random free cell drawn "
                        "from each agent's seed (exploring starts); evaluation always starts at the world's start")
    p.add_argument("--eps-start", type=float, default=None, help="ε of the first episode (default 0.9)")
    p.add_argument("--eps-end", type=float, default=None, dest="eps_min", metavar="EPS_END", help="smallest ε (default 0.1)")
    p.add_argument("--eps-step", type=float, default=None,
                   help="decrease of ε per finished episode (default 0.01; competent 0.002)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="episodes between greedy evaluations from the start during training; 0 = none "
                        "(default 0; competent 10)")
    p.add_argument("--converge-on", choices=("training", "greedy"), default=None,
                   help="episodes to converge measured on ε-greedy training success (default) or on the greedy "
                        "evaluations (competent; needs --eval-every)")
    p.add_argument("--keep", choices=("final", "best"), default=None,
                   help="weights kept: the final ones (default) or the best greedy snapshot, SB3 EvalCallback's rule "
                        "(competent; needs --eval-every)")
    p.add_argument("--update-every", type=int, default=None,
                   help="dqn/ddqn/sb3-dqn/ddpg/frsvg: environment steps between gradient updates (default 1; competent 4; "
                        "ddpg/frsvg cpu 4)")
    p.add_argument("--inputs", choices=("position", "rowcol"), default=None,
                   help="the position input: [x, y] (default) or a one-hot row and column (H + W inputs; the grid "
                        "agents' competent setting; ddpg/frsvg keep the paper's 40 inputs and add it after them)")
    p.add_argument("--batch-size", type=int, default=None, help="mini-batch (default 2N, N = max side; ddpg/frsvg: sequences)")
    p.add_argument("--lr", type=float, default=None, help="Adam learning rate (default 1e-3; ddpg/frsvg: actor and critic)")
    p.add_argument("--target-update", type=int, default=None,
                   help="gradient updates between target copies (default 250; ddpg/frsvg: between soft updates, K)")
    p.add_argument("--alpha", type=float, default=None,
                   help="qlearning: learning rate α of the tabular update, in (0, 1] (default 0.1)")
    p.add_argument("--preset", choices=("paper", "cpu", "cpu-recurrent", "cpu-v1"), default=None,
                   help="ddpg/frsvg: network and training settings (learned.ddpg.PRESETS, learned.frsvg.PRESETS; "
                        "default cpu: feed-forward 2 x 64, sigma 0.1, uniform warm-up, exploring starts, 400 episodes; "
                        "cpu-recurrent: the same with LSTM 64 on windows; cpu-v1: the first cpu preset; "
                        "paper: Table 5, days per agent)")
    p.add_argument("--bptt", choices=("episode", "window"), default=None,
                   help="ddpg/frsvg: BPTT over whole episodes (RDPG) or over windows from the stored state after a burn-in "
                        "(R2D2; frsvg's default, its 'fast' reading)")
    p.add_argument("--map", choices=("known", "observed"), default=None,
                   help="ddpg/frsvg: region segmentation of the true map or of each agent's map as seen (default known)")
    p.add_argument("--threads", type=int, default=1, help="torch threads of the trapbench trainer (default 1)")
    p.add_argument("--jobs", type=int, default=None, help="sb3-dqn: parallel processes (default: one per core)")
    p.add_argument("-o", "--output", type=Path, default=None, help="run directory to write")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(handler=run)


def _step_cap(text: str) -> int | str:
    """``--step-cap``: a positive integer or ``HW``."""
    if text.upper() == "HW":
        return "HW"
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of steps or HW, got {text!r}") from None


#: Options given as ``config`` keys of an [[agent]] table (option dest -> key), when set.
CONFIG_OPTIONS = ("reading", "goal_phi", "rs", "rs_reading", "C", "l", "omega", "rho", "region", "parts", "gamma",
                  "episodes", "head", "crash", "step_cap", "start", "eps_start", "eps_min", "eps_step", "eval_every",
                  "converge_on", "keep", "update_every", "batch_size", "lr", "target_update", "alpha",
                  "inputs")


def _configs(args: argparse.Namespace) -> tuple[Any, Any]:
    """(agent config, RewardConfig) the options ask for: an [[agent]] config table over the named
    settings, split as the harness splits it (:class:`evaluation.learned_backends.GridAgentBackend`)."""
    from evaluation.learned_backends import DQNBackend, QLearningBackend

    if args.rs_reading != "markov" and args.rs == "none":
        raise ParameterError(f"--rs-reading {args.rs_reading} chooses how region segmentation is read; "
                             "it needs --rs hard or --rs soft")
    if args.agent == "qlearning":
        given = [flag for name, flag in NETWORK_OPTIONS if getattr(args, name) is not None]
        if given:
            raise ParameterError(f"{', '.join(given)}: network options; --agent qlearning has no network")
    elif args.alpha is not None:
        raise ParameterError("--alpha is the tabular learning rate; it needs --agent qlearning")
    if args.agent == "sb3-dqn" and args.head not in (None, "action-out"):
        raise ParameterError("--agent sb3-dqn supports only --head action-out (SB3's Q network outputs one value per action)")
    config: dict[str, Any] = {"reward": args.reward, "settings": args.settings}
    config.update({k: getattr(args, k) for k in CONFIG_OPTIONS if getattr(args, k) is not None})
    if args.agent == "sb3-dqn":
        config["head"] = "action-out"
    backend = (QLearningBackend("qlearning") if args.agent == "qlearning"
               else DQNBackend("ddqn" if args.agent == "ddqn" else "dqn"))
    return backend.split(config)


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
    out["converge_on"] = result.config.converge_on
    out["keep"] = result.config.keep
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
    console.print(f"converged ({s['converge_on']}): {s['converged']}/{s['agents']} agents, median episodes to converge: "
                  f"{'—' if med is None else f'{med:g}'}")
    sps = s["agent_steps_per_s"]
    console.print(f"{s['agent_steps']} agent steps in {s['wall_s']:.1f} s"
                  + ("" if sps is None else f" ({sps:,.0f} agent-steps/s)"))


def _save(out: Path, result: Any, summary: dict[str, Any]) -> None:
    from learned.agent_io import save_agents

    out.mkdir(parents=True, exist_ok=True)
    if summary["agent"] in CONTINUOUS:
        from .train_ddpg import save_actors

        save_actors(out / "actors.pt", result, summary["agent"])
    elif summary["agent"] == "qlearning":
        np.savez_compressed(out / "qtables.npz", q=result.params[0].numpy(), seeds=np.array(result.seeds))
    else:
        save_agents(out / "agents.pt", result)
    np.savez_compressed(out / "curves.npz", returns=result.returns, success=result.success, crashed=result.crashed,
                        steps=result.steps, epsilon=result.epsilon,
                        episodes_to_converge=result.episodes_to_converge,
                        outcome=np.array([o.value for o in result.rollout.outcomes]),
                        **({} if result.greedy is None else {"greedy": result.greedy, "kept_episode": result.kept_episode}))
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
    from learned.dqn import agent_seeds

    if args.agent in CONTINUOUS:
        from .train_ddpg import configs

        cfg, rcfg = configs(args)
        reward = None
    else:
        from learned.gridenv import make_grid_reward

        if any(getattr(args, k) is not None for k in ("preset", "bptt", "map")):
            raise ParameterError("--preset, --bptt and --map are options of the continuous agents (--agent ddpg|frsvg)")
        cfg, rcfg = _configs(args)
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
            weights = {"qlearning": "qtables.npz", "ddpg": "actors.pt", "frsvg": "actors.pt"}.get(args.agent, "agents.pt")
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
        torch.set_num_threads(args.threads)
        if args.agent in CONTINUOUS:
            from .train_ddpg import train as train_ddpg

            return train_ddpg(args, world, cfg, rcfg, seeds, bar, task)
        from learned.dqn import BatchedDQNTrainer
        from learned.tabular import BatchedQLearningTrainer


        def progress(p: Any) -> None:
            done = int(np.minimum(p.episodes_done, p.total_episodes).sum())
            sps = p.agent_steps / p.elapsed_s if p.elapsed_s > 0 else 0.0
            bar.update(task, completed=done,
                       info=f"{sps:,.0f} agent-steps/s · success {100 * p.recent_success:.0f}%")

        trainer = BatchedQLearningTrainer if args.agent == "qlearning" else BatchedDQNTrainer
        return trainer(world, cfg, seeds, reward=reward, reward_config=rcfg).run(progress, progress_every=50)
