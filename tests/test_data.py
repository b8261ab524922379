"""The shared data folder look-up: TRAPBENCH_DATA, then ../shared/data beside the checkout or above it."""
from __future__ import annotations

from pathlib import Path

import pytest

from worldgen.data import data_dir
from worldgen.errors import TrapbenchError


def test_found_beside_a_checkout_and_a_worktree(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("TRAPBENCH_DATA", raising=False)
    shared = tmp_path / "shared" / "data"
    (shared / "movingai").mkdir(parents=True)
    assert data_dir(tmp_path / "main") == shared
    assert data_dir(tmp_path / "wt" / "edges") == shared


def test_env_wins_and_missing_names_both_places(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TRAPBENCH_DATA", str(tmp_path))
    assert data_dir(tmp_path / "nowhere" / "clone") == tmp_path
    monkeypatch.setenv("TRAPBENCH_DATA", str(tmp_path / "missing"))
    with pytest.raises(TrapbenchError, match="not a directory"):
        data_dir()
    monkeypatch.delenv("TRAPBENCH_DATA")
    # A relative checkout path inside tmp_path: its folders above end at tmp_path, so a real
    # shared/ folder above pytest's tmp directory (e.g. /tmp/shared beside a clone in /tmp) is not seen.
    monkeypatch.chdir(tmp_path)
    with pytest.raises(TrapbenchError) as info:
        data_dir(Path("clone"))
    assert "TRAPBENCH_DATA" in str(info.value) and str(Path("shared") / "data") in str(info.value)
