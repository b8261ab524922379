"""Learning-curve metrics shared by the DQN trainers and the SB3 reference."""
from __future__ import annotations

import numpy as np


def episodes_to_converge(success: np.ndarray, window: int, threshold: float) -> np.ndarray:
    """Episodes to converge for each row of ``success`` (agents × episodes, 0/1).

    DESIGN.md: the first episode after which the moving average of episode success (over the
    last ``window`` episodes, so the first value is at episode ``window``) reaches ``threshold``
    and stays there to the end of training. Returned 1-based (episode count); -1 = never.
    """
    s = np.atleast_2d(np.asarray(success, dtype=np.float64))
    m, e = s.shape
    out = np.full(m, -1, dtype=np.int64)
    if e < window:
        return out
    c = np.cumsum(np.pad(s, ((0, 0), (1, 0))), axis=1)
    ma = (c[:, window:] - c[:, :-window]) / window        # ma[:, j] covers episodes j .. j+window-1
    ok = ma >= threshold - 1e-12
    # suffix "all ok": first index from which every later entry is ok
    tail_ok = np.flip(np.cumprod(np.flip(ok, 1), 1), 1).astype(bool)
    has = tail_ok.any(axis=1)
    first = np.argmax(tail_ok, axis=1)
    out[has] = first[has] + window
    return out


def greedy_episodes_to_converge(greedy: np.ndarray) -> np.ndarray:
    """Episodes to converge on the greedy-evaluation curve (agents × episodes: 1.0 reached, 0.0 not,
    NaN where not evaluated): the first evaluated episode from which every later evaluation,
    the last included, reached the goal. 1-based; -1 = never (or never evaluated)."""
    g = np.atleast_2d(np.asarray(greedy, dtype=np.float64))
    out = np.full(g.shape[0], -1, dtype=np.int64)
    for k, row in enumerate(g):
        idx = np.flatnonzero(~np.isnan(row))
        if idx.size == 0 or row[idx[-1]] < 1.0:
            continue
        fails = idx[row[idx] < 1.0]
        first = idx[0] if fails.size == 0 else idx[np.searchsorted(idx, fails[-1]) + 1]
        out[k] = first + 1
    return out
