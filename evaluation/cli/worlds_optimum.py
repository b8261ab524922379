"""``trapbench worlds optimum``: the exact optimum of a reward and the random walk's chance of the goal.

For a world and a learned row's settings (the reward options of ``worlds reward``, plus the RS
reading, γ, the crash mode, the step cap and the start mode) it prints the outcome of the exact
optimal policy's greedy rollout (value iteration, :mod:`learned.optimum`, scored by the harness like
a trained agent), its length in moves and cells against the A* optimum, and the exact probability
that a uniform random walker (the ε = 1 behaviour) reaches the goal in one episode
(:mod:`learned.reach`). ``--json`` prints the same as one object (keys ``world``, ``reward``,
``optimum``, ``reach``).
"""
from __future__ import annotations

import argparse
from dataclasses import asdict
from learned.rewards import RewardConfig
from worldgen.registry import resolve

from ..diagnosis import exact_columns
from .console import console, print_json
from .train import _step_cap
from .worlds_analysis import add_reward_options, reward_config_from_args


def register(wsub: argparse._SubParsersAction) -> None:
    p = wsub.add_parser("optimum", help="exact optimum of a reward (value iteration) and the random walk's "
                                        "probability of finding the goal")
    p.add_argument("world", metavar="WORLD", help="world name, e.g. fig13, env1, trap:seed=3")
    add_reward_options(p)
    d = RewardConfig()
    p.add_argument("--rs-reading", choices=("markov", "entry"), default="markov",
                   help="how region segmentation is read (entry: the state carries the entry border)")
    p.add_argument("--gamma", type=float, default=d.gamma, help=f"discount of agent and shaping (default {d.gamma})")
    p.add_argument("--crash", choices=("end", "refuse"), default="end",
                   help="a crash ends the episode (default) or the move is refused and R_crash paid")
    p.add_argument("--step-cap", type=_step_cap, default=None, metavar="N|HW",
                   help="steps per episode: caps the rollout and the random walk (default 2 (H + W))")
    p.add_argument("--start", choices=("fixed", "random"), default="fixed",
                   help="training starts of the random walk: the world's start, or exploring starts")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    p.set_defaults(handler=cmd_optimum)


def cmd_optimum(args: argparse.Namespace) -> int:
    world = resolve(args.world).world
    cfg = reward_config_from_args(args, world, rs_reading=args.rs_reading, gamma=args.gamma)
    cols = exact_columns(args.world, cfg, args.crash, args.step_cap, args.start)
    if args.json:
        print_json({**cols.to_json(), "reward": asdict(cfg)})
        return 0
    opt, reach = cols.optimum, cols.reach
    rs = f", rs={cfg.rs} ({cfg.rs_reading})" if cfg.rs != "none" else ""
    goal = f", goal_phi={cfg.goal_phi}" if cfg.reading != "literal" else ""
    console.print(f"{world.name}: {cfg.model} reward ({cfg.reading}{goal}{rs}), γ={cfg.gamma:g}, "
                  f"crash {opt.crash}, step cap {opt.step_cap}", highlight=False, soft_wrap=True)
    note = "" if opt.converged else f" [not converged: residual {opt.residual:.3g}]"
    console.print(f"optimum: {cols.outcome.value} after {opt.moves} moves ({opt.length_cells:.1f} cells; "
                  f"A* {opt.astar_cells:.1f} cells); V*(start) = {opt.start_value:.4g}, action gap at the start "
                  f"{opt.start_gap:.3g}{note}", highlight=False, soft_wrap=True)
    where = "from the start" if reach.start == "fixed" else "from an exploring start (average over free cells)"
    bound = f" (exact within +{reach.bound:.2g})" if reach.bound else ""
    console.print(f"random walk (ε = 1): reaches the goal in one episode {where} with probability "
                  f"{reach.probability:.3g}{bound}", highlight=False, soft_wrap=True)
    return 0
