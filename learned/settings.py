"""Named learned-agent settings (``paper``, ``competent``) and the settings added after runs were stored.

A named setting is a table of config keys used as defaults under an entry's own keys
(:func:`apply_settings`; ``settings = "competent"`` in an ``[[agent]]`` config, ``trapbench train
--settings competent``). ``paper`` is the paper's Table 4 as read in DESIGN.md: the config
classes' defaults (crash ends the episode, step cap 2 (H + W), 300 episodes, ε 0.9 down 0.01
per episode to 0.1, the 4-in/1-out head, one update per step, the final weights, convergence on
training success). ``competent`` is what measured best for the same algorithms (docs/dqn.md,
"The competent setting"): crashes refused and a step cap of H·W (a uniform random walker then
reaches the goal of fig13 / env1 with probability 1.4e-2 / 2.1e-2 per episode, against 1.1e-13 /
7.9e-10 when a crash ends it), 600 episodes with ε down 0.002 per episode, the 2-in/8-out head,
an update every 4 steps, greedy evaluation every 10 episodes with the best snapshot kept and
convergence measured on it; under the cumulative model the potential reading with the goal's
own potential (``goal_phi = map``); the one-hot row-and-column position input (``inputs = rowcol``).
``competent-v1`` is the same without the last (the position input ``[x, y]``): with it the
traditional control failed on the trap worlds (DDQN, 10 agents: fig13 0/10, env1 3/10; 100 agents
in training-efficiency-competent-v1: env1 11/50), so a trap rate could not be read; with
``rowcol`` the control reached 10/10 on both (docs/dqn.md, "The competent setting, measured").

``ADDED_SETTINGS`` maps every config field (of :class:`learned.rewards.RewardConfig`,
:class:`learned.dqn.DQNConfig` or :class:`learned.tabular.QLearningConfig`) added after results
were first stored to the value that reproduces the old behaviour. A run key leaves such a field
out while it holds that value (:func:`without_added`), so the stored runs' keys stay valid; any
other value enters the key, since it changes the result.
"""
from __future__ import annotations

from typing import Any

ADDED_SETTINGS: dict[str, Any] = {
    "goal_phi": "zero",
    "start": "fixed",
    "eval_every": 0,
    "converge_on": "training",
    "keep": "final",
    "update_every": 1,
    "rs_nodes": "paper",
    "inputs": "position",
    "mu_penalty": 0.0,
    "n_step": 1,
}


def without_added(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` without the added settings that hold their old value (for run keys)."""
    return {k: v for k, v in config.items() if not (k in ADDED_SETTINGS and v == ADDED_SETTINGS[k])}


#: The named settings: config keys -> values (see the module docstring).
NAMED_SETTINGS: dict[str, dict[str, Any]] = {
    "paper": {},
    "competent-v1": {
        "crash": "refuse", "step_cap": "HW", "episodes": 600, "eps_step": 0.002, "head": "action-out",
        "update_every": 4, "eval_every": 10, "keep": "best", "converge_on": "greedy",
        "reading": "potential", "goal_phi": "map",
    },
    "competent": {
        "crash": "refuse", "step_cap": "HW", "episodes": 600, "eps_step": 0.002, "head": "action-out",
        "update_every": 4, "eval_every": 10, "keep": "best", "converge_on": "greedy",
        "reading": "potential", "goal_phi": "map", "inputs": "rowcol",
    },
}
#: Named settings renamed after runs were stored under their old name -> that name. A run key
#: writes the setting by its stored name (the resolved settings, also in the key, tell the
#: settings apart), so ``competent-v1`` runs keep the keys they were stored with as ``competent``.
KEY_NAMES: dict[str, str] = {"competent-v1": "competent"}


def key_params(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` as a run key writes it (:data:`KEY_NAMES`)."""
    name = config.get("settings")
    if isinstance(name, str) and name in KEY_NAMES:
        return {**config, "settings": KEY_NAMES[name]}
    return config


#: Keys of a named setting that belong to the cumulative model's reading (left out for traditional).
READING_KEYS = ("reading", "goal_phi")


def apply_settings(name: str, config: dict[str, Any], agent_keys: set[str]) -> dict[str, Any]:
    """``config`` over the named setting ``name``: the setting's agent keys the agent has
    (``agent_keys``) and, under the cumulative model, its reading keys, unless ``config`` sets them.

    ``goal_phi`` is not applied when the resulting reading is ``literal`` (it has no potential)."""
    from worldgen.errors import ParameterError

    if name not in NAMED_SETTINGS:
        raise ParameterError(f"unknown settings {name!r}; known: {', '.join(NAMED_SETTINGS)}")
    model = config.get("model", config.get("reward", "cumulative"))
    out: dict[str, Any] = {}
    for k, v in NAMED_SETTINGS[name].items():
        if k in READING_KEYS:
            if model == "cumulative":
                out[k] = v
        elif k in agent_keys:
            out[k] = v
    out.update(config)
    if out.get("reading", "literal") == "literal" and "goal_phi" not in config:
        out.pop("goal_phi", None)
    return out
