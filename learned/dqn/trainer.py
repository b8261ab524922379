"""Train M independent DQN / Double DQN agents at once on one grid world.

Per agent: its own weights, target network, Adam state (elementwise over the stacked tensors),
replay memory (a row of :class:`StackedReplay`), ε schedule (by its own finished-episode count) and
random streams (:class:`AgentStreams`, keyed by the agent's seed). The M agents share only the
world, the reward table and the tensor operations. When an agent finishes ``config.episodes``
episodes its weights are taken as its result (after that step's update); until it is dropped
from the stacked tensors (finished agents leave in groups of at least M/8) nothing it does is
recorded or kept, and it cannot influence the others. Training ends when every agent has finished.

Per environment step and agent, in this order (Algorithm 2; a plain single-agent implementation in
tests/test_dqn.py follows the same order and random draws and matches update for update):

1. two exploration draws u0, u1: with probability ε (u0 < ε) the action is floor(8 u1), else
   argmax_a Q(s, a) (first maximum);
2. the environment step, the transition (s, a, r, s', terminal) stored;
3. once ``learning_starts`` transitions are stored, on every ``update_every``-th lockstep step
   (counted from the first, the same steps for every agent), one gradient update on B = batch_size
   transitions drawn uniformly (B sampling draws): loss = mean over the batch of the squared TD
   error (eq. 4; or Huber, ``config.loss``), optionally each agent's gradient clipped to
   ``config.max_grad_norm``, target r + γ (1 − terminal) max_a' Q⁻(s', a') (DQN) or
   Q⁻(s', argmax_a' Q(s', a')) (Double DQN); Adam step; every ``target_update`` updates the
   target network is set to the online one.

Crashed, goal and step-cap ends reset the agent to the start (its next exploring start under
``start = random``); only goal and crash ends are terminal (a step-cap end still bootstraps).
Greedy evaluation during training and the kept snapshot: :mod:`learned.lockstep`.

States are the env's state ids (:class:`learned.gridenv.GridDynamics`: the flat cell, or cell and
entry border under the entry RS reading); replay, the target Q table and the observation table
(``[x, y]`` or ``[x, y, j]``, the network input) are indexed by them.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Sequence

import numpy as np
import torch

from worldgen.errors import ParameterError
from worldgen.world import World

from learned.checkpoint import Checkpoint, Resumable
from learned.gridenv import GridDynamics, RolloutResult, greedy_rollout, reward_config_dict
from learned.lockstep import EpisodeCurves, LockstepTrainer, Progress, TrainResult, epsilon_greedy
from learned.rng import EXPLORE, SAMPLE, AgentStreams, init_seed

from .config import DQNConfig
from .numerics import flush_denormals
from .nets import (InputTable, Params, forward, head_input, init_agent_params, layer_sizes, make_optimizer, q_all,
                   stack_params, td_grads)
from .replay import StackedReplay


#: Largest per-run table of target Q values (M × states × 8 float32) kept instead of target passes.
TARGET_TABLE_BYTES = 256 * 2**20


def greedy_policy(params: Params, head: str, obs_table: torch.Tensor) -> Callable[[np.ndarray], np.ndarray]:
    """The stacked agents' greedy policy on state ids: (M,) states -> (M,) actions (``obs_table``
    is the observation of each state id, :meth:`GridDynamics.observations`)."""
    inputs = InputTable(obs_table, head)

    def act(states: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            q = q_all(params, head, inputs(torch.from_numpy(np.asarray(states, dtype=np.int64))[:, None]))
        return q[:, 0, :].argmax(-1).numpy()

    return act


def evaluate_greedy(params: Params, head: str, max_steps: int, dynamics: GridDynamics,
                    inputs: str = "position") -> RolloutResult:
    """Greedy rollouts of the stacked agents (outcome reached / trapped / crashed) in the MDP they
    were trained on (:func:`learned.gridenv.grid_dynamics`: the entry RS reading changes the state)
    with the position input ``inputs`` they were trained with."""
    obs = torch.from_numpy(dynamics.observations(inputs))
    return greedy_rollout(dynamics, greedy_policy(params, head, obs), params[0].shape[0], max_steps)


def clip_per_agent(params: Params, max_norm: float) -> None:
    """Scale each agent's gradient (row k of every stacked tensor) to norm at most ``max_norm``.

    The norm is over that agent's own parameters only, so clipping couples no agents."""
    sq = sum(p.grad.pow(2).flatten(1).sum(1) for p in params)
    scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
    for p in params:
        p.grad.mul_(scale.view(-1, *([1] * (p.dim() - 1))))


