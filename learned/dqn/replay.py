"""Per-agent replay memories stored as one lockstep (M, T) table that grows as it fills.

All M agents step together, so each writes exactly one transition per step and all memories hold
the same number of transitions; agent k's memory is row k. Storage starts small and doubles up to
the capacity (then it is a ring: the oldest transition is overwritten), so a capacity of
N × 100000 costs only what is actually stored. Compact dtypes: states as uint16 state ids (the
flat cells, or cell and entry border under the entry RS reading; int32 when there are more than
65536 state ids), actions and terminal flags uint8, rewards float32 — 10 bytes per transition
while the state ids fit in uint16.
"""
from __future__ import annotations

import numpy as np


class StackedReplay:
    """M replay memories of equal fill, row k = agent k."""

    def __init__(self, agents: int, capacity: int, num_states: int, initial: int = 1024) -> None:
        self.agents = int(agents)
        self.capacity = int(capacity)
        self.state_dtype = np.uint16 if num_states <= np.iinfo(np.uint16).max + 1 else np.int32
        self.size = 0   # transitions stored per agent
        self.pos = 0    # next column to write
        alloc = min(self.capacity, int(initial))
        self.s = np.zeros((self.agents, alloc), self.state_dtype)
        self.a = np.zeros((self.agents, alloc), np.uint8)
        self.r = np.zeros((self.agents, alloc), np.float32)
        self.s2 = np.zeros((self.agents, alloc), self.state_dtype)
        self.term = np.zeros((self.agents, alloc), np.uint8)

    @property
    def allocated(self) -> int:
        return self.s.shape[1]

    @property
    def nbytes(self) -> int:
        return sum(x.nbytes for x in (self.s, self.a, self.r, self.s2, self.term))

    def _grow(self) -> None:
        new = min(self.capacity, 2 * self.allocated)
        for name in ("s", "a", "r", "s2", "term"):
            old = getattr(self, name)
            arr = np.zeros((self.agents, new), old.dtype)
            arr[:, : old.shape[1]] = old
            setattr(self, name, arr)

    def add(self, s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray, term: np.ndarray) -> None:
        """Store one transition per agent (each argument has shape (M,))."""
        if self.pos == self.allocated and self.allocated < self.capacity:
            self._grow()
        j = self.pos
        self.s[:, j] = s
        self.a[:, j] = a
        self.r[:, j] = r
        self.s2[:, j] = s2
        self.term[:, j] = term
        self.pos = (j + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def select(self, keep: np.ndarray) -> None:
        """Keep only the rows (agents) where ``keep`` is True, in order (agents that left the batch)."""
        for name in ("s", "a", "r", "s2", "term"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        self.agents = int(self.s.shape[0])

    def gather(self, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """Transitions at per-agent indices idx (M, B): (s, a, r, s2, term) each (M, B)."""
        take = np.take_along_axis
        return (take(self.s, idx, 1), take(self.a, idx, 1), take(self.r, idx, 1),
                take(self.s2, idx, 1), take(self.term, idx, 1))
