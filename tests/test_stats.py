"""Interval estimates: Wilson against hand-checked values and the textbook formula; seeded bootstrap."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evaluation.stats import bootstrap_ci, iqm, mean_std_band, wilson
from worldgen.errors import ParameterError


def _wilson_plain(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    a = p + z * z / (2 * n)
    b = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    d = 1 + z * z / n
    return (a - b) / d, (a + b) / d


def test_wilson_hand_checked() -> None:
    iv = wilson(16, 100)  # the paper's DQN on Env1
    assert iv.value == 0.16 and iv.lo == pytest.approx(0.1010, abs=1e-4) and iv.hi == pytest.approx(0.2442, abs=1e-4)
    zero = wilson(0, 100)
    assert zero.lo == 0.0 and zero.hi == pytest.approx(0.0370, abs=1e-4)
    full = wilson(10, 10)
    assert full.hi == 1.0 and full.lo == pytest.approx(0.7225, abs=1e-4)
    assert math.isnan(wilson(0, 0).value) and wilson(0, 0).fmt() == "—"
    with pytest.raises(ParameterError):
        wilson(3, 2)


@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
@settings(max_examples=200, deadline=None)
def test_wilson_matches_plain_formula(kn: tuple[int, int]) -> None:
    k, n = kn
    iv = wilson(k, n)
    lo, hi = _wilson_plain(k, n)
    assert iv.lo == pytest.approx(max(0.0, lo), abs=1e-12) and iv.hi == pytest.approx(min(1.0, hi), abs=1e-12)
    assert 0 <= iv.lo <= iv.value <= iv.hi <= 1


def test_iqm_hand_checked() -> None:
    assert iqm([1, 2, 3, 4, 10, 11, 12, 13]) == 7.0        # middle four: 3, 4, 10, 11
    assert iqm(list(range(1, 9)) + [1000]) == pytest.approx(np.mean([3, 4, 5, 6, 7]))
    assert math.isnan(iqm([]))


def test_bootstrap_is_seeded_and_brackets_the_estimate() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(5.0, 2.0, 60)
    a = bootstrap_ci(x, "mean", seed=3)
    b = bootstrap_ci(x, "mean", seed=3)
    assert a == b and a.lo < a.value < a.hi and a.value == pytest.approx(x.mean())
    # the interval is close to the normal-theory one for a mean
    se = x.std(ddof=1) / math.sqrt(len(x))
    assert a.hi - a.lo == pytest.approx(2 * 1.96 * se, rel=0.2)
    m = bootstrap_ci(x, "iqm")
    assert m.lo <= m.value <= m.hi and m.value == pytest.approx(iqm(x))
    one = bootstrap_ci([4.0, float("nan")])
    assert (one.value, one.lo, one.hi, one.n) == (4.0, 4.0, 4.0, 1)
    assert bootstrap_ci([]).n == 0
    with pytest.raises(ParameterError):
        bootstrap_ci([1.0, 2.0], "mode")


def test_mean_std_band_ignores_missing_episodes() -> None:
    c = np.array([[1.0, 2.0, np.nan], [3.0, 6.0, 5.0]])
    mean, std = mean_std_band(c)
    np.testing.assert_allclose(mean, [2.0, 4.0, 5.0])
    np.testing.assert_allclose(std, [1.0, 2.0, 0.0])
