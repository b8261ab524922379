"""Configuration of the batched FRSVG agents: the shared actor-critic settings and the stochastic
policy's σ bounds.

The paper gives FRSVG the same networks (Fig. 9) and hyper-parameters (Table 5) as DDPG, so both
presets start from DDPG's (:data:`learned.ddpg.PRESETS`, read as in docs/ddpg.md) and change what
FRSVG is named after (docs/frsvg.md):

* "fast", read as Fast-RDPG does (Wang et al. 2019: online updates inside the episode): an update
  every ``update_every`` = k steps on sequence windows started from the stored recurrent state
  (``bptt = window``) — the ``paper`` preset updates every step (k = 1) on windows of 20 after a
  burn-in of 10, the ``cpu`` preset keeps DDPG's cpu sizes (k = 4, windows of 8 after 4);
* Table 5's "σ 1.0 → 0.05", read for a policy whose σ(h) is learned: the cap of σ(h) falls
  linearly from ``sigma_start`` = 1.0 to ``sigma_min`` = 0.05 over the agent's episodes (the σ
  schedule DDPG uses as its noise), and σ(h) ≥ exp(``log_std_min``) = 0.05; σ(h) starts at about
  1.0 (``log_std_init = 0``, the log-σ outputs' offset). No entropy bonus (RSVG(0) has none). A
  fixed cap of 2.0 (measured, docs/frsvg.md) left σ(h) at 0.63 after 300 episodes on the open
  12 × 12 world, and training reached the goal in 1 of 6000 episodes.

Three options that are not RSVG(0)'s, all off by default (docs/frsvg.md, "Whose is what", says
whose each is and what it measured): ``mu_penalty`` (a penalty on the mean before the squash, as
the original SAC's), ``explore_noise = "after"`` (exploring with the noise after the squash; the
update's reparameterised sample is unchanged) and ``entropy_coef`` (an entropy bonus in the actor
loss with a fixed coefficient). The ``cpu`` preset is DDPG's (feed-forward, σ cap 0.1, uniform
warm-up, exploring starts, the μ penalty) with ``explore_noise = "after"`` and no entropy bonus:
on the open 12 × 12 world with the traditional reward it reached the goal with 19 of 20 agents, 10
of 20 with ``entropy_coef = 0.01`` (docs/frsvg.md). ``cpu-recurrent`` is the same exploration in
the recurrent mode; ``cpu-v1`` the first cpu preset (DDPG's ``cpu-v1`` with noise after the squash
and ``entropy_coef = 0.01``: 20 of 20 with the cumulative reward, 0 of 20 with the traditional one).
The ``paper`` preset stays RSVG(0) as read.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from worldgen.errors import ParameterError

from learned.ddpg.config import PRESETS as DDPG_PRESETS
from learned.ddpg.config import BPTT, ActorCriticConfig, named_preset
from learned.modes import check_choice

#: Where the exploring action's noise goes: ``inside`` the squash (a sample of the policy, RSVG(0)'s),
#: or ``after`` it (clip(tanh μ + σ ν), DDPG's way of exploring with the policy's own σ; ours).
ExploreNoise = Literal["inside", "after"]


@dataclass(frozen=True)
class FRSVGConfig(ActorCriticConfig):
    """Hyper-parameters of one FRSVG agent: the shared ones (:class:`learned.ddpg.config.ActorCriticConfig`)
    and its policy's σ head (pre-squash, per action component; capped by the σ schedule)."""

    bptt: BPTT = "window"                 # "fast": windows from the stored state (module docstring)
    log_std_init: float = 0.0             # offset of the log-σ outputs: σ ≈ 1 at initialisation
    log_std_min: float = math.log(0.05)   # σ ≥ 0.05 (Table 5's σ_min, as read here)
    target_noise: bool = True             # RSVG(0)'s y with π'(h', ν'); False: ν' = 0 (an ablation, docs/frsvg.md)
    explore_noise: ExploreNoise = "inside"   # the exploring action: "inside" tanh(μ + σν); "after" clip(tanh μ + σν) (ours)
    entropy_coef: float = 0.0             # α: actor loss + α · log π(a|h) with the tanh correction (SAC's; not RSVG(0)'s)

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("log_std_init", "log_std_min"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{name} must be a finite number, got {v!r}")
        v = self.entropy_coef
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise ParameterError(f"entropy_coef must be a finite number >= 0, got {v!r}")
        check_choice("explore_noise", self.explore_noise, ("inside", "after"))
        if not isinstance(self.target_noise, bool):
            raise ParameterError(f"target_noise must be true or false, got {self.target_noise!r}")
        if not self.sigma_min > 0 or math.exp(self.log_std_min) > self.sigma_min * (1 + 1e-12):
            raise ParameterError(f"the σ floor exp(log_std_min) = {math.exp(self.log_std_min):.4g} must not exceed "
                                 f"the cap's end sigma_min = {self.sigma_min} (> 0)")

    def log_std_cap(self, episodes_done: Any) -> np.ndarray:
        """ln of the cap on σ(h) after ``episodes_done`` finished episodes (the σ schedule)."""
        return np.log(self.sigma(episodes_done))


#: The named presets: config keys -> values over the defaults (module docstring, docs/frsvg.md).
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {**DDPG_PRESETS["paper"], "bptt": "window", "window": 20, "burn_in": 10, "update_every": 1},
    "cpu": {**DDPG_PRESETS["cpu"], "explore_noise": "after"},
    "cpu-recurrent": {**DDPG_PRESETS["cpu-recurrent"], "bptt": "window", "explore_noise": "after"},   # "fast": windows
    "cpu-v1": {**DDPG_PRESETS["cpu-v1"], "explore_noise": "after", "entropy_coef": 0.01},
}


def preset(name: str, **overrides: Any) -> FRSVGConfig:
    """The named FRSVG preset with ``overrides`` on top; an unknown name is a ParameterError."""
    return named_preset(FRSVGConfig, PRESETS, "FRSVG", name, **overrides)
