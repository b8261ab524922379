"""Mutation of valid files for the malformed-input fuzz tests (hypothesis draws the edits)."""
from __future__ import annotations

from typing import MutableSequence, TypeVar

T = TypeVar("T")


def apply_edits(seq: MutableSequence[T], edits: list[tuple[int, str, T]]) -> MutableSequence[T]:
    """Apply (position, "del" | "ins" | "set", item) edits in order, in place; positions are clamped."""
    for pos, op, item in edits:
        pos = min(pos, len(seq) - 1)
        if op == "del" and len(seq) > 1:
            del seq[pos]
        elif op == "ins":
            seq.insert(pos, item)
        else:
            seq[pos] = item
    return seq
