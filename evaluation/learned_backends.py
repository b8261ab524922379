"""Learned backends the harness knows: adapters from ``[[agent]]`` entries to the trainers in ``learned``.

``dqn`` and ``ddqn``: the batched many-agent trainer of :mod:`learned.dqn`; ``qlearning``: the
batched tabular Q-learner of :mod:`learned.tabular` (same MDP and exploration, no network: the
control for the DQN results); ``ddpg``: the batched (recurrent) DDPG of :mod:`learned.ddpg` on the
continuous POMDP world (:class:`DDPGBackend`); ``frsvg``: the batched FRSVG of :mod:`learned.frsvg`
on the same world (:class:`FRSVGBackend`). An entry's ``config`` table mixes two kinds of keys, told apart by name:

- reward-model keys, the fields of :class:`learned.rewards.RewardConfig` (``model`` — also
  spelled ``reward`` — ``reading``, ``rs``, ``rs_reading``, ``r_reach``, ``r_crash``, ``C``,
  ``l``, ``d_floor``, ``omega``, ``rho``, ``region``, ``parts``);
- agent keys, the fields of :class:`learned.dqn.DQNConfig` (``episodes``, ``head``, ``lr``,
  ``batch_size``, ``capacity``, ``target_update``, ``step_cap``, ``crash``, ``converge_window``,
  ``converge_threshold`` …) or of :class:`learned.tabular.QLearningConfig` (``alpha``,
  ``q_init``, the ε schedule, ``episodes``, ``step_cap``, ``crash`` …); ``algo`` comes from the entry.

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

from .learned_types import AgentRun, CheckpointSpec, LearnedBackend


def _checkpoint(spec: CheckpointSpec | None) -> Any:
    """The trainer-side :class:`learned.checkpoint.Checkpoint` of the harness's spec (None: none)."""
    if spec is None:
        return None
    from learned.checkpoint import Checkpoint

    return Checkpoint(spec.path, spec.key, spec.every_s)


