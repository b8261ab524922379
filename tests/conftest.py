"""Shared fixtures: the real data folder and small helpers."""
from __future__ import annotations

from pathlib import Path

import pytest

from worldgen.data import data_dir


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared data folder (MovingAI maps, London footprints)."""
    return data_dir()


@pytest.fixture(scope="session")
def movingai_dir(shared_data: Path) -> Path:
    return shared_data / "movingai"
