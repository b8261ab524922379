"""MovingAI benchmark files: ``.map`` grids and ``.scen`` problem lists, and the ``movingai:`` worlds.

Format (movingai.com/benchmarks/formats.html, ../shared/data/movingai/SOURCE.md):

- ``.map``: header lines ``type octile``, ``height H``, ``width W``, ``map``, then H rows of W
  terrain characters. ``.``, ``G`` (ground) and ``S`` (swamp) are passable; ``@``, ``O`` (out of
  bounds) and ``T`` (trees) are impassable. ``W`` (water) is passable only from water in the
  original format; our planners have one terrain, so water is read as **impassable** (a UAV
  world built from a map never lets a ground-terrain path cross water, which is what the
  benchmark's own optimal lengths assume for every non-water start).
- ``.scen``: an optional ``version 1`` / ``version 1.0`` line, then one problem per line with 9
  fields: bucket, map, map width, map height, start x, start y, goal x, goal y, optimal length.
  x is the column and y the row; :class:`Scenario` stores ``(row, col)`` cells like the rest of
  the toolkit.

Line endings may be LF, CRLF or CR, mixed, with or without a final newline. Every malformed
input raises :class:`FileFormatError` naming the file, the 1-based line and what was expected;
a file that cannot be read raises :class:`TrapbenchError` naming it.
"""
from __future__ import annotations

import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import FileFormatError, ParameterError, TrapbenchError, WorldError
from .grid import components
from .params import parse_cell, parse_float, reject_unknown
from .registry import Resolved, register_family
from .world import Cell, World

PASSABLE_CHARS = ".GS"
IMPASSABLE_CHARS = "@OTW"

#: Byte -> 0 (free), 1 (obstacle), 2 (not a terrain character).
_LUT = np.full(256, 2, dtype=np.uint8)
for _ch in PASSABLE_CHARS:
    _LUT[ord(_ch)] = 0
for _ch in IMPASSABLE_CHARS:
    _LUT[ord(_ch)] = 1

ATTRIBUTION = ("MovingAI benchmark data, (c) Nathan R. Sturtevant, Moving AI Lab, ODC-By "
               "(cite: N. R. Sturtevant, 'Benchmarks for Grid-Based Pathfinding', IEEE TCIAIG 4(2), 2012); "
               "the street maps are rasterised from OpenStreetMap data, (c) OpenStreetMap contributors, ODbL 1.0")

_HEADER_KEYS = ("type", "height", "width")


# ----------------------------------------------------------------------------- file helpers