class GridAgentBackend:
    """What the grid-agent backends share: splitting an entry's config table into agent and reward
    keys, the resolved settings for the run key, and turning the greedy rollouts into AgentRuns.

    Subclasses set ``revision_key``/``config_key`` (the run key's names for them) and implement
    :meth:`_config_class`, :meth:`revision`, :meth:`_fit` and :meth:`_evaluate`."""

    revision_key = ""
    config_key = ""

    def __init__(self, algo: str) -> None:
        from learned.rewards import RewardConfig

        self.algo = algo
        self._agent_cls = self._config_class()
        self._reward_cls = RewardConfig
        self._agent_keys = {f.name for f in fields(self._agent_cls)} - {"algo"}
        self._reward_keys = {f.name for f in fields(RewardConfig)}

    def _config_class(self) -> type:
        raise NotImplementedError

    def revision(self) -> int:
        raise NotImplementedError

    def _agent_kwargs(self, kw: dict[str, Any]) -> dict[str, Any]:
        """Agent keys as written in TOML -> the config class's arguments (default: unchanged)."""
        return kw

    #: Config keys the backend itself reads (neither agent nor reward keys), handed to :meth:`_make_agent`.
    backend_keys: frozenset[str] = frozenset()

    def _make_agent(self, kw: dict[str, Any], own: dict[str, Any]) -> Any:
        """The agent config of the (converted) agent keys and the backend's own keys ``own``."""
        return self._agent_cls(algo=self.algo, **kw)

    def _fit(self, world: World, agent: Any, rew: Any, seeds: list[int], checkpoint: Any = None) -> Any:
        """Train the batch: a :class:`learned.dqn.TrainResult` (``checkpoint``: a
        :class:`learned.checkpoint.Checkpoint` to resume from and save to, or None)."""
        raise NotImplementedError

    def _evaluate(self, res: Any, dynamics: Any) -> Any:
        """The trained agents' greedy rollouts again (timed as inference)."""
        raise NotImplementedError

    def split(self, config: dict[str, Any]) -> tuple[Any, Any]:
        """(agent config, RewardConfig) of an entry's config table; unknown keys are an error.

        ``settings = NAME`` puts the table over a named setting (:mod:`learned.settings`)."""
        from learned.settings import apply_settings

        cfg = dict(config)
        if "settings" in cfg:
            cfg = apply_settings(str(cfg.pop("settings")), cfg, self._agent_keys)
        if "reward" in cfg:
            if "model" in cfg:
                raise ParameterError("give the reward model as `reward` or `model`, not both")
            cfg["model"] = cfg.pop("reward")
        own = {k: cfg.pop(k) for k in self.backend_keys if k in cfg}
        unknown = set(cfg) - self._agent_keys - self._reward_keys
        if unknown:
            raise ParameterError(f"{self.algo}: unknown config key(s) {', '.join(sorted(unknown))}; agent keys: "
                                 f"{', '.join(sorted(self._agent_keys))}; reward keys: reward, "
                                 f"{', '.join(sorted(self._reward_keys))}")
        agent = {k: v for k, v in cfg.items() if k in self._agent_keys}
        rew = {k: v for k, v in cfg.items() if k in self._reward_keys}
        if "gamma" in cfg:
            agent["gamma"] = rew["gamma"] = cfg["gamma"]
        try:
            return self._make_agent(self._agent_kwargs(agent), own), self._reward_cls(**rew)
        except TypeError as exc:
            raise ParameterError(f"{self.algo}: {exc}") from None

    def check(self, config: dict[str, Any]) -> None:
        self.split(config)

    def resolved(self, config: dict[str, Any]) -> dict[str, Any]:
        """Every setting a run of this config uses, defaults included, plus the trainer revision.

        It goes into the run key, so a changed default or trainer never reuses stale stored runs;
        settings added later are left out while at their old value (:data:`learned.settings.ADDED_SETTINGS`),
        so the keys of runs stored before they existed stay valid.
        """
        from dataclasses import asdict

        from learned.settings import without_added

        agent, rew = self.split(config)
        return {self.revision_key: self.revision(), self.config_key: without_added(asdict(agent)),
                "reward": without_added(asdict(rew))}

    def train(self, world: World, config: dict[str, Any], seeds: tuple[int, ...], budget: Budget,
              checkpoint: CheckpointSpec | None = None) -> list[AgentRun]:
        from learned.gridenv import grid_dynamics

        agent, rew = self.split(config)
        res = self._fit(world, agent, rew, list(seeds), _checkpoint(checkpoint))
        m = len(seeds)
        dynamics = grid_dynamics(world, reward_config=rew)  # world analysis (entry RS reading), not timed
        t0 = time.perf_counter()
        self._evaluate(res, dynamics)  # timed: the "hot start"
        infer_s = (time.perf_counter() - t0) / m
        out = []
        for k, s in enumerate(seeds):
            path = np.asarray(res.rollout.paths[k]).reshape(-1, 2)
            cells = [tuple(map(int, c)) for c in path]
            traj = cells_to_trajectory(world, cells)
            outcome = Outcome(res.rollout.outcomes[k])
            reason = {"trapped": "greedy policy revisits a state or hits the step cap",
                      "crashed": "greedy policy moves into an obstacle or off the map"}.get(outcome.value, "")
            params = {**config, "converge_on": agent.converge_on, "keep": agent.keep}
            pr = PlanResult(f"{self.algo}", outcome, traj, trajectory_length(traj), infer_s, cells,
                            {"reason": reason} if reason else {}, params)
            conv = int(res.episodes_to_converge[k])
            curve = {"return": res.returns[k], "success": res.success[k], "steps": res.steps[k],
                     "epsilon": res.epsilon[k] if np.ndim(res.epsilon) == 2 else res.epsilon}
            if res.greedy is not None:
                curve["greedy"] = res.greedy[k]
            out.append(AgentRun(
                seed=int(s), result=pr, train_episodes=int(res.config.episodes),
                env_steps=int(np.nansum(res.steps[k])), train_wall_s=float(res.wall_s) / m,
                episodes_to_converge=None if conv < 0 else conv, curve=curve,
                stats={"agent_steps_per_s_batch": res.agent_steps_per_s}))
        return out


