"""The toolkit's own world file: a JSON text file holding everything in a :class:`World`.

Layout (suggested suffix ``.world.json``; any name is accepted)::

    {
      "format": "trapbench-world",
      "version": 1,
      "name": "fig13",
      "seed": 7,                  (or null)
      "cell_size_m": 1.0,
      "altitude_m": 20.0,
      "start": [r, c],
      "goal": [r, c],
      "metadata": {...},
      "shape": [H, W],
      "grid": ["..@@..", ...]     H rows of W characters, '.' free, '@' obstacle
    }

The round trip is lossless: floats are written with ``repr`` precision, metadata must be JSON
data (dicts with string keys, lists, strings, finite numbers, booleans, null). Tuples are written
as JSON arrays and so load back as lists; numpy scalars are written as plain numbers; anything
else is rejected with an error naming the offending key. Unknown top-level keys are rejected on
load (a misspelt key would otherwise be silently dropped).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FileFormatError, ParameterError, WorldError
from .movingai import atomic_write, read_bytes, resolve_map_spec, write_map
from .params import parse_cell, parse_float, reject_unknown
from .registry import Resolved, register_family
from .world import World

FORMAT = "trapbench-world"
VERSION = 1
SUFFIX = ".world.json"
_KEYS = ("format", "version", "name", "seed", "cell_size_m", "altitude_m", "start", "goal", "metadata", "shape", "grid")

_LUT = np.full(256, 2, dtype=np.uint8)
_LUT[ord(".")] = 0
_LUT[ord("@")] = 1


# ----------------------------------------------------------------------------- to / from dict

def _plain(value: Any, where: str) -> Any:
    """``value`` as plain JSON data, or a WorldError naming ``where``."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic) and not isinstance(value, (np.str_, np.bytes_, np.void, np.datetime64, np.timedelta64)):
        value = value.item()
        if isinstance(value, complex):
            raise WorldError(f"metadata {where}: complex numbers are not JSON data")
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise WorldError(f"metadata {where}: {value!r} is not a finite number, so not JSON data")
        return float(value)
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise WorldError(f"metadata {where}: key {k!r} is a {type(k).__name__}; JSON keys must be strings")
            out[k] = _plain(v, f"{where}[{k!r}]")
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise WorldError(f"metadata {where}: a {type(value).__name__} is not JSON data "
                     "(use dicts with string keys, lists, strings, numbers, booleans, None)")


def world_to_dict(world: World) -> dict[str, Any]:
    """The world as JSON data in the world-file layout (raises WorldError for non-JSON metadata)."""
    h, w = world.shape
    body = np.where(world.occ, ord("@"), ord(".")).astype(np.uint8).tobytes().decode("ascii")
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": world.name,
        "seed": world.seed,
        "cell_size_m": world.cell_size,
        "altitude_m": world.altitude,
        "start": [world.start[0], world.start[1]],
        "goal": [world.goal[0], world.goal[1]],
        "metadata": _plain(world.metadata, "metadata"),
        "shape": [h, w],
        "grid": [body[r * w:(r + 1) * w] for r in range(h)],
    }


class _DictError(Exception):
    """A problem in a world dict: message and the top-level key (and grid row) it is about."""

    def __init__(self, message: str, key: str | None = None, row: int | None = None) -> None:
        super().__init__(message)
        self.key = key
        self.row = row


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _cell(d: dict[str, Any], key: str) -> tuple[int, int]:
    v = d[key]
    if not (isinstance(v, list) and len(v) == 2 and all(_is_int(x) for x in v)):
        raise _DictError(f"{key!r}: expected [row, col] integers, got {json.dumps(v)[:60]}", key)
    return (v[0], v[1])


