"""Learned backends the harness knows: adapters from ``[[agent]]`` entries to the trainers in ``learned``.

``dqn`` and ``ddqn``: the batched many-agent trainer of :mod:`learned.dqn`. An entry's ``config``
table mixes two kinds of keys, told apart by name:

- reward-model keys, the fields of :class:`learned.rewards.RewardConfig` (``model`` — also
  spelled ``reward`` — ``reading``, ``rs``, ``rs_reading``, ``r_reach``, ``r_crash``, ``C``,
  ``l``, ``d_floor``, ``omega``, ``rho``, ``region``, ``parts``);
- agent keys, the fields of :class:`learned.dqn.DQNConfig` (``episodes``, ``head``, ``lr``,
  ``batch_size``, ``capacity``, ``target_update``, ``step_cap``, ``crash``, ``converge_window``,
  ``converge_threshold`` …; ``algo`` comes from the entry).

``gamma`` sets both the agent's discount and the potential-shaping γ (they must agree for the
shaping to be policy-invariant). ``rs_reading = "entry"`` (with ``rs`` hard or soft) trains on
the entry RS reading's state (cell and entry border, :mod:`learned.gridenv`). The greedy
evaluation rollout of each trained agent is scored by the harness like any planner; its
inference time is the batch's greedy rollout time divided among the agents.
"""
from __future__ import annotations

import time
from dataclasses import fields
from typing import Any, Callable

import numpy as np

from worldgen.errors import ParameterError
from worldgen.planning import Budget, Outcome, PlanResult, cells_to_trajectory, trajectory_length
from worldgen.world import World

from .harness import AgentRun, LearnedBackend


class DQNBackend:
    """The batched DQN / Double DQN trainer behind the harness's learned-backend protocol."""

    def __init__(self, algo: str) -> None:
        from learned.dqn import DQNConfig
        from learned.rewards import RewardConfig

        self.algo = algo
        self._dqn_cls = DQNConfig
        self._reward_cls = RewardConfig
        self._dqn_keys = {f.name for f in fields(DQNConfig)} - {"algo"}
        self._reward_keys = {f.name for f in fields(RewardConfig)}

    def split(self, config: dict[str, Any]) -> tuple[Any, Any]:
        """(DQNConfig, RewardConfig) of an entry's config table; unknown keys are an error."""
        cfg = dict(config)
        if "reward" in cfg:
            if "model" in cfg:
                raise ParameterError("give the reward model as `reward` or `model`, not both")
            cfg["model"] = cfg.pop("reward")
        unknown = set(cfg) - self._dqn_keys - self._reward_keys
        if unknown:
            raise ParameterError(f"{self.algo}: unknown config key(s) {', '.join(sorted(unknown))}; agent keys: "
                                 f"{', '.join(sorted(self._dqn_keys))}; reward keys: reward, "
                                 f"{', '.join(sorted(self._reward_keys))}")
        dqn = {k: v for k, v in cfg.items() if k in self._dqn_keys}
        rew = {k: v for k, v in cfg.items() if k in self._reward_keys}
        if "gamma" in cfg:
            dqn["gamma"] = rew["gamma"] = cfg["gamma"]
        if "hidden" in dqn and isinstance(dqn["hidden"], (int, str)):
            dqn["hidden"] = tuple(int(x) for x in str(dqn["hidden"]).split("x"))
        try:
            return self._dqn_cls(algo=self.algo, **dqn), self._reward_cls(**rew)
        except TypeError as exc:
            raise ParameterError(f"{self.algo}: {exc}") from None

    def check(self, config: dict[str, Any]) -> None:
        self.split(config)

    def resolved(self, config: dict[str, Any]) -> dict[str, Any]:
        """Every setting a run of this config uses, defaults included, plus the trainer revision.

        It goes into the run key, so a changed default or trainer never reuses stale stored runs.
        """
        from dataclasses import asdict

        from learned.dqn import TRAINER_REVISION

        dqn, rew = self.split(config)
        return {"trainer_revision": TRAINER_REVISION, "dqn": asdict(dqn), "reward": asdict(rew)}

    def train(self, world: World, config: dict[str, Any], seeds: tuple[int, ...], budget: Budget) -> list[AgentRun]:
        from learned.dqn import evaluate_greedy, train_agents
        from learned.gridenv import grid_dynamics

        dqn, rew = self.split(config)
        res = train_agents(world, dqn, list(seeds), reward_config=rew)
        m = len(seeds)
        dynamics = grid_dynamics(world, reward_config=rew)  # world analysis (entry RS reading), not timed
        t0 = time.perf_counter()
        evaluate_greedy(res.params, res.config.head, res.config.step_cap, dynamics)  # timed: the "hot start"
        infer_s = (time.perf_counter() - t0) / m
        out = []
        for k, s in enumerate(seeds):
            path = np.asarray(res.rollout.paths[k]).reshape(-1, 2)
            cells = [tuple(map(int, c)) for c in path]
            traj = cells_to_trajectory(world, cells)
            outcome = Outcome(res.rollout.outcomes[k])
            reason = {"trapped": "greedy policy revisits a state or hits the step cap",
                      "crashed": "greedy policy moves into an obstacle or off the map"}.get(outcome.value, "")
            pr = PlanResult(f"{self.algo}", outcome, traj, trajectory_length(traj), infer_s, cells,
                            {"reason": reason} if reason else {}, dict(config))
            conv = int(res.episodes_to_converge[k])
            out.append(AgentRun(
                seed=int(s), result=pr, train_episodes=int(res.config.episodes),
                env_steps=int(np.nansum(res.steps[k])), train_wall_s=float(res.wall_s) / m,
                episodes_to_converge=None if conv < 0 else conv,
                curve={"return": res.returns[k], "success": res.success[k], "steps": res.steps[k],
                       "epsilon": res.epsilon[k] if np.ndim(res.epsilon) == 2 else res.epsilon},
                stats={"agent_steps_per_s_batch": res.agent_steps_per_s}))
        return out


def register_all(register: Callable[[str, Callable[[], LearnedBackend]], None]) -> None:
    """Register every backend whose trainer is installed (called by the harness on first use)."""
    try:
        import learned.dqn  # noqa: F401
        import learned.rewards  # noqa: F401
    except ImportError:
        return
    register("dqn", lambda: DQNBackend("dqn"))
    register("ddqn", lambda: DQNBackend("ddqn"))
