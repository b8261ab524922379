"""Name look-up helpers shared by the registries: case-insensitive matching and "did you mean".

A registry looks a user's name up exactly first; failing that, a case-insensitive match is taken
when it is unambiguous (``RRT`` -> ``rrt``), and an unknown name's error suggests the closest
known names (``fig14`` -> ``fig13``), so a typo costs one reading, not a search of the docs.
"""
from __future__ import annotations

import difflib
from typing import Iterable


def fold_case(name: str, choices: Iterable[str]) -> str | None:
    """The one choice equal to ``name`` ignoring case, or None (none, or more than one)."""
    hits = [c for c in choices if c.lower() == name.lower()]
    return hits[0] if len(hits) == 1 else None


def did_you_mean(name: str, choices: Iterable[str], n: int = 2) -> str:
    """``" (did you mean 'x'?)"`` for the closest choices to ``name``, or ``""`` when none is close."""
    pool = list(choices)
    lowered = {c.lower(): c for c in pool}
    close = difflib.get_close_matches(name.lower(), list(lowered), n=n, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(lowered[c]) for c in close) + "?)"