def read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The bytes of ``path``; a missing or unreadable file raises :class:`TrapbenchError` naming it."""
    try:
        return Path(path).read_bytes()
    except FileNotFoundError:
        raise TrapbenchError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise TrapbenchError(f"{path}: is a directory, expected a file") from None
    except OSError as exc:
        raise TrapbenchError(f"{path}: cannot read: {exc.strerror or exc}") from None


def _file_mode(target: Path) -> int:
    """Permission bits for a new file at ``target``: the old file's, else the umask's default."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def atomic_write(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``: never a half-written file."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise TrapbenchError(f"{path}: cannot write: {exc.strerror or exc}") from None
    try:
        os.chmod(tmp, _file_mode(target))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise TrapbenchError(f"{path}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return target


def _to_bytes(text: str | bytes, path: str | os.PathLike[str] | None) -> bytes:
    if isinstance(text, bytes):
        return text
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError as exc:  # lone surrogates
        line = text.count("\n", 0, exc.start) + 1
        raise FileFormatError(path, line, "text is not valid Unicode") from None


def _split_lines(data: bytes) -> list[bytes]:
    """Lines of ``data`` with LF, CRLF or lone CR line ends; no empty last line for a final newline."""
    data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    lines = data.split(b"\n")
    if lines and lines[-1] == b"":
        lines.pop()
    return lines


def _show(raw: bytes, limit: int = 40) -> str:
    """A short printable rendering of raw bytes for error messages."""
    s = raw[:limit].decode("utf-8", errors="replace")
    return repr(s + ("..." if len(raw) > limit else ""))


# ----------------------------------------------------------------------------- .map

def _positive_int(token: bytes, path: str | os.PathLike[str] | None, line: int, what: str) -> int:
    if not re.fullmatch(rb"[0-9]{1,9}", token):
        raise FileFormatError(path, line, f"expected '{what} N' with N a positive integer, got {_show(token)}")
    value = int(token)
    if value <= 0:
        raise FileFormatError(path, line, f"expected '{what} N' with N a positive integer, got {value}")
    return value


def read_map_text(text: str | bytes, path: str | os.PathLike[str] | None = None) -> np.ndarray:
    """Parse the text (or bytes) of a MovingAI ``.map`` file into an obstacle grid (True = impassable).

    The header keys ``type``, ``height`` and ``width`` may come in any order (blank lines are
    skipped) and must precede the ``map`` line; ``type`` must be ``octile``. Blank lines after the
    H rows are ignored; anything else there is an error.
    """
    lines = _split_lines(_to_bytes(text, path))
    header: dict[str, int | str] = {}
    i = 0
    while True:
        if i >= len(lines):
            missing = [k for k in _HEADER_KEYS if k not in header]
            expected = f"header line(s) {', '.join(missing)} and " if missing else ""
            raise FileFormatError(path, i + 1 if lines else 1, f"unexpected end of file: expected {expected}the line 'map'")
        parts = lines[i].split()
        lineno = i + 1
        i += 1
        if not parts:
            continue
        key = parts[0].lower()
        if key == b"map" and len(parts) == 1:
            break
        name = key.decode("ascii", errors="replace")
        if name not in _HEADER_KEYS or len(parts) != 2:
            raise FileFormatError(path, lineno, "expected a header line 'type octile', 'height H', 'width W' or 'map', "
                                                f"got {_show(lines[lineno - 1])}")
        if name in header:
            raise FileFormatError(path, lineno, f"header key {name!r} given twice")
        if name == "type":
            if parts[1].lower() != b"octile":
                raise FileFormatError(path, lineno, f"expected 'type octile', got type {_show(parts[1])}")
            header[name] = "octile"
        else:
            header[name] = _positive_int(parts[1], path, lineno, name)
    missing = [k for k in _HEADER_KEYS if k not in header]
    if missing:
        raise FileFormatError(path, i, f"expected header line(s) {', '.join(missing)} before 'map'")
    height, width = int(header["height"]), int(header["width"])
    first = i  # 0-based index of the first grid row
    rows = lines[first:first + height]
    if len(rows) < height:
        raise FileFormatError(path, len(lines) + 1, f"unexpected end of file: expected {height} grid rows, found {len(rows)}")
    bad_len = [k for k, r in enumerate(rows) if len(r) != width]
    if bad_len:
        k = bad_len[0]
        raise FileFormatError(path, first + k + 1, f"expected a grid row of {width} characters, got {len(rows[k])}")
    for k, extra in enumerate(lines[first + height:]):
        if extra.strip():
            raise FileFormatError(path, first + height + k + 1,
                                  f"expected end of file after {height} grid rows, got {_show(extra)}")
    codes = _LUT[np.frombuffer(b"".join(rows), dtype=np.uint8)].reshape(height, width)
    if (codes == 2).any():
        r, c = (int(v) for v in np.argwhere(codes == 2)[0])
        ch = rows[r][c:c + 1]
        raise FileFormatError(path, first + r + 1, f"column {c + 1}: expected a terrain character "
                                                   f"(one of {PASSABLE_CHARS + IMPASSABLE_CHARS!r}), got {_show(ch)}")
    return codes.astype(bool)


def read_map(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a MovingAI ``.map`` file into a bool grid ``occ[row, col]`` (True = impassable)."""
    return read_map_text(read_bytes(path), path)


def map_text(occ: np.ndarray | World) -> bytes:
    """The MovingAI ``.map`` bytes of a grid (``.`` free, ``@`` obstacle, LF line ends)."""
    grid = occ.occ if isinstance(occ, World) else occ
    if not isinstance(grid, np.ndarray) or grid.dtype != np.bool_ or grid.ndim != 2 or 0 in grid.shape:
        raise WorldError(f"expected a non-empty 2-D boolean grid, got {type(grid).__name__} "
                         f"{getattr(grid, 'dtype', '')} {getattr(grid, 'shape', '')}".rstrip())
    h, w = grid.shape
    body = np.empty((h, w + 1), dtype=np.uint8)
    body[:, :w] = np.where(grid, ord("@"), ord("."))
    body[:, w] = ord("\n")
    return f"type octile\nheight {h}\nwidth {w}\nmap\n".encode() + body.tobytes()


def attribution_path(map_path: str | os.PathLike[str]) -> Path:
    """Where the attribution of an exported ``.map`` goes: ``NAME.map.attribution.txt`` beside it."""
    p = Path(map_path)
    return p.with_name(p.name + ".attribution.txt")


def write_map(occ: np.ndarray | World, path: str | os.PathLike[str]) -> Path:
    """Write a grid (or a world's grid) as a MovingAI ``.map`` file, atomically; returns the path.

    Start, goal, cell size and the rest are not part of the format and are lost. The format has
    no comment lines (readers take every line after ``map`` as a grid row), so a world that
    carries an attribution (``metadata["attribution"]``, e.g. the OSM footprints of the London
    block) gets it in a text file beside the map (:func:`attribution_path`), with the world's name.
    """
    written = atomic_write(path, map_text(occ))
    if isinstance(occ, World) and occ.metadata.get("attribution"):
        lines = [f"{written.name}: the MovingAI map of trapbench world {occ.name!r}",
                 f"attribution: {occ.metadata['attribution']}"]
        lines += [f"{k}: {occ.metadata[k]}" for k in ("licence", "license") if isinstance(occ.metadata.get(k), str)]
        atomic_write(attribution_path(written), ("\n".join(lines) + "\n").encode())
    return written


# ----------------------------------------------------------------------------- .scen

@dataclass(frozen=True)
class Scenario:
    """One problem of a ``.scen`` file. Cells are ``(row, col)``: the file's (y, x).

    ``line`` is the 1-based line in the file; ``decimals`` the number of decimal places the
    optimal length was printed with (so a computed length can be compared to the printed
    precision, see :meth:`matches`); ``map_name`` the base name of the file's map field.
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start: Cell
    goal: Cell
    optimal: float
    line: int
    decimals: int = 8

    @property
    def tolerance(self) -> float:
        """Half a unit in the last printed decimal place of ``optimal``."""
        return 0.5 * 10.0 ** (-self.decimals)

    def matches(self, length: float, rel: float = 1e-6) -> bool:
        """True when ``length`` agrees with ``optimal`` to relative error ``rel`` or to the printed precision."""
        err = abs(float(length) - self.optimal)
        return err <= rel * abs(self.optimal) or err <= self.tolerance * (1 + 1e-9) + 1e-12


_INT_RE = re.compile(r"[0-9]{1,9}")
_FLOAT_RE = re.compile(r"[+]?(?:[0-9]+(?:\.([0-9]*))?|\.([0-9]+))(?:[eE]([+-]?[0-9]{1,4}))?")
_VERSION_RE = re.compile(r"version\s+(\S+)", re.IGNORECASE)
_FIELDS = ("bucket", "map", "map width", "map height", "start x", "start y", "goal x", "goal y", "optimal length")


def _printed_decimals(m: re.Match[str]) -> int:
    frac = m.group(1) if m.group(1) is not None else (m.group(2) or "")
    exp = int(m.group(3)) if m.group(3) else 0
    return max(0, len(frac) - exp)


def _split_scen_line(line: str) -> list[str]:
    fields = [f.strip() for f in line.strip().split("\t")]
    if len(fields) == 9 and all(fields):
        return fields
    return line.split()


def _basename(field: str) -> str:
    return re.split(r"[\\/]", field)[-1]


def read_scen_text(text: str | bytes, path: str | os.PathLike[str] | None = None) -> list[Scenario]:
    """Parse the text (or bytes) of a ``.scen`` file; blank lines are skipped."""
    data = _to_bytes(text, path)
    try:
        decoded = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise FileFormatError(path, line, "expected UTF-8 text, found an undecodable byte") from None
    lines = decoded.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    out: list[Scenario] = []
    seen_content = False
    for idx, raw in enumerate(lines):
        lineno = idx + 1
        if not raw.strip():
            continue
        if not seen_content:
            seen_content = True
            vm = _VERSION_RE.fullmatch(raw.strip())
            if vm:
                if vm.group(1) not in ("1", "1.0"):
                    raise FileFormatError(path, lineno, f"expected 'version 1' or 'version 1.0', got version {vm.group(1)!r}")
                continue
        fields = _split_scen_line(raw)
        if len(fields) != 9:
            raise FileFormatError(path, lineno, f"expected 9 tab-separated fields ({', '.join(_FIELDS)}), got {len(fields)}")
        ints: list[int] = []
        for k in (0, 2, 3, 4, 5, 6, 7):
            if not _INT_RE.fullmatch(fields[k]):
                raise FileFormatError(path, lineno, f"field {k + 1} ({_FIELDS[k]}): expected a non-negative integer, "
                                                    f"got {fields[k][:40]!r}")
            ints.append(int(fields[k]))
        bucket, width, height, sx, sy, gx, gy = ints
        fm = _FLOAT_RE.fullmatch(fields[8])
        optimal = float(fields[8]) if fm else math.nan
        if not fm or not math.isfinite(optimal):
            raise FileFormatError(path, lineno, f"field 9 (optimal length): expected a non-negative number, got {fields[8][:40]!r}")
        if width == 0 or height == 0:
            raise FileFormatError(path, lineno, f"expected a positive map width and height, got {width}x{height}")
        for what, x, y in (("start", sx, sy), ("goal", gx, gy)):
            if x >= width or y >= height:
                raise FileFormatError(path, lineno, f"{what} (x={x}, y={y}) is outside the {width}x{height} map the line declares")
        map_name = _basename(fields[1])
        if not map_name:
            raise FileFormatError(path, lineno, f"field 2 (map): expected a map file name, got {fields[1][:40]!r}")
        out.append(Scenario(bucket, map_name, width, height, (sy, sx), (gy, gx), optimal, lineno, _printed_decimals(fm)))
    return out


def read_scen(path: str | os.PathLike[str]) -> list[Scenario]:
    """Read a MovingAI ``.scen`` file into a list of :class:`Scenario` (file order)."""
    return read_scen_text(read_bytes(path), path)


def check_scenarios(occ: np.ndarray, scens: Sequence[Scenario], path: str | os.PathLike[str] | None,
                    map_name: str | None = None) -> None:
    """Check scenarios against a map: declared size, start and goal in bounds and free.

    With ``map_name`` also check each scenario's map field names that file. Raises
    :class:`FileFormatError` naming the scenario file and the line of the first bad scenario.
    """
    h, w = occ.shape
    for s in scens:
        if (s.height, s.width) != (h, w):
            raise FileFormatError(path, s.line, f"the scenario declares a {s.width}x{s.height} map (width x height), "
                                                f"but the map is {w}x{h}")
        if map_name is not None and s.map_name != map_name:
            raise FileFormatError(path, s.line, f"the scenario is for map {s.map_name!r}, not {map_name!r}")
        for what, (r, c) in (("start", s.start), ("goal", s.goal)):
            if not (0 <= r < h and 0 <= c < w):
                raise FileFormatError(path, s.line, f"{what} (x={c}, y={r}) is outside the {w}x{h} map")
            if occ[r, c]:
                raise FileFormatError(path, s.line, f"{what} (x={c}, y={r}) is an impassable cell of the map")


# ----------------------------------------------------------------------------- movingai: worlds

def scen_beside(map_path: str | os.PathLike[str]) -> Path | None:
    """The ``.scen`` file beside a map: ``PATH.map.scen``, else ``PATH.scen``, else None."""
    p = Path(map_path)
    for cand in (p.with_name(p.name + ".scen"), p.with_suffix(".scen")):
        if cand.is_file():
            return cand
    return None


def longest_scenario(scens: Sequence[Scenario]) -> Scenario:
    """The scenario with the largest optimal length (the first of equals)."""
    if not scens:
        raise ParameterError("no scenarios to choose from")
    best = scens[0]
    for s in scens[1:]:
        if s.optimal > best.optimal:
            best = s
    return best


def corner_endpoints(occ: np.ndarray) -> tuple[Cell, Cell]:
    """Start and goal for a map without any: the cells of the largest connected free region nearest
    the top-left and the bottom-right corners (Euclidean distance between cell indices; ties go
    to the first cell in row-major order; the largest region's ties to the lowest label)."""
    labels, n = components(occ)
    if n == 0:
        raise WorldError("the map has no free cell to put a start or goal on")
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    lab = int(np.argmax(sizes))
    rows, cols = np.nonzero(labels == lab)
    h, w = occ.shape
    i_s = int(np.argmin(rows.astype(np.float64) ** 2 + cols.astype(np.float64) ** 2))
    i_g = int(np.argmin((h - 1 - rows).astype(np.float64) ** 2 + (w - 1 - cols).astype(np.float64) ** 2))
    return (int(rows[i_s]), int(cols[i_s])), (int(rows[i_g]), int(cols[i_g]))


def _locate_map(arg: str) -> Path:
    p = Path(arg).expanduser()
    if p.exists() or len(p.parts) != 1:
        return p
    from .data import movingai_path
    try:
        shared = movingai_path(arg)
    except TrapbenchError:
        return p
    return shared if shared.exists() else p


def movingai_world(map_path: str | os.PathLike[str], start: Cell | None = None, goal: Cell | None = None,
                   cell_size: float = 1.0, altitude: float = 20.0) -> Resolved:
    """A world from a MovingAI map, with its start and goal chosen as the ``movingai:`` family says.

    Endpoints: ``start`` and ``goal`` when given (both or neither); else the longest problem of
    the ``.scen`` file beside the map; else :func:`corner_endpoints`. The note and
    ``metadata["endpoints"]`` say which was used.
    """
    if (start is None) != (goal is None):
        raise ParameterError("movingai: give both start=R:C and goal=R:C, or neither")
    path = Path(map_path)
    occ = read_map(path)
    endpoints: dict[str, object]
    if start is not None and goal is not None:
        endpoints = {"method": "options"}
        note = f"start {start} and goal {goal} from the options"
    else:
        scen_path = scen_beside(path)
        scens = read_scen(scen_path) if scen_path is not None else []
        if scens:
            check_scenarios(occ, scens, scen_path)
            best = longest_scenario(scens)
            start, goal = best.start, best.goal
            endpoints = {"method": "scen", "scen": str(scen_path), "line": best.line, "bucket": best.bucket,
                         "optimal_length": best.optimal}
            note = f"start/goal from {scen_path.name} line {best.line} (longest, optimal {best.optimal:.2f})"
        else:
            start, goal = corner_endpoints(occ)
            endpoints = {"method": "corners"}
            why = f"{scen_path.name} has no problems" if scen_path is not None else "no .scen file beside the map"
            note = f"start/goal: free cells nearest the top-left and bottom-right corners in the largest connected region ({why})"
    endpoints.update(start=list(start), goal=list(goal))
    metadata = {
        "source": {"kind": "movingai", "path": str(path.resolve()), "file": path.name},
        "endpoints": endpoints,
        "attribution": ATTRIBUTION,
    }
    stem = path.name[:-4] if path.name.lower().endswith(".map") else path.stem
    world = World(occ, start, goal, cell_size=cell_size, altitude=altitude, name=stem or path.name, metadata=metadata)
    return Resolved(world, note)


def resolve_map_spec(kind: str, pos: list[str], kw: dict[str, str]) -> Resolved:
    """Shared option handling of ``movingai:PATH.map`` and ``file:PATH.map``."""
    reject_unknown(kind, kw, {"start", "goal", "cell", "alt"})
    if len(pos) != 1:
        raise ParameterError(f"{kind}: expected exactly one map path, got {len(pos)}: {', '.join(pos) or 'none'}")
    start = parse_cell("start", kw["start"]) if "start" in kw else None
    goal = parse_cell("goal", kw["goal"]) if "goal" in kw else None
    cell = parse_float("cell", kw["cell"], min_value=0.0, open_min=True) if "cell" in kw else 1.0
    alt = parse_float("alt", kw["alt"]) if "alt" in kw else 20.0
    return movingai_world(_locate_map(pos[0]), start, goal, cell, alt)


def _family(pos: list[str], kw: dict[str, str]) -> Resolved:
    return resolve_map_spec("movingai", pos, kw)


register_family(
    "movingai", _family,
    "a MovingAI .map file: movingai:PATH.map[,start=R:C,goal=R:C][,cell=METRES][,alt=METRES]; "
    "endpoints from the options, else the longest problem of PATH.map.scen / PATH.scen, else the corners",
)