class BatchedDQNTrainer(Resumable, LockstepTrainer):
    """M agents, one per seed; see the module docstring for the exact update."""

    def __init__(self, world: World, config: DQNConfig, seeds: Sequence[int], reward: Any = None,
                 reward_config: Any = None) -> None:
        super().__init__(world, config, seeds, reward, reward_config)
        self.m_total = self.m             # self.m: agents still in the batch
        self.alive = np.arange(self.m)    # their indices among all agents
        dyn = self.env.dynamics
        sizes = layer_sizes(self.cfg.head, self.cfg.hidden, dyn.observation_width(self.cfg.inputs))
        self.online = stack_params([init_agent_params(init_seed(s), sizes) for s in self.seeds])
        for p in self.online:
            p.requires_grad_(True)
        self.target = [p.detach().clone() for p in self.online]
        self.opt = make_optimizer(self.online, self.cfg.lr, self.cfg.adam_betas, self.cfg.adam_eps)
        self.replay = StackedReplay(self.m, self.cfg.capacity, dyn.num_states)
        seeds_arr = np.array(self.seeds, dtype=np.uint64)
        self.explore = AgentStreams(seeds_arr, EXPLORE)
        self.sample = AgentStreams(seeds_arr, SAMPLE)
        self.obs = torch.from_numpy(dyn.observations(self.cfg.inputs))
        self.updates = 0
        # The target network is constant between copies, so its Q values at every state are
        # computed once per copy and looked up (when the table is small), instead of a forward
        # pass over every mini-batch. Under the entry reading most of the H·W·(4λ + 1) state ids
        # are never visited (a quarter of them after 30 episodes of 100 agents on fig13), so
        # there a row is computed when a mini-batch first needs it after a copy (``_fresh``).
        self.use_table = self.m * dyn.num_states * 8 * 4 <= TARGET_TABLE_BYTES
        self.target_q: torch.Tensor | None = None
        self._fresh: np.ndarray | None = None
        if self.use_table and dyn.entry is not None:
            self.target_q = torch.zeros(self.m, dyn.num_states, 8)
            self._fresh = np.zeros(dyn.num_states, dtype=bool)
        self._refresh_target()

    @property
    def net_inputs(self) -> InputTable:
        """The network input of every state id (made on first use: trainers pickled before it
        existed resume with it)."""
        table = self.__dict__.get("_net_inputs")
        if table is None:
            table = self._net_inputs = InputTable(self.obs, self.cfg.head)
        return table

    def _refresh_target(self) -> None:
        with torch.no_grad():
            for t, p in zip(self.target, self.online):
                t.copy_(p)
            if self._fresh is not None:
                self._fresh[:] = False
            elif self.use_table:
                self.target_q = q_all(self.target, self.cfg.head, self.net_inputs.every_state(self.m))

    def _target_values(self, s2: np.ndarray) -> torch.Tensor:
        """Q⁻(s', ·) for the mini-batch: (M, B, 8)."""
        if self.target_q is not None:
            idx = s2.astype(np.int64)
            if self._fresh is not None:
                need = np.unique(idx[~self._fresh[idx]])
                if need.size:
                    rows = torch.from_numpy(need)
                    self.target_q[:, rows] = q_all(self.target, self.cfg.head, self.net_inputs(rows.expand(self.m, -1)))
                    self._fresh[need] = True
            t = torch.from_numpy(idx)
            return self.target_q.gather(1, t[:, :, None].expand(-1, -1, 8))
        return q_all(self.target, self.cfg.head, self.net_inputs(torch.from_numpy(s2.astype(np.int64))))

    def _update(self) -> np.ndarray:
        cfg = self.cfg
        idx = np.floor(self.sample.uniform(cfg.batch_size) * self.replay.size).astype(np.int64)
        s, a, r, s2, term = self.replay.gather(idx)
        s_t, s2_t = torch.from_numpy(s.astype(np.int64)), torch.from_numpy(s2.astype(np.int64))
        a_t = torch.from_numpy(a.astype(np.int64))
        fwd = None
        with torch.no_grad():
            q2_target = self._target_values(s2)
            if cfg.algo == "ddqn" and cfg.head == "action-out":
                # One forward pass over s and s' (the same numbers as two): Q(s', ·) for the
                # argmax, the s rows kept for the TD backward pass.
                fwd = forward(self.online, self.net_inputs(torch.cat([s_t, s2_t], 1)))
                a2 = fwd[1][:, s_t.shape[1]:].argmax(-1, keepdim=True)
            elif cfg.algo == "ddqn":
                a2 = q_all(self.online, cfg.head, self.net_inputs(s2_t)).argmax(-1, keepdim=True)
            if cfg.algo == "ddqn":
                v2 = q2_target.gather(2, a2)[:, :, 0]
            else:
                v2 = q2_target.max(-1).values
            y = torch.from_numpy(r) + cfg.gamma * (1.0 - torch.from_numpy(term.astype(np.float32))) * v2
            # With the joint pass made, its input (s rows first) is the TD input: no second one.
            x = fwd[0][0] if fwd is not None else head_input(cfg.head, self.net_inputs(s_t), a_t)
            per_agent, grads = td_grads(self.online, cfg.head, x, a_t, y, cfg.loss, fwd)
        for p, g in zip(self.online, grads):
            p.grad = g
        if cfg.max_grad_norm is not None:
            clip_per_agent(self.online, cfg.max_grad_norm)
        self.opt.step()
        self.updates += 1
        if self.updates % cfg.target_update == 0:
            self._refresh_target()
        return per_agent.numpy()

    def _drop(self, keep: np.ndarray) -> None:
        """Remove the agents where ``keep`` is False from every stacked tensor and array.

        Their results are already recorded; the others' weights, Adam moments, target networks,
        replay rows, random streams and env states are carried over unchanged (agents are
        independent), so dropping only saves compute."""
        k = torch.from_numpy(np.flatnonzero(keep))
        with torch.no_grad():
            new_online = [p[k].detach().clone().requires_grad_(True) for p in self.online]
            new_opt = make_optimizer(new_online, self.cfg.lr, self.cfg.adam_betas, self.cfg.adam_eps)
            for old, new in zip(self.online, new_online):
                st = self.opt.state.get(old)
                if st:
                    new_opt.state[new] = {"step": st["step"].clone(), "exp_avg": st["exp_avg"][k].clone(),
                                          "exp_avg_sq": st["exp_avg_sq"][k].clone()}
            self.target = [t[k].clone() for t in self.target]
            if self.target_q is not None:
                self.target_q = self.target_q[k].clone()
        self.online, self.opt = new_online, new_opt
        self.replay.select(keep)
        self.explore.select(keep)
        self.sample.select(keep)
        self.env.select(keep)
        self.alive = self.alive[keep]
        self.m = int(keep.sum())

    def run(self, progress: Callable[[Progress], None] | None = None, progress_every: int = 200,
            max_env_steps: int | None = None, checkpoint: Checkpoint | None = None) -> TrainResult:
        """Train until every agent has finished its episodes (or ``max_env_steps`` lockstep steps,
        after which unfinished agents keep their current weights and unplayed episodes stay 0).

        Agents that have finished are dropped from the batch (see :meth:`_drop`), so one trainer
        runs once to completion; a run stopped by ``max_env_steps`` may be continued by calling
        ``run`` again (its episodes are then counted afresh). With a ``checkpoint`` the trainer
        saves itself there now and then; a trainer loaded from one continues where it was saved
        (:mod:`learned.checkpoint`, same bits). Denormals are flushed to zero meanwhile
        (:mod:`learned.dqn.numerics`: same bits, much faster Adam)."""
        with flush_denormals():
            return self._train(progress, progress_every, max_env_steps, checkpoint)

    def _fresh_loop(self) -> dict[str, Any]:
        """The training loop's state before the first step (rows: local, first ``self.m`` used, or global)."""
        M, E = self.m_total, self.cfg.episodes
        return {"curves": EpisodeCurves(M, E), "ep_crash": np.zeros(M, dtype=bool), "done_eps": np.zeros(M, dtype=np.int64),
                "done_global": np.zeros(M, dtype=np.int64), "losses": [],
                "final": [torch.zeros_like(p, requires_grad=False) for p in self.online],
                "best": [torch.zeros_like(p, requires_grad=False) for p in self.online] if self.cfg.keep == "best" else None,
                "state": self.env.reset(), "agent_steps": 0, "env_steps": 0, "elapsed": 0.0}

    def _train(self, progress: Callable[[Progress], None] | None, progress_every: int,
               max_env_steps: int | None, checkpoint: Checkpoint | None = None) -> TrainResult:
        loop = self._resumed()
        if loop is None:
            if self.m < self.m_total:
                raise ParameterError("this trainer has finished training (its agents left the batch); make a new one")
            loop = self._fresh_loop()
        cfg, M, E = self.cfg, self.m_total, self.cfg.episodes
        curves, ep_crash, done_eps, done_global = loop["curves"], loop["ep_crash"], loop["done_eps"], loop["done_global"]
        losses: list[np.ndarray] = loop["losses"]
        final, best, state = loop["final"], loop["best"], loop["state"]
        agent_steps, env_steps = loop["agent_steps"], loop["env_steps"]
        t0 = time.perf_counter() - loop["elapsed"]
        while self.m > 0 and (max_env_steps is None or env_steps < max_env_steps):
            m = self.m
            gid = self.alive
            de = done_eps[:m]
            active = de < E
            eps = cfg.epsilon(de)
            with torch.no_grad():
                q = q_all(self.online, cfg.head, self.net_inputs(torch.from_numpy(state)[:, None]))
            act = epsilon_greedy(self.explore, eps, q[:, 0, :].argmax(-1).numpy())
            st = self.env.step(act)
            self.replay.add(st.prev_state, act, st.reward, st.next_state, st.terminated)
            ec = ep_crash[:m]
            ec |= st.crashed
            env_steps += 1
            agent_steps += int(active.sum())
            fin = st.done & active
            if fin.any():
                k = gid[fin]
                curves.record(st, fin, k, de[fin], ec, eps)
                de[fin] += 1
                done_global[k] += 1
                ec[fin] = False
            state = st.state
            if self.replay.size >= cfg.learning_starts and (env_steps - 1) % cfg.update_every == 0:
                full = np.full(M, np.nan, dtype=np.float32)
                full[gid] = self._update()
                full[gid[~active]] = np.nan
                losses.append(full)
            due = self.evaluation.due(fin, de)
            if due.any():
                self._evaluate_during_training(due, gid, de, best)
            just = fin & (de == E)
            if just.any():
                loc = torch.from_numpy(np.flatnonzero(just))
                glob = torch.from_numpy(gid[just])
                with torch.no_grad():
                    for f, p in zip(final, self.online):
                        f[glob] = p[loc]
                keep = de < E
                # Drop finished agents in groups (each drop copies the stacked state once).
                if not keep.any() or (~keep).sum() >= max(1, m // 8):
                    self._drop(keep)
                    state = state[keep]
                    done_eps[: self.m] = de[keep]
                    ep_crash[: self.m] = ec[keep]
            if progress is not None and env_steps % progress_every == 0:
                progress(self._snapshot(env_steps, agent_steps, done_global, curves.success, t0))
            if checkpoint is not None and self.m > 0 and checkpoint.due():
                self._save(checkpoint, {**loop, "state": state, "agent_steps": agent_steps, "env_steps": env_steps,
                                        "elapsed": time.perf_counter() - t0})
        wall = time.perf_counter() - t0
        if progress is not None:
            progress(self._snapshot(env_steps, agent_steps, done_global, curves.success, t0))
        with torch.no_grad():
            rest = done_global[self.alive] < E
            loc = torch.from_numpy(np.flatnonzero(rest))
            glob = torch.from_numpy(self.alive[rest])
            for f, p in zip(final, self.online):
                f[glob] = p[loc].detach()
        params = final
        if best is not None:
            have = torch.from_numpy(self.evaluation.best_episode > 0)
            params = [torch.where(have.view(-1, *([1] * (f.dim() - 1))), b, f) for b, f in zip(best, final)]
        rollout = evaluate_greedy(params, cfg.head, cfg.step_cap, self.env.dynamics, cfg.inputs)
        rc_dict = reward_config_dict(self.reward_config, self.env.reward)
        return TrainResult(self.world, cfg, self.seeds, params, curves.returns, curves.success, curves.crashed,
                           curves.steps, curves.epsilon, np.array(losses, dtype=np.float32).reshape(-1, M),
                           self._converged(curves.success), rollout, agent_steps, env_steps, wall, rc_dict,
                           **self._greedy_fields())

    def _evaluate_during_training(self, due: np.ndarray, gid: np.ndarray, done_eps: np.ndarray,
                                  best: list[torch.Tensor] | None) -> None:
        """Greedy rollouts of the agents where ``due`` (local rows) from the start, recorded; with
        ``keep = best`` an improved agent's weights are copied into ``best`` (global rows)."""
        loc = np.flatnonzero(due)
        with torch.no_grad():
            sub = [p[torch.from_numpy(loc)].detach() for p in self.online]
        roll = greedy_rollout(self.env.dynamics, greedy_policy(sub, self.cfg.head, self.obs), len(loc), self.cfg.step_cap)
        better = self.evaluation.record(gid[loc], done_eps[loc], roll)
        if best is not None and better.any():
            glob = torch.from_numpy(gid[loc][better])
            with torch.no_grad():
                for b, p in zip(best, sub):
                    b[glob] = p[torch.from_numpy(np.flatnonzero(better))]


def train_agents(world: World, config: DQNConfig, seeds: Sequence[int], reward: Any = None,
                 reward_config: Any = None, progress: Callable[[Progress], None] | None = None,
                 checkpoint: Checkpoint | None = None) -> TrainResult:
    """Train one agent per seed with the batched trainer (see :class:`BatchedDQNTrainer`); with a
    ``checkpoint``, resume the trainer saved there (if any) and save it there while training."""
    def make() -> BatchedDQNTrainer:
        return BatchedDQNTrainer(world, config, seeds, reward=reward, reward_config=reward_config)

    trainer = make() if checkpoint is None else checkpoint.resume_or(BatchedDQNTrainer, make)
    return trainer.run(progress, checkpoint=checkpoint)


def agent_seeds(seed: int, agents: int) -> list[int]:
    """Seeds of ``agents`` agents of a run with master seed ``seed`` (prefix-stable in ``agents``)."""
    if agents < 1:
        raise ParameterError(f"number of agents must be at least 1, got {agents}")
    return [int(x) for x in np.random.SeedSequence(int(seed)).generate_state(agents, dtype=np.uint32)]