class DQNBackend(GridAgentBackend):
    """The batched DQN / Double DQN trainer behind the harness's learned-backend protocol."""

    revision_key = "trainer_revision"
    config_key = "dqn"

    def _config_class(self) -> type:
        from learned.dqn import DQNConfig

        return DQNConfig

    def revision(self) -> int:
        from learned.dqn import TRAINER_REVISION

        return TRAINER_REVISION

    def _agent_kwargs(self, kw: dict[str, Any]) -> dict[str, Any]:
        if "hidden" in kw and isinstance(kw["hidden"], (int, str)):
            kw["hidden"] = tuple(int(x) for x in str(kw["hidden"]).split("x"))
        return kw

    def _fit(self, world: World, agent: Any, rew: Any, seeds: list[int], checkpoint: Any = None) -> Any:
        from learned.dqn import train_agents

        return train_agents(world, agent, seeds, reward_config=rew, checkpoint=checkpoint)

    def _evaluate(self, res: Any, dynamics: Any) -> Any:
        from learned.dqn import evaluate_greedy

        return evaluate_greedy(res.params, res.config.head, res.config.step_cap, dynamics, res.config.inputs)


class QLearningBackend(GridAgentBackend):
    """Batched tabular Q-learning (:mod:`learned.tabular`): the DQN runs' control without a network."""

    revision_key = "tabular_revision"
    config_key = "qlearning"

    def _config_class(self) -> type:
        from learned.tabular import QLearningConfig

        return QLearningConfig

    def revision(self) -> int:
        from learned.tabular import TABULAR_REVISION

        return TABULAR_REVISION

    def _fit(self, world: World, agent: Any, rew: Any, seeds: list[int], checkpoint: Any = None) -> Any:
        from learned.tabular import train_qlearning

        # a table trains in minutes: no checkpoint
        return train_qlearning(world, agent, seeds, reward_config=rew)

    def _evaluate(self, res: Any, dynamics: Any) -> Any:
        from learned.tabular import evaluate_q_greedy

        return evaluate_q_greedy(res.params[0].numpy(), res.config.step_cap, dynamics)


