"""Flush-to-zero for the trainer's float arithmetic: denormals cost Adam a factor 15 on x86.

ReLU units that die get exactly zero gradients; Adam's first moment then decays by β₁ = 0.9
per update until it reaches the smallest denormal, where ``0.9 × x`` rounds back to ``x``: it
stays there for good. After a few thousand updates about a quarter of the first moments of the
128 × 128 layer are denormal, and the fused Adam step, normally ≈ 2 ms for M = 100 agents, takes
≈ 30 ms (measured, env1), 40 % of the whole update. With flush-to-zero such a moment is 0
instead of 1.4e-45; the parameter update it fed (≈ 1e-40) is far below the rounding of any
weight, so training is unchanged to the last bit (tested on fig13 and env1, DQN and DDQN) and
faster. The flag is per thread: it covers the one-thread setting the harness, the runner and
the benchmarks use; with ``--threads`` > 1 the other threads' kernels keep denormals (slower,
same numbers).
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import torch


@contextmanager
def flush_denormals() -> Iterator[None]:
    """Run the block with denormal floats flushed to zero in this thread (FTZ/DAZ), then restore
    the default (off). A no-op where the CPU does not support it."""
    on = torch.set_flush_denormal(True)
    try:
        yield
    finally:
        if on:
            torch.set_flush_denormal(False)
