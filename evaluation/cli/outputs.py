"""Output locations, checked before any work starts.

A command that writes files (a report, an image, an export, a run folder) checks every output
location first, so a typo in ``-o`` costs one line and exit 2, not the result of a long run:
the location must not be a folder (for a file) or a file (for a folder), no path component may be
a regular file, the folders are created, and the location must be writable (probed by creating and
removing a file there). Where the committed ``reports/`` are not the target, reports go to
:data:`OUTPUT_DIR` (``trapbench-out/`` in the current folder), so a user's runs never overwrite the
reports tracked in the repository.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from worldgen.errors import ParameterError

#: Where ``trapbench run`` and ``trapbench report`` write a report by default.
OUTPUT_DIR = Path("trapbench-out")


def default_report_path(name: str) -> Path:
    """The default report path of experiment ``name``: ``trapbench-out/NAME.md``."""
    return OUTPUT_DIR / f"{name}.md"


def _file_component(path: Path) -> Path | None:
    """The first existing component of ``path`` (an ancestor) that is not a folder, if any."""
    for parent in reversed(path.parents):
        if parent.exists() and not parent.is_dir():
            return parent
    return None


def _make_folder(folder: Path, flag: str, shown: str) -> None:
    blocker = _file_component(folder / "x")
    if blocker is not None:
        raise ParameterError(f"{flag} {shown}: {blocker} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{flag} {shown}: cannot create the folder {folder}: {exc.strerror or exc}") from None


def _probe(folder: Path, flag: str, shown: str) -> None:
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".trapbench-probe-")
    except OSError as exc:
        raise ParameterError(f"{flag} {shown}: cannot write in {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path: str | os.PathLike[str], flag: str = "-o") -> Path:
    """Check that a file can be written at ``path`` (creating its folders); the path, or ParameterError."""
    p = Path(path)
    shown = str(path)
    if p.is_dir():
        raise ParameterError(f"{flag} {shown}: is a folder; give a file name")
    _make_folder(p.parent, flag, shown)
    if p.exists():
        if not os.access(p, os.W_OK):
            raise ParameterError(f"{flag} {shown}: the file is not writable")
    else:
        _probe(p.parent, flag, shown)
    return p


def check_output_dir(path: str | os.PathLike[str], flag: str = "-o") -> Path:
    """Check that ``path`` is (or can be made) a writable folder; the path, or ParameterError."""
    p = Path(path)
    shown = str(path)
    if p.exists() and not p.is_dir():
        raise ParameterError(f"{flag} {shown}: is a file, not a folder")
    _make_folder(p, flag, shown)
    _probe(p, flag, shown)
    return p