class DDPGBackend(GridAgentBackend):
    """The batched (recurrent) DDPG trainer of :mod:`learned.ddpg` on the continuous POMDP world.

    Same protocol as the grid backends: the config table mixes reward keys and the fields of
    :class:`learned.ddpg.DDPGConfig`, over the named ``preset`` (``paper`` or ``cpu``; default
    ``cpu``). Each trained agent's deterministic rollout goes through
    :class:`learned.uav_planner.ContinuousAgentPlanner` (its positions the trajectory, validated
    exactly) and is re-checked by the harness like every planner's; the curves' ``epsilon`` is the
    exploration σ of each episode. :class:`FRSVGBackend` is the same for :mod:`learned.frsvg`."""

    revision_key = "ddpg_revision"
    config_key = "ddpg"
    #: The package of the algorithm: its config class, ``preset``, ``TRAINER_REVISION``.
    package = "learned.ddpg"
    config_name = "DDPGConfig"

    def _package(self) -> Any:
        import importlib

        return importlib.import_module(self.package)

    def _config_class(self) -> type:
        return getattr(self._package(), self.config_name)

    def revision(self) -> int:
        return int(self._package().TRAINER_REVISION)

    backend_keys = frozenset({"preset"})

    @staticmethod
    def _preset_name(config: dict[str, Any]) -> str:
        """The named preset an entry's config table trains over (default ``cpu``)."""
        return str(config.get("preset", "cpu"))

    def _agent_kwargs(self, kw: dict[str, Any]) -> dict[str, Any]:
        for name in ("actor_hidden", "critic_pre", "critic_hidden"):
            if name in kw and isinstance(kw[name], (int, str)):
                kw[name] = tuple(int(x) for x in str(kw[name]).split("x") if x)
        return kw

    def _make_agent(self, kw: dict[str, Any], own: dict[str, Any]) -> Any:
        return self._package().preset(self._preset_name(own), **kw)

    def resolved(self, config: dict[str, Any]) -> dict[str, Any]:
        out = super().resolved(config)
        out["preset"] = self._preset_name(config)
        return out

    def _fit(self, world: World, agent: Any, rew: Any, seeds: list[int], checkpoint: Any = None) -> Any:
        from learned.ddpg import train_ddpg

        return train_ddpg(world, agent, seeds, rew, checkpoint=checkpoint)

    def train(self, world: World, config: dict[str, Any], seeds: tuple[int, ...], budget: Budget,
              checkpoint: CheckpointSpec | None = None) -> list[AgentRun]:
        from learned.ddpg import agent_policy, uav_config
        from learned.uav_planner import ContinuousAgentPlanner

        agent, rew = self.split(config)
        res = self._fit(world, agent, rew, list(seeds), _checkpoint(checkpoint))
        ucfg = uav_config(res.config, rew)
        v_max = ucfg.v_max * world.cell_size / ucfg.dt
        m = len(seeds)
        out = []
        for k, s in enumerate(seeds):
            planner = ContinuousAgentPlanner(agent_policy(res.params, res.extra["shape"], k, v_max), self.algo, ucfg)
            pr = planner.plan(world, budget)
            pr.params = {**config, **pr.params, "preset": self._preset_name(config)}
            conv = int(res.episodes_to_converge[k])
            curve = {"return": res.returns[k], "success": res.success[k], "steps": res.steps[k], "epsilon": res.epsilon[k]}
            out.append(AgentRun(
                seed=int(s), result=pr, train_episodes=int(res.config.episodes),
                env_steps=int(np.nansum(res.steps[k])), train_wall_s=float(res.wall_s) / m,
                episodes_to_converge=None if conv < 0 else conv, curve=curve,
                stats={"agent_steps_per_s_batch": res.agent_steps_per_s,
                       "batched_rollout_outcome": res.rollout.outcomes[k].value}))
        return out


class FRSVGBackend(DDPGBackend):
    """The batched FRSVG trainer of :mod:`learned.frsvg` (RSVG(0), docs/frsvg.md): DDPGBackend's
    protocol with the fields of :class:`learned.frsvg.FRSVGConfig`; the rollout is the policy's mean
    action tanh(μ(h)); the curves' ``epsilon`` is the policy's σ at each episode's first observation."""

    revision_key = "frsvg_revision"
    config_key = "frsvg"
    package = "learned.frsvg"
    config_name = "FRSVGConfig"

    def _fit(self, world: World, agent: Any, rew: Any, seeds: list[int], checkpoint: Any = None) -> Any:
        from learned.frsvg import train_frsvg

        return train_frsvg(world, agent, seeds, rew, checkpoint=checkpoint)


def register_all(register: Callable[[str, Callable[[], LearnedBackend]], None]) -> None:
    """Register every backend whose trainer is installed (called by the harness on first use)."""
    try:
        import learned.dqn  # noqa: F401
        import learned.rewards  # noqa: F401
    except ImportError:
        return
    register("dqn", lambda: DQNBackend("dqn"))
    register("ddqn", lambda: DQNBackend("ddqn"))
    register("qlearning", lambda: QLearningBackend("qlearning"))
    register("ddpg", lambda: DDPGBackend("ddpg"))
    register("frsvg", lambda: FRSVGBackend("frsvg"))
