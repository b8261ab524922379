"""DQN training throughput and memory: SB3 DQN (one process per core) vs trapbench's batched trainer.

Same world (env1 by default), reward (cumulative, hard RS), network (2-in/8-out, 2 × 128 ReLU),
mini-batch 2N and one gradient update per environment step. Prints aggregate agent-environment
steps per second, training included, the ratio (target ≥ 5×), the peak resident memory, the
replay memory a full default run of M agents can need, and either a projection or (``--full``)
a measurement of the wall time of one 100-agent cell to the default episode budget.

    python benchmarks/dqn.py [--world env1] [--agents 100] [--steps 300] [--sb3-episodes 40] [--full] [--ftz]

``--ftz`` also trains M agents for ``--age`` lockstep steps (long enough for dead ReLU units to
leave Adam moments at denormals) and then times the Adam step without and with denormals flushed
to zero (the trainer's setting, learned/dqn/numerics.py).

``--lookup`` times the competent setting's DDQN (one-hot row-and-column input, 2-in/8-out head,
an update every 4 steps) on ``--world`` with M = ``--agents``, with the first layer as a dense
matrix product and as the row lookup the trainer uses (learned/dqn/nets.py, ``InputTable``),
alternating, ``--steps`` lockstep steps each, and checks that both end with the same weights bit
for bit.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import resource
import time

import numpy as np
import torch

import learned.dqn.trainer as trainer_module
from learned.dqn import BatchedDQNTrainer, DQNConfig, agent_seeds
from learned.rewards import RewardConfig
from learned.sb3_reference import train_sb3_agents
from worldgen.registry import load_world


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="env1")
    ap.add_argument("--agents", type=int, default=100)
    ap.add_argument("--steps", type=int, default=300, help="lockstep steps timed for the trapbench trainer")
    ap.add_argument("--sb3-episodes", type=int, default=40, help="episodes per SB3 agent")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--full", action="store_true", help="also train one full cell to the default episode budget")
    ap.add_argument("--ftz", action="store_true", help="also compare flush-to-zero on and off on an aged trainer")
    ap.add_argument("--age", type=int, default=3000, help="lockstep steps before the --ftz comparison")
    ap.add_argument("--lookup", action="store_true",
                    help="only compare the dense first layer with the row lookup (competent DDQN, rowcol input)")
    a = ap.parse_args()
    world = load_world(a.world)
    if a.lookup:
        torch.set_num_threads(a.threads)
        lookup_comparison(world, a.agents, a.steps)
        return
    rc = RewardConfig(model="cumulative", rs="hard")
    cores = os.cpu_count() or 1
    cfg = DQNConfig(head="action-out").resolved(world)
    print(f"world {world.name} {world.shape}, batch {cfg.batch_size}, capacity {cfg.capacity}, "
          f"step cap {cfg.step_cap}, {cores} cores, load average {os.getloadavg()[0]:.1f} (timings are noisy)")

    sb3 = train_sb3_agents(world, DQNConfig(head="action-out", episodes=a.sb3_episodes), list(range(cores)),
                           reward_config=rc, jobs=cores)
    # Concurrent processes: aggregate = sum of each process's own training rate (process start-up
    # and imports excluded, which favours SB3).
    per = [n / t for n, t in zip(sb3.extra["run_agent_steps"], sb3.extra["run_wall_s"])]
    sb3_sps = float(sum(per))
    print(f"SB3 DQN, {cores} processes x 1 agent: {sb3.agent_steps} agent steps, per-process "
          f"{', '.join(f'{x:,.0f}' for x in per)} steps/s -> {sb3_sps:,.0f} agent-steps/s aggregate "
          f"({sb3.agent_steps / sb3.wall_s:,.0f} counting process start-up)")

    torch.set_num_threads(a.threads)
    big = DQNConfig(head="action-out", episodes=10_000)
    tr = BatchedDQNTrainer(world, big, agent_seeds(0, a.agents), reward_config=rc)
    tr.run(max_env_steps=cfg.learning_starts + 20)          # warm up past learning_starts
    res = tr.run(max_env_steps=a.steps)
    ours = res.agent_steps / res.wall_s
    print(f"trapbench batched DQN, M = {a.agents}, {a.threads} thread(s): {res.agent_steps} agent steps in "
          f"{res.wall_s:.1f} s -> {ours:,.0f} agent-steps/s ({1000 * res.wall_s / res.env_steps:.1f} ms per lockstep step)")
    print(f"speed-up: {ours / sb3_sps:.1f}x (target >= 5x)")
    for head in ("action-in",):
        tr2 = BatchedDQNTrainer(world, DQNConfig(head=head, episodes=10_000), agent_seeds(0, a.agents), reward_config=rc)
        tr2.run(max_env_steps=cfg.learning_starts + 20)
        r2 = tr2.run(max_env_steps=a.steps // 2)
        print(f"  (paper head {head}: {r2.agent_steps / r2.wall_s:,.0f} agent-steps/s)")

    full_cfg = DQNConfig().resolved(world)
    worst = a.agents * min(full_cfg.capacity, full_cfg.episodes * full_cfg.step_cap)
    print(f"replay: {tr.replay.nbytes / 2**20:.1f} MiB allocated after {tr.replay.size} steps; a full default run "
          f"stores at most {worst / a.agents:,.0f} transitions per agent = {worst * 10 / 2**20:,.0f} MiB for M = {a.agents}; "
          f"the whole paper capacity filled would be {a.agents * full_cfg.capacity * 10 / 2**30:.2f} GiB")
    print(f"peak resident memory so far: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GiB")
    mean_len = float(np.mean(sb3.steps)) if sb3.steps.size else float("nan")
    print(f"projection for one {a.agents}-agent cell ({full_cfg.episodes} episodes, mean episode length "
          f"{mean_len:.0f} steps in SB3's first {a.sb3_episodes}, up to {full_cfg.step_cap}): "
          f"{full_cfg.episodes * mean_len * res.wall_s / res.env_steps / 60:.1f} min at that length, "
          f"{full_cfg.episodes * full_cfg.step_cap * res.wall_s / res.env_steps / 60:.1f} min if every episode hits the cap")
    if a.ftz:
        ftz_comparison(world, rc, a.agents, a.age)
    if a.full:
        t0 = time.perf_counter()
        full = BatchedDQNTrainer(world, DQNConfig(), agent_seeds(0, a.agents), reward_config=rc).run()
        print(f"full cell: {time.perf_counter() - t0:.0f} s wall, {full.env_steps} lockstep steps, "
              f"outcomes {full.outcome_counts()}, peak RSS "
              f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f} GiB")


def lookup_comparison(world, agents: int, steps: int, rounds: int = 2) -> None:
    """ms per lockstep step of the competent DDQN with the dense first layer and with the row lookup."""
    import learned.dqn.nets as nets
    from learned.settings import NAMED_SETTINGS

    comp = NAMED_SETTINGS["competent"]
    cfg = DQNConfig(algo="ddqn", **{k: v for k, v in comp.items() if k not in ("reading", "goal_phi")})
    rc = RewardConfig(model="cumulative", reading="potential", goal_phi="map", gamma=cfg.gamma)
    lookup = nets.hot_columns
    times: dict[str, list[float]] = {"dense": [], "lookup": []}
    weights: dict[str, list[torch.Tensor]] = {}
    print(f"world {world.name} {world.shape}, DDQN competent, M = {agents}, {steps} lockstep steps per timing, "
          f"load average {os.getloadavg()[0]:.1f} (timings are noisy)")
    try:
        for _ in range(rounds):
            for name in ("dense", "lookup"):
                nets.hot_columns = lookup if name == "lookup" else (lambda table: None)
                tr = BatchedDQNTrainer(world, cfg, agent_seeds(0, agents), reward_config=rc)
                tr.run(max_env_steps=cfg.resolved(world).learning_starts + 20)
                t0 = time.perf_counter()
                tr.run(max_env_steps=steps)
                times[name].append(1000 * (time.perf_counter() - t0) / steps)
                weights[name] = [p.detach().clone() for p in tr.online]
    finally:
        nets.hot_columns = lookup
    same = all(torch.equal(a.view(torch.int32), b.view(torch.int32)) for a, b in zip(weights["dense"], weights["lookup"]))
    d, k = min(times["dense"]), min(times["lookup"])
    print(f"dense first layer: {', '.join(f'{t:.2f}' for t in times['dense'])} ms per step; row lookup: "
          f"{', '.join(f'{t:.2f}' for t in times['lookup'])} ms per step; best of each: {d:.2f} vs {k:.2f} "
          f"({100 * (1 - k / d):.0f}% less); weights bit-identical: {same}")


def ftz_comparison(world, rc: RewardConfig, agents: int, age: int) -> None:
    """Adam step of an aged trainer without and then with denormals flushed (the trainer's setting).

    Off first: a flushed step zeroes the denormal moments, after which both would be fast."""
    tr = BatchedDQNTrainer(world, DQNConfig(episodes=10_000), agent_seeds(0, agents), reward_config=rc)
    flush = trainer_module.flush_denormals
    trainer_module.flush_denormals = contextlib.nullcontext   # age it the way it was before
    try:
        tr.run(max_env_steps=age)
    finally:
        trainer_module.flush_denormals = flush
    tiny = torch.finfo(torch.float32).tiny
    m = tr.opt.state[tr.online[2]]["exp_avg"]
    frac = float(((m != 0) & (m.abs() < tiny)).float().mean())
    print(f"after {age} lockstep steps: {100 * frac:.1f}% of the 128x128 layer's Adam first moments are denormal")
    for flush in (False, True):
        torch.set_flush_denormal(flush)
        t0 = time.perf_counter()
        for _ in range(10):
            tr.opt.step()
        print(f"  Adam step, flush-to-zero {'on' if flush else 'off'}: {(time.perf_counter() - t0) * 100:.1f} ms")
    torch.set_flush_denormal(False)


if __name__ == "__main__":
    main()
