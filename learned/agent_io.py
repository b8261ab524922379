"""Save and load trained grid agents (DQN, DDQN, SB3 DQN): weights, full config, format version.

One file (``torch.save`` of plain containers and tensors, read back with ``weights_only=True``)
holds all M agents of a run: the stacked weights, the resolved :class:`DQNConfig`, the reward
config, the agents' seeds, which implementation trained them and the world they were trained on
(name, shape, content hash). The network's input width follows from the reward config (3 for
the entry RS reading's ``[x, y, j]`` observation, else 2) and is checked on loading.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from worldgen.errors import FileFormatError

from .dqn.config import DQNConfig
from .dqn.nets import Params, layer_sizes
from .gridenv import observation_width

FORMAT = "trapbench-grid-agents"
#: 2: the position input is centred in (-1, 1) (version 1 weights expect (0, 1)).
FORMAT_VERSION = 2


@dataclass
class AgentBundle:
    """M trained agents of one run."""

    config: DQNConfig
    params: Params               # stacked (M, ...) tensors, [W0, b0, W1, b1, ...]
    seeds: list[int]
    world_name: str
    world_shape: tuple[int, int]
    world_hash: str
    reward_config: dict[str, Any] | None = None
    implementation: str = "trapbench"

    @property
    def agents(self) -> int:
        return int(self.params[0].shape[0])

    @classmethod
    def from_result(cls, result: Any) -> "AgentBundle":
        """From a :class:`learned.dqn.TrainResult` (trapbench or SB3)."""
        w = result.world
        return cls(result.config, [p.detach().clone() for p in result.params], list(result.seeds), w.name,
                   tuple(w.shape), w.content_hash(), result.reward_config,
                   result.extra.get("implementation", "trapbench"))


def save_agents(path: str | Path, agents: Any) -> Path:
    """Write an :class:`AgentBundle` (or a TrainResult) to ``path``; returns the path."""
    b = agents if isinstance(agents, AgentBundle) else AgentBundle.from_result(agents)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({
        "format": FORMAT, "version": FORMAT_VERSION, "implementation": b.implementation,
        "config": b.config.to_dict(), "reward_config": b.reward_config, "seeds": list(b.seeds),
        "world": {"name": b.world_name, "shape": list(b.world_shape), "hash": b.world_hash},
        "weights": [p.detach().contiguous() for p in b.params],
    }, path)
    return path


def load_agents(path: str | Path) -> AgentBundle:
    """Read a file written by :func:`save_agents`; bad or foreign files raise FileFormatError."""
    path = Path(path)
    if not path.is_file():
        raise FileFormatError(path, None, "no such agents file")
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a foreign or damaged file
        raise FileFormatError(path, None, f"not a trapbench agents file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise FileFormatError(path, None, f"not a trapbench agents file (format {d.get('format') if isinstance(d, dict) else None!r})")
    if d.get("version") != FORMAT_VERSION:
        raise FileFormatError(path, None, f"agents file format version {d.get('version')!r}; this trapbench reads {FORMAT_VERSION}")
    try:
        cfg = DQNConfig.from_dict(d["config"])
        weights = list(d["weights"])
        world = d["world"]
        seeds = [int(s) for s in d["seeds"]]
        shape = tuple(int(x) for x in world["shape"])
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(path, None, f"incomplete agents file: {exc}") from exc
    width = observation_width(d.get("reward_config"), shape, cfg.inputs)
    sizes = layer_sizes(cfg.head, cfg.hidden, width)
    expect = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        expect += [(a, b), (1, b)]
    got = [tuple(w.shape[1:]) for w in weights]
    if got != expect or len({w.shape[0] for w in weights}) != 1 or weights[0].shape[0] != len(seeds):
        raise FileFormatError(path, None, f"weights {got} do not match the {cfg.head} head with hidden {cfg.hidden} "
                                          f"on {width}-wide observations")
    return AgentBundle(cfg, weights, seeds, str(world["name"]), shape, str(world["hash"]),  # type: ignore[arg-type]
                       d.get("reward_config"), str(d.get("implementation", "trapbench")))
