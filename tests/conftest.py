"""Shared fixtures: the real data folder and small helpers."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from worldgen.data import data_dir


def pytest_configure(config: pytest.Config) -> None:
    """One torch thread in the tests, as the harness, the runner and the benchmarks use. With
    torch's default (a thread per core) the small batched updates of the trainer tests spin on a
    machine that is busy with anything else: measured on 2 cores beside two background runs,
    tests/test_checkpoint.py's DDPG case took 30.8 s with 2 threads and 5.1 s with 1 (190 s inside
    the whole suite). CLI tests' subprocesses get the same through OMP_NUM_THREADS."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared data folder (MovingAI maps, London footprints)."""
    return data_dir()


@pytest.fixture(scope="session")
def movingai_dir(shared_data: Path) -> Path:
    return shared_data / "movingai"
