"""Save a batched trainer mid-training and resume it exactly: one file per batch of agents.

A 50-agent batch trains for up to an hour and is stored all or nothing, so a run stopped mid-batch
(a session's end, a killed job) would lose all of it. A trainer given a :class:`Checkpoint` saves
itself, whole (networks, target networks, Adam moments, replays, random-stream counters, env states
and its loop's own state), every ``every_s`` seconds of training, at the end of a lockstep step;
a later run of the same batch loads it and continues from that step. The resumed run gives the
same bits as an uninterrupted one (tests/test_checkpoint.py: DQN, DDQN, DDPG and FRSVG) — only
the wall time differs, and it is the sum of the parts.

The file is a pickle of the trainer object (protocol 5: a 50-agent DDPG batch's 0.6 GB of replay
saves in about 4 s, against 12-23 s through :func:`torch.save`) written to a temporary name and
renamed, so a kill during a save leaves the previous checkpoint. It carries a ``key`` (the batch's
run keys, which hold the config and the trainer revision): a file whose key differs, or that no
longer loads (the code changed), is ignored and replaced. Checkpoints are local scratch: they load
only what this code pickled, never commit or share them.
"""
from __future__ import annotations

import os
import pickle
import time
from pathlib import Path
from typing import Any, Callable

#: Seconds of training between two saves (a run stopped at a random time loses half of it on average).
DEFAULT_EVERY_S = 600.0


class Checkpoint:
    """Where one batch's trainer is saved (``path``) and under which ``key``; saves every ``every_s`` s."""

    def __init__(self, path: str | os.PathLike[str], key: str, every_s: float = DEFAULT_EVERY_S) -> None:
        if not every_s >= 0:
            raise ValueError(f"every_s must be >= 0, got {every_s!r}")
        self.path = Path(path)
        self.key = str(key)
        self.every_s = float(every_s)
        self.saves = 0
        self._last = time.monotonic()

    def load(self) -> Any | None:
        """The trainer saved under this key, or None (no file, another key, or a file that does not load)."""
        if not self.path.exists():
            return None
        try:
            with open(self.path, "rb") as f:
                blob = pickle.load(f)
        except Exception:  # noqa: BLE001 - an unreadable or stale checkpoint is started afresh
            return None
        if not isinstance(blob, dict) or blob.get("key") != self.key:
            return None
        return blob["trainer"]

    def due(self) -> bool:
        """Whether ``every_s`` seconds have passed since the last save (or since this object was made)."""
        return time.monotonic() - self._last >= self.every_s

    def save(self, trainer: Any) -> None:
        """Write ``trainer`` atomically (temporary file, then rename)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "wb") as f:
            pickle.dump({"key": self.key, "trainer": trainer}, f, protocol=5)
        os.replace(tmp, self.path)
        self.saves += 1
        self._last = time.monotonic()

    def resume_or(self, cls: type, make: Callable[[], Any]) -> Any:
        """The ``cls`` trainer saved under this key, else a new one from ``make()``."""
        saved = self.load()
        return saved if type(saved) is cls else make()

    def clear(self) -> None:
        """Remove the file, a save's leftover temporary and the folder once empty (the batch finished)."""
        for p in (self.path, self.path.with_name(self.path.name + ".tmp")):
            p.unlink(missing_ok=True)
        try:
            self.path.parent.rmdir()
        except OSError:
            pass


class Resumable:
    """A trainer whose training loop can stop after any lockstep step and go on from a checkpoint.

    The loop keeps its own state (counters, curves, the agents' current env states) in a dict; a save
    puts that dict on the trainer while it is pickled, and a loaded trainer hands it back once."""

    _loop: dict[str, Any] | None = None

    def _save(self, checkpoint: Checkpoint, loop: dict[str, Any]) -> None:
        """Save this trainer with its loop state ``loop`` (the loop calls it when ``checkpoint.due()``)."""
        self._loop = loop
        try:
            checkpoint.save(self)
        finally:
            self._loop = None

    def _resumed(self) -> dict[str, Any] | None:
        """The loop state this trainer was saved with (once), or None for a trainer that has not started."""
        loop, self._loop = self._loop, None
        return loop
