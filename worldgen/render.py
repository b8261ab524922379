"""Render a world, optionally with paths, to an RGB image / PNG in the paper's colours.

Black obstacles, white free cells, red start, blue goal (:mod:`worldgen.style`, shared by every
figure); paths in yellow, blue, then other distinct colours; green where two or more paths share
cells (paper Fig. 13). The legend names start and goal beside the paths. On small scales start
and goal are discs wider than a cell; when one would cross the map's edge the map gets a light
grey margin of the disc's radius, so no marker is ever clipped. Cell paths are
``(row, col)`` integer sequences; continuous trajectories are ``(K, 2)`` float arrays of
``(x, y)`` metres in the continuous frame (DESIGN.md) and are drawn as polylines.

Legibility: the scale (pixels per cell) defaults to ``768 // max(rows, cols)`` clipped to
[1, 32], so a 20×20 world gets 32 px cells with thin grid lines and ``SP``/``EP`` labels, a
1024×1024 world 1 px cells with no grid lines; paths, start and goal are thickened on small
scales so they stay visible. Text (title, legend, attribution) is drawn with OpenCV's Hershey
font, which is ASCII only: ``©`` is written ``(c)`` (so the OpenStreetMap attribution reads
"(c) OpenStreetMap contributors") and other non-ASCII characters become ``?``.

Layout of the returned image: an optional title strip on top, the map (rows × scale by
cols × scale pixels), and an optional footer strip below holding the legend (when paths are
drawn and ``legend`` is not False) and the attribution (``attribution`` or
``world.metadata["attribution"]``), right-aligned and wrapped to the image width.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .errors import ParameterError
from .style import GOAL, GOAL_LABEL, PATH_COLOURS, RGB, START, START_LABEL
from .world import World

FREE: RGB = (255, 255, 255)
OBSTACLE: RGB = (0, 0, 0)
#: Margin colour around a map padded so that an end-point marker on its edge is not clipped.
MARGIN: RGB = (235, 235, 235)
OVERLAP: RGB = (0, 170, 0)
GRID: RGB = (200, 200, 200)
GRID_ON_OBSTACLE: RGB = (70, 70, 70)
MAX_SCALE = 32
TARGET_PX = 768


def default_scale(shape: tuple[int, int]) -> int:
    """Pixels per cell used when ``scale`` is None."""
    return int(np.clip(TARGET_PX // max(shape), 1, MAX_SCALE))


def ascii_text(text: str) -> str:
    """Text the Hershey font can draw: © → (c), other non-ASCII → ?."""
    return "".join(ch if 32 <= ord(ch) < 127 else "(c)" if ch == "\u00a9" else "?" for ch in text.replace("\n", " "))


def _is_continuous(p: np.ndarray, continuous: bool | None) -> bool:
    if continuous is not None:
        return continuous
    return not np.issubdtype(p.dtype, np.integer)


def _cell_mask(shape: tuple[int, int], cells: np.ndarray, what: str) -> np.ndarray:
    h, w = shape
    if cells.size and ((cells[:, 0] < 0).any() or (cells[:, 0] >= h).any() or (cells[:, 1] < 0).any()
                       or (cells[:, 1] >= w).any()):
        raise ParameterError(f"{what}: a cell lies outside the {h}x{w} grid")
    m = np.zeros(shape, dtype=bool)
    m[cells[:, 0], cells[:, 1]] = True
    return m


def _upscale(a: np.ndarray, s: int) -> np.ndarray:
    return a if s == 1 else np.repeat(np.repeat(a, s, axis=0), s, axis=1)


def _disc(radius: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def _font_scale(width_px: int) -> float:
    return float(np.clip(width_px / 1400.0, 0.35, 0.7))


def _text_strip(width: int, height: int) -> np.ndarray:
    return np.full((height, width, 3), 255, dtype=np.uint8)


def _wrap(text: str, fs: float, width: int) -> list[str]:
    """Split ``text`` at spaces into lines no wider than ``width`` pixels (a longer word stays whole)."""
    lines: list[str] = []
    for word in text.split():
        trial = f"{lines[-1]} {word}" if lines else word
        if lines and cv2.getTextSize(trial, cv2.FONT_HERSHEY_SIMPLEX, fs, 1)[0][0] <= width:
            lines[-1] = trial
        else:
            lines.append(word)
    return lines


def _put(img: np.ndarray, text: str, org: tuple[int, int], fs: float, colour: RGB = (0, 0, 0)) -> None:
    cv2.putText(img, ascii_text(text), org, cv2.FONT_HERSHEY_SIMPLEX, fs, colour, 1, cv2.LINE_AA)


def render_world(world: World, path: str | os.PathLike[str] | None = None,
                 paths: Sequence[np.ndarray | Sequence[tuple[int, int]]] = (), labels: Sequence[str] | None = None,
                 scale: int | None = None, title: str | None = None, attribution: str | None = None, *,
                 continuous: bool | None = None, legend: bool | None = None, grid: bool | None = None) -> np.ndarray:
    """Draw ``world`` with ``paths``; return the RGB uint8 image and write it as PNG to ``path`` if given.

    ``continuous`` forces how paths are read (None: float arrays are (x, y) metres, integer ones
    (row, col) cells); ``legend`` (None: when there are paths) adds a footer with one swatch per
    path; ``grid`` (None: when a cell is at least 8 px) draws cell lines. ``labels`` names the
    paths in the legend (default "path 1", "path 2", ...).
    """
    h, w = world.shape
    s = default_scale(world.shape) if scale is None else int(scale)
    if s < 1 or s > 256:
        raise ParameterError(f"render scale={scale}: must be between 1 and 256 pixels per cell")
    if labels is not None and len(labels) != len(paths):
        raise ParameterError(f"render: {len(labels)} labels for {len(paths)} paths")
    H, W = h * s, w * s

    base = np.where(world.occ[..., None], np.array(OBSTACLE, np.uint8), np.array(FREE, np.uint8))
    img = np.ascontiguousarray(_upscale(base.astype(np.uint8), s))
    draw_grid = s >= 8 if grid is None else grid
    if draw_grid and s >= 2:
        occ_px = _upscale(world.occ, s)
        lines = np.zeros((H, W), dtype=bool)
        lines[::s, :] = True
        lines[:, ::s] = True
        img[lines & ~occ_px] = GRID
        img[lines & occ_px] = GRID_ON_OBSTACLE

    # Paths: one pixel mask per path, painted in order; pixels under two or more paths are green.
    thick = max(1, int(round(max(H, W) / 250)))  # visible stroke on large maps
    masks: list[np.ndarray] = []
    cell_px = np.zeros((H, W), dtype=bool)  # pixels of cell paths (grid lines are redrawn over them)
    for i, p in enumerate(paths):
        arr = np.asarray(p)
        if arr.size == 0:
            masks.append(np.zeros((H, W), dtype=bool))
            continue
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ParameterError(f"render: path {i + 1} must be a (K, 2) array, got shape {arr.shape}")
        if _is_continuous(arr, continuous):
            if not np.isfinite(arr).all():
                raise ParameterError(f"render: trajectory {i + 1} has non-finite points")
            pts = np.round(arr / world.cell_size * s * 4).astype(np.int64)  # 2 fractional bits
            m8 = np.zeros((H, W), dtype=np.uint8)
            lw = max(2, s // 4, thick)
            cv2.polylines(m8, [pts.reshape(-1, 1, 2).astype(np.int32)], False, 1, lw, cv2.LINE_8, shift=2)
            if len(pts) == 1:
                cv2.circle(m8, tuple(int(v) for v in pts[0]), lw * 4, 1, -1, cv2.LINE_8, shift=2)
            masks.append(m8.astype(bool))
        else:
            cells = arr.astype(np.int64)
            m = _upscale(_cell_mask(world.shape, cells, f"render: path {i + 1}"), s)
            if s < 4 and thick > 1:
                m = cv2.dilate(m.astype(np.uint8), _disc(thick)).astype(bool)
            masks.append(m)
            cell_px |= m
    if masks:
        count = np.zeros((H, W), dtype=np.uint8)
        for i, m in enumerate(masks):
            img[m] = PATH_COLOURS[i % len(PATH_COLOURS)]
            count += m
        img[count >= 2] = OVERLAP
        if draw_grid and s >= 2:  # keep the cell lines visible over painted cells
            lines = np.zeros((H, W), dtype=bool)
            lines[::s, :] = True
            lines[:, ::s] = True
            img[lines & cell_px] = GRID

    # Start and goal: the whole cell on readable scales, a disc on small ones (padded, never clipped).
    ends = ((world.start, START, "SP"), (world.goal, GOAL, "EP"))
    if s >= 6:
        for (r, c), colour, text in ends:
            img[r * s + 1:(r + 1) * s, c * s + 1:(c + 1) * s] = colour
            if s >= 20:
                fs = s / 60.0
                (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, fs, 1)
                _put(img, text, (c * s + (s - tw) // 2, r * s + (s + th) // 2), fs, (255, 255, 255))
    else:
        radius = max(3, thick * 2, int(round(max(H, W) / 120)))
        centres = [(c * s + s // 2, r * s + s // 2) for (r, c), _, _ in ends]
        pad = radius + 1 if any(x < radius or y < radius or x + radius >= W or y + radius >= H
                                for x, y in centres) else 0
        if pad:
            img = np.ascontiguousarray(np.pad(img, ((pad, pad), (pad, pad), (0, 0)), mode="constant"))
            img[:pad], img[-pad:], img[:, :pad], img[:, -pad:] = MARGIN, MARGIN, MARGIN, MARGIN
            H, W = img.shape[:2]
        for (x, y), (_, colour, _) in zip(centres, ends):
            cv2.circle(img, (x + pad, y + pad), radius, colour, -1, cv2.LINE_AA)
            cv2.circle(img, (x + pad, y + pad), radius, (255, 255, 255), 1, cv2.LINE_AA)

    # Title strip and footer (legend, attribution).
    fs = _font_scale(W)
    line_h = int(round(28 * fs / 0.5))
    parts = [img]
    if title:
        strip = _text_strip(W, line_h + 8)
        _put(strip, title, (6, line_h), fs)
        parts.insert(0, strip)
    attr = attribution if attribution is not None else world.metadata.get("attribution")
    show_legend = bool(paths) if legend is None else (legend and bool(paths))
    if show_legend or attr:
        entries: list[tuple[RGB, str]] = []
        if show_legend:
            names = list(labels) if labels is not None else [f"path {i + 1}" for i in range(len(paths))]
            entries = [(START, START_LABEL), (GOAL, GOAL_LABEL)]
            entries += [(PATH_COLOURS[i % len(PATH_COLOURS)], n) for i, n in enumerate(names)]
            if len(paths) > 1:
                entries.append((OVERLAP, "overlap"))
        rows: list[list[tuple[RGB, str]]] = [[]]
        x = 6
        sw = max(10, line_h // 2)
        for colour, name in entries:  # wrap legend entries to the image width
            (tw, _), _ = cv2.getTextSize(ascii_text(name), cv2.FONT_HERSHEY_SIMPLEX, fs, 1)
            need = sw + 6 + tw + 14
            if rows[-1] and x + need > W:
                rows.append([])
                x = 6
            rows[-1].append((colour, name))
            x += need
        n_rows = max(1, len(rows)) if entries else 0
        afs = fs * 0.8
        attr_lines = _wrap(ascii_text(attr), afs, W - 12) if attr else []
        attr_h = int(round(line_h * 0.8))
        footer = _text_strip(W, n_rows * (line_h + 4) + len(attr_lines) * (attr_h + 4) + 6)
        y = line_h if entries else attr_h
        for row in rows if entries else []:
            x = 6
            for colour, name in row:
                cv2.rectangle(footer, (x, y - sw), (x + sw, y), colour, -1)
                cv2.rectangle(footer, (x, y - sw), (x + sw, y), (0, 0, 0), 1)
                _put(footer, name, (x + sw + 6, y), fs)
                (tw, _), _ = cv2.getTextSize(ascii_text(name), cv2.FONT_HERSHEY_SIMPLEX, fs, 1)
                x += sw + 6 + tw + 14
            y += line_h + 4
        if entries:
            y += attr_h - line_h  # the attribution's lines are shorter
        for text in attr_lines:
            (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, afs, 1)
            _put(footer, text, (max(2, W - tw - 6), y), afs, (60, 60, 60))
            y += attr_h + 4
        parts.append(footer)
    out = np.ascontiguousarray(np.concatenate(parts, axis=0)) if len(parts) > 1 else img

    if path is not None:
        write_png(out, path)
    return out


def write_png(img: np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write an RGB uint8 image as PNG (creating parent folders); raises ParameterError if it cannot."""
    p = Path(path)
    if p.suffix.lower() != ".png":
        raise ParameterError(f"{p}: the image file name must end in .png")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{p}: cannot create the folder {p.parent}: {exc.strerror or exc}") from None
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ParameterError(f"{p}: OpenCV could not encode the image")
    try:
        p.write_bytes(buf.tobytes())
    except OSError as exc:
        raise ParameterError(f"{p}: cannot write: {exc.strerror or exc}") from None
    return p
