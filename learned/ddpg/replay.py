"""Per-agent sequence replay: each agent's transitions in episode order, as rows of (M, slots) arrays.

A slot holds an observation o_t and, when it is a transition (``valid``), the action taken from
it, the reward and the terminal flag; the slot after a transition holds o_{t+1}. When an episode
ends, one extra slot (``valid = 0``) holds its last observation, so every transition's next
observation is the next slot and a sequence is a run of consecutive slots of one episode (``ep``,
the agent's episode count, and ``t``, the step in it, tell them apart). Agents write one slot per
step and two on the step their episode ends, so each row has its own write position.

Storage starts small and doubles up to the capacity, then is a ring (the oldest slot is
overwritten; a sequence whose first slots were overwritten starts where its episode survives and
is masked where it is not). Window BPTT also stores, per slot, the recurrent states the actor and
the critic entered o_t with (R2D2's stored state).

Sampling (:meth:`SequenceReplay.sample`): a slot u uniformly among the stored ones, moved one
back when it holds an episode's last observation (so the episode's last transition is drawn twice
as often as the others, a mild emphasis on crash and goal ends). ``episode`` BPTT: the sequence
is u's whole episode from its first slot (episodes drawn proportionally to their length + 1);
``window``: the ``burn_in + window`` slots from u.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SequenceBatch:
    """B sequences per agent of T transitions: obs (M, B, T + 1, d) (the last is o_{T}, for the
    target), act (M, B, T, 2), rew/term/mask (M, B, T), loss mask ``train`` (M, B, T) (mask minus
    the burn-in), ``state`` (M, B, 4, H) stored states at the first slot (window mode) or None."""

    obs: np.ndarray
    act: np.ndarray
    rew: np.ndarray
    term: np.ndarray
    mask: np.ndarray
    train: np.ndarray
    state: np.ndarray | None


class SequenceReplay:
    """M sequence memories, row k = agent k (module docstring)."""

    FIELDS = ("obs", "act", "rew", "term", "valid", "ep", "t")

    def __init__(self, agents: int, capacity: int, obs_dim: int, state_width: int = 0, initial: int = 1024) -> None:
        self.agents = int(agents)
        self.capacity = int(capacity)
        self.state_width = int(state_width)
        alloc = min(self.capacity, int(initial))
        m = self.agents
        self.obs = np.zeros((m, alloc, obs_dim), np.float32)
        self.act = np.zeros((m, alloc, 2), np.float32)
        self.rew = np.zeros((m, alloc), np.float32)
        self.term = np.zeros((m, alloc), np.uint8)
        self.valid = np.zeros((m, alloc), np.uint8)
        self.ep = np.full((m, alloc), -1, np.int32)
        self.t = np.zeros((m, alloc), np.int32)
        self.state = np.zeros((m, alloc, 4, self.state_width), np.float32) if self.state_width else None
        self.pos = np.zeros(m, np.int64)     # next slot to write, per agent
        self.size = np.zeros(m, np.int64)    # slots stored, per agent
        self.episode = np.zeros(m, np.int32)  # current episode id, per agent
        self.step = np.zeros(m, np.int32)     # step of the current episode, per agent

    @property
    def allocated(self) -> int:
        return self.obs.shape[1]

    @property
    def nbytes(self) -> int:
        names = self.FIELDS + (("state",) if self.state is not None else ())
        return sum(getattr(self, n).nbytes for n in names)

    def _names(self) -> tuple[str, ...]:
        return self.FIELDS + (("state",) if self.state is not None else ())

    def _grow(self) -> None:
        new = min(self.capacity, 2 * self.allocated)
        for name in self._names():
            old = getattr(self, name)
            arr = np.full((old.shape[0], new) + old.shape[2:], -1 if name == "ep" else 0, old.dtype)
            arr[:, : old.shape[1]] = old
            setattr(self, name, arr)

    def _slots(self) -> np.ndarray:
        """Each agent's next slot, after growing the storage if two more writes might not fit."""
        if self.allocated < self.capacity and int(self.pos.max()) + 2 > self.allocated:
            self._grow()
        return self.pos % self.allocated

    def add(self, obs: np.ndarray, act: np.ndarray, rew: np.ndarray, term: np.ndarray, done: np.ndarray,
            next_obs: np.ndarray, state: np.ndarray | None = None) -> None:
        """Store one transition per agent (obs (M, d) the observation acted on, act (M, 2) in
        [-1, 1]², rew, term, done (M,)); where ``done``, also the episode's last observation
        ``next_obs`` (M, d). ``state`` (M, 4, H): the recurrent states the agents entered obs with."""
        rows = np.arange(self.agents)
        j = self._slots()
        ep_t = self.step
        self.obs[rows, j] = obs
        self.act[rows, j] = act
        self.rew[rows, j] = rew
        self.term[rows, j] = term
        self.valid[rows, j] = 1
        self.ep[rows, j] = self.episode
        self.t[rows, j] = ep_t
        if self.state is not None:
            self.state[rows, j] = state
        self._advance(np.ones(self.agents, dtype=bool))
        done = np.asarray(done, dtype=bool)
        if done.any():
            d = np.flatnonzero(done)
            j2 = self.pos[d] % self.allocated
            self.obs[d, j2] = next_obs[d]
            self.valid[d, j2] = 0
            self.term[d, j2] = 0
            self.ep[d, j2] = self.episode[d]
            self.t[d, j2] = ep_t[d] + 1
            if self.state is not None:
                self.state[d, j2] = 0.0
            self._advance(done)
            self.episode[d] += 1
        self.step = np.where(done, 0, ep_t + 1).astype(np.int32)

    def _advance(self, which: np.ndarray) -> None:
        self.pos[which] += 1
        self.size[which] = np.minimum(self.size[which] + 1, self.capacity)

    def select(self, keep: np.ndarray) -> None:
        """Keep only the rows (agents) where ``keep`` is True, in order."""
        for name in self._names():
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        self.pos, self.size, self.episode = self.pos[keep], self.size[keep], self.episode[keep]
        self.step = self.step[keep]
        self.agents = int(keep.sum())

    def sample(self, u: np.ndarray, mode: str, length: int, burn_in: int = 0) -> SequenceBatch:
        """Sequences from uniform draws ``u`` (M, B) in [0, 1) (module docstring). ``length``: the
        longest episode (episode mode, trimmed to the longest drawn) or the trained window."""
        a = self.allocated
        base = np.arange(self.agents, dtype=np.int64)[:, None] * a      # flat index of each row's slot 0
        slot = np.floor(u * self.size[:, None]).astype(np.int64)
        slot = np.where(_take(self.valid, base + slot) == 1, slot, (slot - 1) % a)
        ep = _take(self.ep, base + slot)
        if mode == "episode":
            start = (slot - _take(self.t, base + slot)) % a
            steps = int(length)
        else:
            start = slot
            steps = int(length) + int(burn_in)
        offset = np.arange(steps + 1)
        idx = (start[:, :, None] + offset) % a                                 # (M, B, steps + 1)
        newest = ((self.pos[:, None] - 1) % a - start) % a                     # slots after start written
        flat = base[:, :, None] + idx
        ti = flat[:, :, :-1]
        same = (_take(self.ep, flat) == ep[:, :, None]) & (offset <= newest[:, :, None])
        mask = same[:, :, :-1] & (_take(self.valid, ti) == 1)
        if mode == "episode":
            last = int(np.flatnonzero(mask.any(axis=(0, 1))).max()) + 1 if mask.any() else 1
            flat, mask = flat[:, :, : last + 1], mask[:, :, :last]
            ti = flat[:, :, :-1]
            train = mask
        else:
            fresh = (_take(self.t, base + start) == 0)[:, :, None]
            train = mask & (fresh | (np.arange(steps) >= burn_in))
        state = _take(self.state, base + start) if (self.state is not None and mode == "window") else None
        return SequenceBatch(_take(self.obs, flat), _take(self.act, ti), _take(self.rew, ti),
                             _take(self.term, ti).astype(np.float32), mask, train, state)


def _take(arr: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """``arr[k, j]`` at flat indices ``k · slots + j`` of a C-contiguous (M, slots, …) array, with
    the index's shape: the same elements as the (rows, slots) fancy index, several times faster."""
    return arr.reshape((-1,) + arr.shape[2:]).take(flat, axis=0)
