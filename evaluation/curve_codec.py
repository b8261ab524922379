"""Lossless packing of a run's learning curves (named float arrays) into one compact blob.

The results store keeps one curve blob per run instead of one SQLite row per episode (schema 1
repeated a 16-character run key in each of 5.4 M rows). Every value must come back bit for bit,
so the codec only chooses, per column, the narrowest *exact* representation:

- missing values (NaN) become a packed bit mask, and are decoded as the canonical ``nan``
  (schema 1 stored them as NULL, so no NaN payload was ever kept);
- a column whose other values are all integers (success flags, step counts, traditional returns)
  is stored as unsigned integers of the smallest width after subtracting the minimum;
- other floats are stored as float32 when every value survives the round trip, else float64;
- each float column is stored either as its bit patterns or as the differences of consecutive bit
  patterns (smooth ε schedules), whichever compresses smaller;
- bytes are shuffled (byte plane by byte plane) before zlib, which groups the slowly varying high
  bytes of neighbouring values.

Blob layout (little endian): ``b"TBC1"``, ``u16`` column count, then per column: ``u16`` name
length, the UTF-8 name, ``u32`` length ``n``, ``u8`` kind (see ``_KIND_*``), ``u8`` item size,
``u8`` delta flag, ``i64`` offset (integer kind), ``u32`` mask length and the zlib-compressed
mask (empty when nothing is missing), ``u32`` payload length and the zlib-compressed payload.
"""
from __future__ import annotations

import struct
import zlib
from typing import Mapping

import numpy as np

from worldgen.errors import FileFormatError

MAGIC = b"TBC1"
_KIND_EMPTY, _KIND_INT, _KIND_F32, _KIND_F64 = 0, 1, 2, 3
_UINT = {1: np.uint8, 2: np.uint16, 4: np.uint32, 8: np.uint64}
_FLOAT_BITS = {4: np.uint32, 8: np.uint64}
_HEAD = struct.Struct("<IBBBqI")
_LEVEL = 9


def _shuffle(a: np.ndarray) -> bytes:
    """Byte planes of ``a`` (all first bytes, then all second bytes, ...)."""
    return np.ascontiguousarray(a.view(np.uint8).reshape(-1, a.itemsize).T).tobytes()


def _unshuffle(raw: bytes, dtype: type, n: int) -> np.ndarray:
    size = np.dtype(dtype).itemsize
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(size, n)
    return np.ascontiguousarray(planes.T).view(dtype).reshape(n)


def _integral(v: np.ndarray) -> bool:
    """All finite, whole, exactly representable as int64 and not negative zero."""
    return bool(v.size and np.all(np.isfinite(v)) and np.all(v == np.round(v)) and np.all(np.abs(v) < 2.0 ** 53)
                and not np.any((v == 0) & np.signbit(v)))


def _encode_column(values: np.ndarray) -> tuple[int, int, int, int, bytes, bytes]:
    """(kind, item size, delta flag, offset, mask bytes, payload bytes) of one column."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    missing = np.isnan(v)
    mask = zlib.compress(np.packbits(missing).tobytes(), _LEVEL) if missing.any() else b""
    v = v[~missing]
    if v.size == 0:
        return _KIND_EMPTY, 0, 0, 0, mask, b""
    if _integral(v):
        iv = v.astype(np.int64)
        lo = int(iv.min())
        span = int(iv.max()) - lo
        size = next(s for s in (1, 2, 4, 8) if span < 2 ** (8 * s))
        u = (iv - lo).astype(np.uint64).astype(_UINT[size])
        return _KIND_INT, size, 0, lo, mask, zlib.compress(_shuffle(u), _LEVEL)
    with np.errstate(over="ignore"):
        f32 = v.astype(np.float32)
    if np.array_equal(f32.astype(np.float64).view(np.uint64), v.view(np.uint64)):
        kind, size, bits = _KIND_F32, 4, f32.view(np.uint32)
    else:
        kind, size, bits = _KIND_F64, 8, v.view(np.uint64)
    plain = zlib.compress(_shuffle(bits), _LEVEL)
    delta = zlib.compress(_shuffle(np.diff(bits, prepend=bits.dtype.type(0))), _LEVEL)
    return (kind, size, 1, 0, mask, delta) if len(delta) < len(plain) else (kind, size, 0, 0, mask, plain)


def encode(curves: Mapping[str, np.ndarray]) -> bytes:
    """Pack named 1-D arrays (read as float64) into one blob; :func:`decode` returns them bit for bit."""
    out = [MAGIC, struct.pack("<H", len(curves))]
    for name, values in curves.items():
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        kind, size, delta, offset, mask, payload = _encode_column(v)
        raw = name.encode("utf-8")
        out += [struct.pack("<H", len(raw)), raw, _HEAD.pack(v.size, kind, size, delta, offset, len(mask)), mask,
                struct.pack("<I", len(payload)), payload]
    return b"".join(out)


def decode(blob: bytes) -> dict[str, np.ndarray]:
    """The named float64 arrays packed by :func:`encode` (NaN where a value was missing)."""
    try:
        if blob[:4] != MAGIC:
            raise ValueError("bad magic")
        (ncols,), pos = struct.unpack_from("<H", blob, 4), 6
        out: dict[str, np.ndarray] = {}
        for _ in range(ncols):
            (nlen,) = struct.unpack_from("<H", blob, pos)
            name = blob[pos + 2:pos + 2 + nlen].decode("utf-8")
            pos += 2 + nlen
            n, kind, size, delta, offset, mlen = _HEAD.unpack_from(blob, pos)
            pos += _HEAD.size
            missing = (np.unpackbits(np.frombuffer(zlib.decompress(blob[pos:pos + mlen]), np.uint8))[:n].astype(bool)
                       if mlen else np.zeros(n, dtype=bool))
            pos += mlen
            (plen,) = struct.unpack_from("<I", blob, pos)
            payload = zlib.decompress(blob[pos + 4:pos + 4 + plen]) if plen else b""
            pos += 4 + plen
            present = int(n - missing.sum())
            col = np.full(n, np.nan)
            if kind == _KIND_INT:
                col[~missing] = _unshuffle(payload, _UINT[size], present).astype(np.int64) + offset
            elif kind in (_KIND_F32, _KIND_F64):
                bits = _unshuffle(payload, _FLOAT_BITS[size], present)
                if delta:
                    bits = np.cumsum(bits, dtype=bits.dtype)
                col[~missing] = bits.view(np.float32 if kind == _KIND_F32 else np.float64)
            elif kind != _KIND_EMPTY:
                raise ValueError(f"unknown column kind {kind}")
            out[name] = col
        if pos != len(blob):
            raise ValueError("trailing bytes")
        return out
    except (ValueError, struct.error, zlib.error, IndexError) as exc:
        raise FileFormatError(None, None, f"corrupt learning-curve blob: {exc}") from None
