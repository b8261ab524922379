"""Where the shared real-world data lives (MovingAI maps, London building footprints).

The data is not copied into the repository. It is looked up, in order: the ``TRAPBENCH_DATA``
environment variable; a ``shared/data`` folder beside any parent folder of this checkout (the
team layout: ``<root>/main`` next to ``<root>/shared``); ``/work/shared/data``.
"""
from __future__ import annotations

import os
from pathlib import Path

from .errors import TrapbenchError

_FALLBACK = Path("/work/shared/data")


def data_dir() -> Path:
    """The shared data folder; raises a clear error when it cannot be found."""
    env = os.environ.get("TRAPBENCH_DATA")
    if env:
        p = Path(env)
        if not p.is_dir():
            raise TrapbenchError(f"TRAPBENCH_DATA={env!r} is not a directory")
        return p
    here = Path(__file__).resolve()
    for parent in here.parents:
        cand = parent / "shared" / "data"
        if (cand / "movingai").is_dir():
            return cand
    if (_FALLBACK / "movingai").is_dir():
        return _FALLBACK
    raise TrapbenchError("shared data folder not found: set TRAPBENCH_DATA to the folder holding movingai/ and london/")


def movingai_path(name: str) -> Path:
    """Path of a MovingAI file in the shared data, e.g. ``movingai_path('London_0_256.map')``."""
    return data_dir() / "movingai" / name


def london_geojson() -> Path:
    """Path of the OSM building footprints of the City of London."""
    return data_dir() / "london" / "osm-buildings-city-of-london.geojson"
