"""One reading of a run's time, shared by ``trapbench plan`` and the reports.

A planner's ``time_s`` is its whole call. Part of it is *setup*: building the world's collision
geometry (OMPL, APF: ``stats["setup_time_s"]``), which a process pays once per world and which the
harness takes out of the timed runs by a warm-up call; the rest is *solve*: the search itself.
Both are named separately wherever a time is shown, so a 0.3 s ``plan`` (mostly setup) and a
0.003 s report row (solve only) are not mistaken for the same figure.
"""
from __future__ import annotations

import math
from typing import Any, Mapping


def split_time(time_s: float, stats: Mapping[str, Any] | None) -> tuple[float, float]:
    """``(setup_s, solve_s)`` of a run: setup from the planner's stats (0 when it reports none)."""
    setup = float((stats or {}).get("setup_time_s", 0.0) or 0.0)
    setup = min(max(setup, 0.0), float(time_s))
    return setup, float(time_s) - setup


def format_seconds(s: float | None) -> str:
    """A duration with three significant figures and a unit that keeps them (never ``0.000``)."""
    if s is None or not math.isfinite(s):
        return "-"
    if s == 0:
        return "0 s"
    if s < 1e-3:
        return f"{s * 1e6:.3g} µs"
    if s < 1:
        return f"{s * 1e3:.3g} ms"
    return f"{s:.3g} s"
