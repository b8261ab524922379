"""Which runs a stored experiment expands to: its stored TOML parsed again, with each run's key.

Used by reports (to select exactly an experiment's runs) and by ``trapbench store`` (merging an
experiment's runs, listing what is missing); it needs no plotting, so merges do not import matplotlib.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from worldgen.errors import UnknownNameError

from .experiment import Entry, parse_experiment, run_key


class ExperimentSource(Protocol):
    """What :func:`planned_runs` reads: a store's experiment records."""

    path: Any

    def experiment(self, name: str) -> dict[str, Any] | None: ...


@dataclass
class Planned:
    entry: Entry
    world: str
    seed: int
    key: str | None          # None when the world never ran (no hash known)


def planned_runs(store: ExperimentSource, name: str) -> tuple[Any, list[Planned]]:
    """The stored experiment's parsed config and every run it expands to, with its store key."""
    rec = store.experiment(name)
    if rec is None:
        raise UnknownNameError(f"no experiment {name!r} in {store.path}")
    exp = parse_experiment(rec["source"], rec["origin"] or name)
    skipped = {n.split(":", 1)[0] for n in rec["notes"]}
    exp.entries = [e for e in exp.entries if e.label not in skipped]
    exp.skipped = list(rec["notes"])
    hashes = dict(rec["world_hashes"])  # the world content each spec had when the experiment last ran
    out = []
    for e in exp.entries:
        for w in e.worlds:
            for s in e.seeds:
                out.append(Planned(e, w, s, run_key(e, w, hashes[w], s) if w in hashes else None))
    return exp, out


def experiment_run_keys(store: ExperimentSource, name: str) -> list[str]:
    return [p.key for p in planned_runs(store, name)[1] if p.key]
