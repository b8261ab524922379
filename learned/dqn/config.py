"""Configuration of the DQN / Double DQN agents (paper Table 4, DESIGN.md "Planners and agents").

Reading of N: Table 4 says "N is the size of N × N environment", i.e. the side of the map in
cells. For a non-square H × W map we take N = max(H, W). So on the 20 × 20 fig13 world the
mini-batch is 2N = 40 and the replay capacity N × 100000 = 2 000 000 transitions per agent.

Where the paper is silent (documented choices, docs/dqn.md): Adam with learning rate 1e-3; hard
target-network copy every 250 gradient updates; learning starts once a mini-batch is stored; one
gradient update per environment step (``update_every = 1``); step cap 2 (H + W) per episode; 300
episodes; fixed start; no greedy evaluation during training; convergence = moving average of
training success over 20 episodes ≥ 0.8 from then on; the final weights kept. The shared episode
settings are :class:`learned.lockstep.EpisodeSchedule`'s; named sets of them in :mod:`learned.settings`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal, get_args

from worldgen.errors import ParameterError
from worldgen.world import World

from learned.lockstep import EpisodeSchedule
from learned.modes import INPUT_MODES, check_choice

Algo = Literal["dqn", "ddqn"]
#: ``action-in``: the paper's 4-in/1-out Q(x, y, dx, dy); ``action-out``: the usual 2-in/8-out head.
Head = Literal["action-in", "action-out"]


@dataclass(frozen=True)
class DQNConfig(EpisodeSchedule):
    """Hyper-parameters of one DQN/DDQN agent; ``None`` fields are derived from the world."""

    algo: Algo = "dqn"
    head: Head = "action-in"
    hidden: tuple[int, ...] = (128, 128)
    gamma: float = 0.95
    lr: float = 1e-3
    adam_betas: tuple[float, float] = (0.9, 0.999)
    adam_eps: float = 1e-8
    batch_size: int | None = None        # None: 2N
    capacity: int | None = None          # None: N × 100000
    eps_start: float = 0.9
    eps_step: float = 0.01               # decrease per finished episode
    eps_min: float = 0.1
    target_update: int = 250             # gradient updates between hard target copies
    loss: Literal["squared", "huber"] = "squared"   # TD loss: eq. (4)'s squared error or Huber (SB3's)
    max_grad_norm: float | None = None   # per-agent gradient norm clip; None: no clipping
    learning_starts: int | None = None   # stored transitions before learning; None: batch size
    update_every: int = 1                # environment steps between gradient updates
    episodes: int = 300
    step_cap: int | str | None = None    # None: 2 (H + W); "HW": H·W (learned.gridenv.resolve_step_cap)
    crash: Literal["end", "refuse"] = "end"
    start: Literal["fixed", "random"] = "fixed"
    eval_every: int = 0                  # episodes between greedy evaluations; 0: none
    converge_on: Literal["training", "greedy"] = "training"
    keep: Literal["final", "best"] = "final"
    converge_window: int = 20
    converge_threshold: float = 0.8
    inputs: str = "position"             # the position input: "position" [x, y] or "rowcol" (one-hot row, column)

    def __post_init__(self) -> None:
        check_choice("algo", self.algo, get_args(Algo))
        check_choice("inputs", self.inputs, INPUT_MODES)
        check_choice("Q head", self.head, get_args(Head))
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "adam_betas", tuple(float(b) for b in self.adam_betas))
        if not self.hidden or min(self.hidden) < 1:
            raise ParameterError(f"hidden layer sizes must be positive, got {self.hidden!r}")
        self.check_episode_settings()
        if not self.lr > 0:
            raise ParameterError(f"learning rate must be positive, got {self.lr!r}")
        for name in ("batch_size", "capacity", "learning_starts"):
            v = getattr(self, name)
            if v is not None and int(v) < 1:
                raise ParameterError(f"{name} must be a positive integer, got {v!r}")
        if isinstance(self.update_every, bool) or int(self.update_every) != self.update_every or self.update_every < 1:
            raise ParameterError(f"update_every must be a positive integer, got {self.update_every!r}")
        if int(self.target_update) < 1:
            raise ParameterError(f"target_update must be a positive integer, got {self.target_update!r}")
        check_choice("loss", self.loss, ("squared", "huber"))
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ParameterError(f"max_grad_norm must be positive or None, got {self.max_grad_norm!r}")

    def resolved(self, world: World) -> "DQNConfig":
        """A copy with every ``None`` replaced by its world-derived default."""
        from learned.gridenv import resolve_step_cap

        n = max(world.shape)
        batch = self.batch_size or 2 * n
        return replace(self, batch_size=batch, capacity=self.capacity or n * 100_000,
                       learning_starts=self.learning_starts or batch,
                       step_cap=resolve_step_cap(world, self.step_cap))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["adam_betas"] = list(self.adam_betas)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "DQNConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ParameterError(f"unknown DQN config keys: {', '.join(sorted(unknown))}")
        d = dict(d)
        if "hidden" in d:
            d["hidden"] = tuple(d["hidden"])
        if "adam_betas" in d:
            d["adam_betas"] = tuple(d["adam_betas"])
        return cls(**d)