def _world_from_dict(d: Any) -> World:
    if not isinstance(d, dict):
        raise _DictError(f"expected a JSON object with the keys {', '.join(_KEYS)}, got a {type(d).__name__}")
    if d.get("format") != FORMAT:
        raise _DictError(f"'format': expected {FORMAT!r}, got {json.dumps(d.get('format'))[:60]}", "format")
    version = d.get("version")
    if not _is_int(version) or version != VERSION:
        raise _DictError(f"'version': expected {VERSION} (this toolkit reads world-file version {VERSION}), "
                         f"got {json.dumps(version)[:60]}", "version")
    for key in _KEYS:
        if key not in d:
            raise _DictError(f"missing key {key!r}")
    unknown = [k for k in d if k not in _KEYS]
    if unknown:
        raise _DictError(f"unknown key {unknown[0]!r}; expected only {', '.join(_KEYS)}", unknown[0])
    if not isinstance(d["name"], str):
        raise _DictError(f"'name': expected a string, got {json.dumps(d['name'])[:60]}", "name")
    if d["seed"] is not None and not _is_int(d["seed"]):
        raise _DictError(f"'seed': expected an integer or null, got {json.dumps(d['seed'])[:60]}", "seed")
    for key in ("cell_size_m", "altitude_m"):
        if not _is_number(d[key]):
            raise _DictError(f"{key!r}: expected a finite number, got {json.dumps(d[key])[:60]}", key)
    if d["cell_size_m"] <= 0:
        raise _DictError(f"'cell_size_m': expected a positive number of metres, got {d['cell_size_m']}", "cell_size_m")
    start, goal = _cell(d, "start"), _cell(d, "goal")
    if not isinstance(d["metadata"], dict):
        raise _DictError(f"'metadata': expected a JSON object, got {json.dumps(d['metadata'])[:60]}", "metadata")
    shape = d["shape"]
    if not (isinstance(shape, list) and len(shape) == 2 and all(_is_int(x) and x > 0 for x in shape)):
        raise _DictError(f"'shape': expected [rows, cols] positive integers, got {json.dumps(shape)[:60]}", "shape")
    h, w = shape
    grid = d["grid"]
    if not isinstance(grid, list):
        raise _DictError(f"'grid': expected a list of {h} strings, got a {type(grid).__name__}", "grid")
    if len(grid) != h:
        raise _DictError(f"'grid': expected {h} rows (from 'shape'), got {len(grid)}", "grid")
    for r, row in enumerate(grid):
        if not isinstance(row, str) or len(row) != w:
            got = f"{len(row)} characters" if isinstance(row, str) else f"a {type(row).__name__}"
            raise _DictError(f"'grid' row {r}: expected a string of {w} characters, got {got}", "grid", r)
    joined = "".join(grid)
    try:
        raw = joined.encode("ascii")
    except UnicodeEncodeError as exc:
        r = exc.start // w
        raise _DictError(f"'grid' row {r} column {exc.start % w}: expected '.' or '@', got {joined[exc.start]!r}",
                         "grid", r) from None
    codes = _LUT[np.frombuffer(raw, dtype=np.uint8)].reshape(h, w)
    if (codes == 2).any():
        r, c = (int(v) for v in np.argwhere(codes == 2)[0])
        raise _DictError(f"'grid' row {r} column {c}: expected '.' or '@', got {grid[r][c]!r}", "grid", r)
    occ = codes.astype(bool)
    for key, (r, c) in (("start", start), ("goal", goal)):
        if not (0 <= r < h and 0 <= c < w):
            raise _DictError(f"{key!r}: {[r, c]} is outside the {h}x{w} grid", key)
        if occ[r, c]:
            raise _DictError(f"{key!r}: {[r, c]} is an obstacle cell", key)
    try:
        return World(occ, start, goal, cell_size=d["cell_size_m"], altitude=d["altitude_m"],
                     name=d["name"], seed=d["seed"], metadata=d["metadata"])
    except WorldError as exc:
        raise _DictError(str(exc)) from None


def world_from_dict(d: Any) -> World:
    """A world from JSON data in the world-file layout; raises WorldError on bad data."""
    try:
        return _world_from_dict(d)
    except _DictError as exc:
        raise WorldError(f"world data: {exc}") from None


# ----------------------------------------------------------------------------- text

def world_text(world: World) -> str:
    """The world-file text of ``world``: one key per line, one grid row per line."""
    d = world_to_dict(world)
    lines = ["{"]
    for key in _KEYS:
        if key == "grid":
            continue
        if key == "metadata":
            value = json.dumps(d[key], indent=2, ensure_ascii=False, allow_nan=False).replace("\n", "\n  ")
        else:
            value = json.dumps(d[key], ensure_ascii=False, allow_nan=False)
        lines.append(f"  {json.dumps(key)}: {value},")
    rows = d["grid"]
    lines.append('  "grid": [')
    lines.extend(f'    "{row}"' + ("," if i + 1 < len(rows) else "") for i, row in enumerate(rows))
    lines.append("  ]")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _skip_ws(text: str, pos: int) -> int:
    while pos < len(text) and text[pos] in " \t\r\n":
        pos += 1
    return pos


