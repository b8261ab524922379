"""Interval estimates for the reports: Wilson intervals for rates, bootstrap intervals for means and IQMs.

- Proportions (reached / trapped / crashed rates) use the Wilson score interval, which stays
  inside [0, 1] and behaves at 0 % and 100 % (where the normal approximation collapses to a
  zero-width interval): with 0 of 100 trapped the 95 % interval is [0 %, 3.7 %].
- Means and interquartile means (IQM, the mean of the middle 50 %, as rliable recommends for
  few-run RL results) use a seeded percentile bootstrap (:func:`scipy.stats.bootstrap`), so the
  same data always give the same interval.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import stats as _sps

from worldgen.errors import ParameterError

Z95 = 1.959963984540054


@dataclass(frozen=True)
class Interval:
    """A point estimate with a two-sided confidence interval (``lo <= value <= hi``; NaN when undefined)."""

    value: float
    lo: float
    hi: float
    n: int

    def fmt(self, scale: float = 1.0, digits: int = 2, suffix: str = "") -> str:
        """``value [lo, hi]`` scaled (e.g. 100 for percent); ``—`` when there is no data."""
        if self.n == 0 or not math.isfinite(self.value):
            return "—"
        f = f"{{:.{digits}f}}"
        return f"{f.format(self.value * scale)}{suffix} [{f.format(self.lo * scale)}, {f.format(self.hi * scale)}]"


def wilson(k: int, n: int, z: float = Z95) -> Interval:
    """Wilson score interval for ``k`` successes out of ``n`` trials (95 % by default)."""
    if n < 0 or k < 0 or k > n:
        raise ParameterError(f"wilson: need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return Interval(p, lo, hi, n)


def iqm(x: np.ndarray | list[float]) -> float:
    """Interquartile mean: the mean of the middle 50 % (25 % trimmed from each end)."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return math.nan
    return float(_sps.trim_mean(a, 0.25))


def bootstrap_ci(x: np.ndarray | list[float], statistic: Callable[[np.ndarray], float] | str = "mean",
                 *, confidence: float = 0.95, n_resamples: int = 2000, seed: int = 0) -> Interval:
    """Percentile-bootstrap interval of ``statistic`` (``"mean"``, ``"iqm"``, ``"median"`` or a callable).

    Non-finite values are dropped first. One value gives a zero-width interval at that value;
    no values give NaN. Seeded, so reports are reproducible.
    """
    a = np.asarray(x, dtype=float).ravel()
    a = a[np.isfinite(a)]
    fn = _statistic(statistic)
    if a.size == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    value = float(fn(a))
    if a.size == 1 or np.all(a == a[0]):
        return Interval(value, value, value, int(a.size))

    vec = _VECTORISED.get(statistic) if isinstance(statistic, str) else None
    if vec is None:
        def vec(sample: np.ndarray, axis: int = -1) -> np.ndarray:
            return np.apply_along_axis(fn, axis, sample)

    res = _sps.bootstrap((a,), vec, confidence_level=confidence, n_resamples=n_resamples,
                         method="percentile", vectorized=True, rng=np.random.default_rng(seed))
    return Interval(value, float(res.confidence_interval.low), float(res.confidence_interval.high), int(a.size))


_VECTORISED: dict[str, Callable[..., np.ndarray]] = {
    "mean": lambda s, axis=-1: np.mean(s, axis=axis),
    "median": lambda s, axis=-1: np.median(s, axis=axis),
    "iqm": lambda s, axis=-1: _sps.trim_mean(s, 0.25, axis=axis),
}


def _statistic(statistic: Callable[[np.ndarray], float] | str) -> Callable[[np.ndarray], float]:
    if callable(statistic):
        return statistic
    table: dict[str, Callable[[np.ndarray], float]] = {
        "mean": lambda a: float(np.mean(a)),
        "median": lambda a: float(np.median(a)),
        "iqm": iqm,
    }
    if statistic not in table:
        raise ParameterError(f"unknown statistic {statistic!r}; known: {', '.join(table)}")
    return table[statistic]


def mean_std_band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column mean and (population) standard deviation of an (agents, episodes) array, NaN-aware."""
    c = np.asarray(curves, dtype=float)
    if c.ndim != 2 or c.shape[0] == 0:
        raise ParameterError(f"mean_std_band: need an (agents, episodes) array, got shape {c.shape}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (agents that stopped early)
        return np.nanmean(c, axis=0), np.nanstd(c, axis=0)
