"""Configuration of the batched (recurrent) DDPG agents (paper Algorithm 3, Table 5, Fig. 9).

Table 5 as read here (docs/ddpg.md, "Reading Table 5"): mini-batch 2N sequences, γ = 0.95,
replay capacity N × 100000 transitions (N = max(H, W), as for DQN), σ from 1.0 down to 0.05,
M = 10000 episodes, K = 10, τ = 0.001. Table 5 defines τ as the "learning rate of actor and
critic networks" while Algorithm 3 uses τ as the soft-update rate of the target networks; the
``paper`` preset uses 0.001 for both (Adam's learning rate of actor and critic, and the soft
update θ' ← τθ + (1 − τ)θ'). K, the "steps delay of target networks update", is read as: the
soft update runs once every K gradient updates (``target_every``).

Presets (:data:`PRESETS`): ``paper`` (the sizes above, actor 40 → 256 → 256 → LSTM 256 → 2,
whole-episode BPTT), ``cpu`` (feed-forward, chosen by measurement: the setting under which the
traditional control learns the open world), ``cpu-recurrent`` (the same exploration, recurrent) and
``cpu-v1`` (the first cpu preset); docs/ddpg.md gives them side by side with what each measured.
``lstm = 0`` is the feed-forward mode (the MLP on the current observation), any ``lstm > 0`` the
recurrent mode.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal, Self

import numpy as np

from worldgen.errors import ParameterError
from worldgen.world import World

from ..modes import CrashMode, InputMode, MapMode, StartMode, check_choice, check_uav_modes

#: ``episode``: BPTT over whole episodes from a zero state (RDPG); ``window``: fixed windows
#: started from the stored recurrent state after a burn-in prefix (R2D2).
BPTT = Literal["episode", "window"]


def _positive_int(name: str, v: Any, allow_zero: bool = False) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < (0 if allow_zero else 1):
        raise ParameterError(f"{name} must be a {'non-negative' if allow_zero else 'positive'} integer, got {v!r}")


@dataclass(frozen=True)
class ActorCriticConfig:
    """What every batched (recurrent) actor-critic agent of the shared trainer has (networks,
    BPTT, replay, update schedule, Table 5's σ schedule, world settings); ``None`` fields are derived
    from the world. :class:`DDPGConfig` reads the σ schedule as its exploration noise,
    :class:`learned.frsvg.FRSVGConfig` as the cap on its policy's σ and adds the σ head's settings."""

    actor_hidden: tuple[int, ...] = (256, 256)   # FC layers before the LSTM (ReLU)
    lstm: int = 256                              # LSTM width; 0: feed-forward
    critic_pre: tuple[int, ...] = (256,)         # recurrent critic: FC layers on o_t before its LSTM
    critic_hidden: tuple[int, ...] = (256,)      # critic: FC layers on [z_t, a_t] before the Q output
    bptt: BPTT = "episode"
    window: int = 20                             # window mode: trained steps per sequence
    burn_in: int = 10                            # window mode: steps run from the stored state first
    gamma: float = 0.95
    lr_actor: float = 1e-3
    lr_critic: float = 1e-3
    tau: float = 0.001
    target_every: int = 10                       # K: gradient updates between soft target updates
    batch_size: int | None = None                # sequences per update; None: 2N
    capacity: int | None = None                  # transitions per agent; None: N × 100000
    learning_starts: int | None = None           # lockstep steps before learning; None: batch size
    update_every: int = 1                        # environment steps between gradient updates
    sigma_start: float = 1.0                     # Table 5's σ schedule: DDPG's noise σ, FRSVG's cap on its policy's σ
    sigma_min: float = 0.05
    sigma_episodes: int | None = None            # episodes of the linear σ decay; None: all episodes
    warmup: Literal["policy", "uniform"] = "policy"   # actions before learning starts: the exploring policy or uniform (SB3's)
    n_step: int = 1                              # critic targets: n-step returns inside the sequence (R2D2's; recurrent only)
    mu_penalty: float = 0.0                      # λ: actor loss + λ · ½ mean μ² of the pre-squash mean (SAC's 1e-3; not the paper's)
    episodes: int = 10000
    step_cap: int | None = None                  # None: 2 (H + W)
    crash: CrashMode = "end"
    map: MapMode = "known"
    start: StartMode = "fixed"                   # training episodes: the world's start or exploring starts
    inputs: InputMode = "position"               # rowcol: + one-hot column and row (learned.modes.InputMode)
    group_size: int = 10                         # agents per stacked group (cache working set)
    converge_window: int = 20
    converge_threshold: float = 0.8

    def __post_init__(self) -> None:
        for name in ("actor_hidden", "critic_pre", "critic_hidden"):
            v = tuple(getattr(self, name))
            if any(isinstance(h, bool) or int(h) != h or h < 1 for h in v):
                raise ParameterError(f"{name} sizes must be positive integers, got {v!r}")
            object.__setattr__(self, name, tuple(int(h) for h in v))
        if not self.actor_hidden or not self.critic_hidden:
            raise ParameterError("actor_hidden and critic_hidden need at least one layer")
        _positive_int("lstm", self.lstm, allow_zero=True)
        if self.lstm and not self.critic_pre:
            raise ParameterError("the recurrent critic needs at least one critic_pre layer before its LSTM")
        check_choice("bptt", self.bptt, ("episode", "window"))
        _positive_int("window", self.window)
        _positive_int("burn_in", self.burn_in, allow_zero=True)
        if not 0.0 <= self.gamma <= 1.0:
            raise ParameterError(f"gamma must be in [0, 1], got {self.gamma!r}")
        for name in ("lr_actor", "lr_critic"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0.0 < self.tau <= 1.0:
            raise ParameterError(f"tau must be in (0, 1], got {self.tau!r}")
        for name in ("target_every", "update_every", "episodes", "group_size", "converge_window", "n_step"):
            _positive_int(name, getattr(self, name))
        if self.n_step > 1 and not self.lstm:
            raise ParameterError(f"n_step = {self.n_step} needs the recurrent mode (lstm > 0): the feed-forward "
                                 "mode trains on single transitions")
        for name in ("batch_size", "capacity", "learning_starts", "step_cap", "sigma_episodes"):
            if getattr(self, name) is not None:
                _positive_int(name, getattr(self, name))
        if not 0.0 <= self.sigma_min <= self.sigma_start:
            raise ParameterError(f"need 0 <= sigma_min <= sigma_start, got {self.sigma_start}, {self.sigma_min}")
        if isinstance(self.mu_penalty, bool) or not isinstance(self.mu_penalty, (int, float)) or not (
                math.isfinite(self.mu_penalty) and self.mu_penalty >= 0):
            raise ParameterError(f"mu_penalty must be a finite number >= 0, got {self.mu_penalty!r}")
        check_choice("warmup", self.warmup, ("policy", "uniform"))
        check_uav_modes(self.crash, self.map, self.start, self.inputs)
        if not 0.0 < self.converge_threshold <= 1.0:
            raise ParameterError(f"converge_threshold must be in (0, 1], got {self.converge_threshold!r}")

    #: What the shared run summary reads: convergence on training success, the final weights kept.
    converge_on = "training"
    keep = "final"

    @property
    def recurrent(self) -> bool:
        return self.lstm > 0

    def resolved(self, world: World) -> Self:
        """A copy with every ``None`` replaced by its world-derived default."""
        h, w = world.shape
        n = max(h, w)
        batch = self.batch_size or 2 * n
        return replace(self, batch_size=batch, capacity=self.capacity or n * 100_000,
                       learning_starts=self.learning_starts or batch, step_cap=self.step_cap or 2 * (h + w),
                       sigma_episodes=self.sigma_episodes or self.episodes)

    def sigma(self, episodes_done: Any) -> Any:
        """σ after ``episodes_done`` finished episodes: linear from ``sigma_start`` to ``sigma_min``
        over ``sigma_episodes`` episodes (resolved config), then ``sigma_min``."""
        n = self.sigma_episodes or self.episodes
        frac = np.minimum(np.asarray(episodes_done, dtype=np.float64) / max(1, n - 1), 1.0)
        return self.sigma_start + (self.sigma_min - self.sigma_start) * frac

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for name in ("actor_hidden", "critic_pre", "critic_hidden"):
            d[name] = list(d[name])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Self:
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ParameterError(f"unknown {cls.__name__} keys: {', '.join(sorted(unknown))}")
        return cls(**d)


@dataclass(frozen=True)
class DDPGConfig(ActorCriticConfig):
    """Hyper-parameters of one DDPG agent: the shared ones, the σ schedule read as its Gaussian
    exploration noise (Table 5's σ 1.0 → 0.05)."""


#: The recurrent sizes of the first ``cpu`` preset (now ``cpu-v1``), kept by ``cpu-recurrent``.
_RECURRENT_CPU: dict[str, Any] = {
    "actor_hidden": (64, 64), "lstm": 64, "critic_pre": (64,), "critic_hidden": (64,),
    "bptt": "window", "window": 8, "burn_in": 4, "capacity": 100_000, "group_size": 50,
}
#: Exploration and update settings of SB3's TD3 / DDPG examples that made the traditional control
#: learn (docs/ddpg.md, "Presets"): σ 0.1 constant, 1000 uniform warm-up steps, Adam 1e-3 for both
#: networks, τ 0.005 every update; with exploring starts and the μ penalty against the saturated hover.
_EXPLORING: dict[str, Any] = {
    "sigma_start": 0.1, "sigma_min": 0.1, "warmup": "uniform", "learning_starts": 1000,
    "lr_actor": 1e-3, "lr_critic": 1e-3, "tau": 0.005, "target_every": 1,
    "start": "random", "mu_penalty": 1e-3, "episodes": 400,
}
#: The named presets: config keys -> values over the defaults (docs/ddpg.md, "Presets").
#: ``cpu`` is what experiments run: feed-forward 2 × 64, 100 transitions every step. ``cpu-recurrent``
#: the same exploration in the recurrent mode (LSTM 64, 16 whole episodes every 4 steps: RDPG's BPTT,
#: which learned the open world better than windows of 8 after 4 at 3.5× the cost per step; docs/ddpg.md). ``cpu-v1`` is the first cpu preset (Table 5's σ 1.0 → 0.05 from the fixed start, 300
#: episodes), kept so docs/ddpg.md's measurements of it can be repeated.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "cpu": {**_EXPLORING, "actor_hidden": (64, 64), "lstm": 0, "critic_pre": (64,), "critic_hidden": (64, 64),
            "batch_size": 100, "capacity": 100_000, "update_every": 1, "group_size": 50},
    "cpu-recurrent": {**_RECURRENT_CPU, **_EXPLORING, "bptt": "episode", "batch_size": 16, "update_every": 4},
    "cpu-v1": {**_RECURRENT_CPU, "batch_size": 8, "update_every": 4, "lr_actor": 1e-4, "lr_critic": 1e-3,
               "tau": 0.005, "target_every": 1, "episodes": 300, "learning_starts": 500},
}


def named_preset(cls: type[ActorCriticConfig], presets: dict[str, dict[str, Any]], algo: str, name: str,
                 **overrides: Any) -> Any:
    """``cls`` of the preset ``name`` of ``presets`` with ``overrides`` on top; an unknown name is a ParameterError."""
    if name not in presets:
        raise ParameterError(f"unknown {algo} preset {name!r}; known: {', '.join(presets)}")
    return cls(**{**presets[name], **overrides})


def preset(name: str, **overrides: Any) -> DDPGConfig:
    """The named DDPG preset with ``overrides`` on top; an unknown name is a ParameterError."""
    return named_preset(DDPGConfig, PRESETS, "DDPG", name, **overrides)