def _positions(text: str) -> tuple[dict[str, int], list[int]]:
    """Offsets of each top-level key of the JSON object in ``text`` and of each grid element.

    Only called on an already-parsed document, to turn an error about a key or a grid row into a
    line number; returns what it managed to find.
    """
    dec = json.JSONDecoder()
    keys: dict[str, int] = {}
    rows: list[int] = []
    try:
        pos = _skip_ws(text, 0)
        if text[pos] != "{":
            return keys, rows
        pos = _skip_ws(text, pos + 1)
        while pos < len(text) and text[pos] != "}":
            key, pos = dec.raw_decode(text, pos)
            keys.setdefault(key, pos)
            pos = _skip_ws(text, pos)
            pos = _skip_ws(text, pos + 1)  # the ':'
            if key == "grid" and text[pos] == "[" and not rows:
                p = _skip_ws(text, pos + 1)
                while p < len(text) and text[p] != "]":
                    rows.append(p)
                    _, p = dec.raw_decode(text, p)
                    p = _skip_ws(text, p)
                    if text[p] == ",":
                        p = _skip_ws(text, p + 1)
            _, pos = dec.raw_decode(text, pos)
            pos = _skip_ws(text, pos)
            if text[pos] == ",":
                pos = _skip_ws(text, pos + 1)
    except (ValueError, IndexError):
        pass
    return keys, rows


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DictError(f"key {k!r} appears twice in one object")
        out[k] = v
    return out


def world_from_text(text: str | bytes, path: str | os.PathLike[str] | None = None) -> World:
    """Parse world-file text; every problem raises :class:`FileFormatError` with the line where possible."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise FileFormatError(path, text.count(b"\n", 0, exc.start) + 1,
                                  "expected UTF-8 JSON text, found an undecodable byte") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise FileFormatError(path, exc.lineno, f"expected a JSON world file: {exc.msg} (column {exc.colno})") from None
    except _DictError as exc:
        raise FileFormatError(path, None, str(exc)) from None
    except (ValueError, RecursionError) as exc:
        raise FileFormatError(path, None, f"expected a JSON world file: {exc}") from None
    try:
        return _world_from_dict(data)
    except _DictError as exc:
        line = None
        if exc.key is not None:
            keys, rows = _positions(text)
            pos = keys.get(exc.key)
            if exc.row is not None and exc.row < len(rows):
                pos = rows[exc.row]
            if pos is not None:
                line = text.count("\n", 0, pos) + 1
        raise FileFormatError(path, line, str(exc)) from None


# ----------------------------------------------------------------------------- files

def save_world(world: World, path: str | os.PathLike[str]) -> Path:
    """Write ``world`` to a world file, atomically (temp file, then ``os.replace``); returns the path."""
    return atomic_write(path, world_text(world).encode("utf-8"))


def load_world_file(path: str | os.PathLike[str]) -> World:
    """Read a world file written by :func:`save_world` (or by hand in the same layout)."""
    return world_from_text(read_bytes(path), path)


def export_world(world: World, path: str | os.PathLike[str]) -> Path:
    """Write ``world`` by the file's extension: ``.map`` a MovingAI map (only the grid survives),
    anything else a world file. Returns the path written."""
    if str(path).lower().endswith(".map"):
        return write_map(world, path)
    return save_world(world, path)


def _family(pos: list[str], kw: dict[str, str]) -> Resolved:
    if len(pos) != 1:
        raise ParameterError(f"file: expected exactly one file path, got {len(pos)}: {', '.join(pos) or 'none'}")
    if pos[0].lower().endswith(".map"):
        return resolve_map_spec("file", pos, kw)
    reject_unknown("file", kw, {"start", "goal", "cell", "alt"})
    path = Path(pos[0]).expanduser()
    world = load_world_file(path)
    notes = []
    if ("start" in kw) != ("goal" in kw):
        raise ParameterError("file: give both start=R:C and goal=R:C, or neither")
    if "start" in kw:
        world = world.with_endpoints(parse_cell("start", kw["start"]), parse_cell("goal", kw["goal"]))
        notes.append(f"start {world.start} and goal {world.goal} from the options")
    if "cell" in kw:
        world = replace(world, cell_size=parse_float("cell", kw["cell"], min_value=0.0, open_min=True))
        notes.append(f"cell size {world.cell_size} m from the options")
    if "alt" in kw:
        world = replace(world, altitude=parse_float("alt", kw["alt"]))
        notes.append(f"altitude {world.altitude} m from the options")
    return Resolved(world, f"world file {path}" + ("; " + "; ".join(notes) if notes else ""))


register_family(
    "file", _family,
    "a world file (save_world / worlds export) or a MovingAI .map by extension: "
    "file:PATH[,start=R:C,goal=R:C][,cell=METRES][,alt=METRES]",
)

__all__ = ["FORMAT", "SUFFIX", "VERSION", "export_world", "load_world_file", "save_world", "world_from_dict",
           "world_from_text", "world_text", "world_to_dict"]
