"""Per-agent random streams, vectorised over agents.

Each agent owns counter-based SplitMix64 streams: draw ``i`` of agent ``k`` in stream ``s`` is
``mix(key[k, s] + i · golden)``, so an agent's random numbers depend only on its own seed and on how
many it has drawn. Drawing for all M agents is one numpy expression (no per-agent Generator call
per step), and changing one agent's seed cannot change any other agent's numbers.
"""
from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_INV53 = 1.0 / float(1 << 53)

#: Stream ids: exploration (ε test and random action), replay sampling, weight initialisation,
#: tie-breaking among equal greedy values (the tabular learner), exploring starts (the env), the
#: policy noise of a stochastic actor's updates (FRSVG).
EXPLORE, SAMPLE, INIT, TIES, START, NOISE = 1, 2, 3, 4, 5, 6


def mix64(z: np.ndarray) -> np.ndarray:
    """The SplitMix64 finaliser on a uint64 array (wrapping arithmetic)."""
    z = np.asarray(z, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def stream_key(seed: int | np.ndarray, stream: int) -> np.ndarray:
    """The key of stream ``stream`` of the agent(s) with the given seed(s)."""
    s = np.asarray(seed, dtype=np.uint64)
    with np.errstate(over="ignore"):
        return mix64(mix64(s) + np.uint64(stream) * _GOLDEN)


def uniform_at(keys: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Draw number ``index`` of the streams with ``keys`` (both (K,)): float64 uniform in [0, 1).

    Random access into a counter-based stream: the exploring start of an agent's n-th episode is
    draw n of its ``START`` stream, whatever the other agents do."""
    idx = np.asarray(index).astype(np.uint64)
    with np.errstate(over="ignore"):
        z = mix64(np.asarray(keys, dtype=np.uint64) + idx * _GOLDEN)
    return (z >> np.uint64(11)).astype(np.float64) * _INV53


def init_seed(seed: int) -> int:
    """A torch-compatible (63-bit) seed for an agent's weight initialisation."""
    return int(stream_key(seed, INIT)) & ((1 << 63) - 1)


class AgentStreams:
    """One counter-based stream per agent for one purpose."""

    def __init__(self, seeds: np.ndarray, stream: int) -> None:
        self.keys = stream_key(np.asarray(seeds, dtype=np.uint64), stream)
        self.counter = np.zeros(len(self.keys), dtype=np.uint64)

    def select(self, keep: np.ndarray) -> None:
        """Keep only the agents where ``keep`` is True (their keys and counters, in order)."""
        self.keys = self.keys[keep]
        self.counter = self.counter[keep]

    def raw(self, k: int) -> np.ndarray:
        """(M, k) uint64 draws; advances every agent's counter by k."""
        idx = self.counter[:, None] + np.arange(k, dtype=np.uint64)[None, :]
        with np.errstate(over="ignore"):
            out = mix64(self.keys[:, None] + idx * _GOLDEN)
        self.counter += np.uint64(k)
        return out

    def uniform(self, k: int) -> np.ndarray:
        """(M, k) float64 uniform in [0, 1)."""
        return (self.raw(k) >> np.uint64(11)).astype(np.float64) * _INV53

    def integers(self, n: int | np.ndarray, k: int) -> np.ndarray:
        """(M, k) int64 uniform in [0, n) (n scalar or per agent (M,))."""
        n_arr = np.asarray(n, dtype=np.float64)
        if n_arr.ndim:
            n_arr = n_arr[:, None]
        return np.floor(self.uniform(k) * n_arr).astype(np.int64)
