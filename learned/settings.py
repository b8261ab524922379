"""Named learned-agent settings (``paper``, ``competent``) and the settings added after runs were stored.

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
}


def without_added(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` without the added settings that hold their old value (for run keys)."""
    return {k: v for k, v in config.items() if not (k in ADDED_SETTINGS and v == ADDED_SETTINGS[k])}
