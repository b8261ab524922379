"""Where the shared real-world data lives (MovingAI maps, London building footprints).

The data is not copied into the repository. It is looked up, in order: the ``TRAPBENCH_DATA``
environment variable; then ``shared/data`` beside the checkout or beside any folder above it
(``<root>/trapbench`` or ``<root>/wt/branch`` next to ``<root>/shared``). There is no
machine-specific fallback: when neither exists the error names both places to put it.
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import TrapbenchError

#: The checkout this module belongs to (its parent folder holds ``worldgen/``).
CHECKOUT = Path(__file__).resolve().parents[1]


def _beside_checkout(checkout: Path) -> Path | None:
    """The first ``shared/data`` (holding ``movingai/``) beside ``checkout`` or a folder above it."""
    for folder in (checkout, *checkout.parents):
        cand = folder.parent / "shared" / "data"
        if (cand / "movingai").is_dir():
            return cand
    return None


def data_dir(checkout: Path = CHECKOUT) -> Path:
    """The shared data folder; raises a clear error naming both look-up places when it is not found."""
    env = os.environ.get("TRAPBENCH_DATA")
    if env:
        p = Path(env)
        if not p.is_dir():
            raise TrapbenchError(f"TRAPBENCH_DATA={env!r} is not a directory")
        return p
    found = _beside_checkout(checkout)
    if found is not None:
        return found
    raise TrapbenchError(f"shared data folder not found: set TRAPBENCH_DATA to the folder holding movingai/ and "
                         f"london/, or put it at {checkout.parent / 'shared' / 'data'} (../shared/data beside the "
                         f"checkout)")


def movingai_path(name: str) -> Path:
    """Path of a MovingAI file in the shared data, e.g. ``movingai_path('London_0_256.map')``."""
    return data_dir() / "movingai" / name


def london_geojson() -> Path:
    """Path of the OSM building footprints of the City of London."""
    return data_dir() / "london" / "osm-buildings-city-of-london.geojson"
