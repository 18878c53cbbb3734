"""A decimated window of a Parquet series table, as JSON or as a compact binary body.

The columns are read once per table file and kept in a small byte-bounded cache (result and
processed tables are written once, atomically, so a file's path, size and mtime name its
content); a request reads only the columns it names, cuts the time window and keeps each
bucket's minimum and maximum per column (``backend.decimate``).

Binary body (``SERIES_MEDIA_TYPE``, chosen by the request's Accept header)::

    uint32 LE   header length H
    H bytes     UTF-8 JSON header: {"n": rows, "n_total": rows in the window,
                "decimated": bool, "columns": [{"name": ..., "dtype": "f8" | "f4"}, ...]}
    padding     zero bytes up to a multiple of 8 from the start
    columns     one after another in header order, little-endian; t_gps_s as float64 (GPS
                seconds need more than float32's 24 bits), the other columns as float32;
                a missing value is NaN (JSON: null)

Batch body (``SERIES_BATCH_MEDIA_TYPE``: several windows of one solution in one response)::

    uint32 LE   item count K
    uint32 LE   0
    K times:    uint32 LE length L of the item's series body, uint32 LE 0, the L bytes of the
                body (as above), zero padding up to a multiple of 8

so every item starts at a multiple of 8 bytes from the start of the response, and its float
columns can be read in place.
"""

from __future__ import annotations

import json
import struct
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
from numpy.typing import NDArray

from backend.decimate import minmax_indices, window
from backend.errors import AppError

T = "t_gps_s"
SERIES_MEDIA_TYPE = "application/vnd.fieldrun.series"
SERIES_BATCH_MEDIA_TYPE = "application/vnd.fieldrun.series-batch"
CACHE_BYTES = 96 * 1024 * 1024


@dataclass
class SeriesWindow:
    t_gps_s: NDArray[np.float64]
    fields: dict[str, NDArray[np.float64]]
    n_total: int
    decimated: bool


class _ColumnCache:
    """Decoded float64 columns of table files, least recently used dropped beyond max_bytes."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._d: OrderedDict[tuple[str, int, int, str], NDArray[np.float64]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def columns(self, path: Path, names: list[str]) -> dict[str, NDArray[np.float64]]:
        st = path.stat()
        base = (str(path), st.st_mtime_ns, st.st_size)
        out: dict[str, NDArray[np.float64]] = {}
        with self._lock:
            for n in names:
                a = self._d.get((*base, n))
                if a is not None:
                    self._d.move_to_end((*base, n))
                    out[n] = a
        missing = [n for n in names if n not in out]
        if missing:
            tbl = pq.read_table(path, columns=missing)
            with self._lock:
                for n in missing:
                    a = np.ascontiguousarray(
                        tbl.column(n).to_numpy(zero_copy_only=False), dtype=np.float64)
                    a.setflags(write=False)
                    out[n] = a
                    key = (*base, n)
                    if key not in self._d:
                        self._d[key] = a
                        self._bytes += a.nbytes
                while self._bytes > self.max_bytes and len(self._d) > 1:
                    _, old = self._d.popitem(last=False)
                    self._bytes -= old.nbytes
        return out

    def clear(self) -> None:
        with self._lock:
            self._d.clear()
            self._bytes = 0


CACHE = _ColumnCache(CACHE_BYTES)


def table_columns(path: Path) -> list[str]:
    return list(pq.read_schema(path).names)


def series_window(path: Path, fields: list[str] | None, t0: float | None, t1: float | None,
                  max_points: int) -> SeriesWindow:
    """The named columns (all without ``fields``) of the rows t0 <= t_gps_s <= t1, decimated
    to at most ``max_points`` rows; 422 naming an unknown column."""
    names = table_columns(path)
    if fields:
        unknown = [f for f in fields if f not in names]
        if unknown:
            raise AppError(422, "validation_error",
                           f"fields: unknown column {unknown[0]!r} (available: "
                           f"{', '.join(n for n in names if n != T)})",
                           [{"field": "fields", "message": f"unknown column {u!r}"}
                            for u in unknown])
        cols = list(dict.fromkeys(f for f in fields if f != T))
    else:
        cols = [n for n in names if n != T]
    got = CACHE.columns(path, [T, *cols])
    t = got[T]
    sl = window(t, t0, t1)
    data = {c: got[c][sl] for c in cols}
    t = t[sl]
    idx = minmax_indices(list(data.values()) or [t], max_points)
    return SeriesWindow(t[idx], {c: v[idx] for c, v in data.items()}, len(t), len(idx) < len(t))


def to_json(w: SeriesWindow) -> dict[str, Any]:
    """The API's Series object (null for NaN)."""
    return {T: _list(w.t_gps_s), "fields": {c: _list(v) for c, v in w.fields.items()},
            "n_total": w.n_total, "decimated": w.decimated}


def _list(a: NDArray[np.float64]) -> list[float | None]:
    out: list[float | None] = a.tolist()
    if not np.isfinite(a).all():
        for i in np.flatnonzero(~np.isfinite(a)):
            out[i] = None
    return out


def to_binary(w: SeriesWindow) -> bytes:
    """The binary body described in the module docstring."""
    cols: list[tuple[str, str, NDArray[Any]]] = [(T, "f8", w.t_gps_s.astype("<f8"))]
    cols += [(c, "f4", np.where(np.isfinite(v), v, np.nan).astype("<f4"))
             for c, v in w.fields.items()]
    header = json.dumps({"n": len(w.t_gps_s), "n_total": w.n_total, "decimated": w.decimated,
                         "columns": [{"name": n, "dtype": d} for n, d, _ in cols]},
                        separators=(",", ":")).encode()
    pad = (-(4 + len(header))) % 8
    parts = [struct.pack("<I", len(header)), header, b"\0" * pad]
    parts += [a.tobytes() for _, _, a in cols]
    return b"".join(parts)


def from_binary(body: bytes) -> SeriesWindow:
    """Decode a binary body (for Python clients and the tests)."""
    if len(body) < 4:
        raise ValueError("series body shorter than its header length")
    (hlen,) = struct.unpack_from("<I", body, 0)
    header = json.loads(body[4:4 + hlen])
    off = 4 + hlen + (-(4 + hlen)) % 8
    n = int(header["n"])
    arrays: dict[str, NDArray[np.float64]] = {}
    for c in header["columns"]:
        dt = np.dtype("<" + c["dtype"])
        arrays[c["name"]] = np.frombuffer(body, dtype=dt, count=n, offset=off).astype(np.float64)
        off += n * dt.itemsize
    if off != len(body):
        raise ValueError(f"series body has {len(body) - off} bytes after its columns")
    t = arrays.pop(T)
    return SeriesWindow(t, arrays, int(header["n_total"]), bool(header["decimated"]))


def to_binary_batch(windows: list[SeriesWindow]) -> bytes:
    """The batch body described in the module docstring."""
    parts = [struct.pack("<II", len(windows), 0)]
    for w in windows:
        body = to_binary(w)
        parts += [struct.pack("<II", len(body), 0), body, b"\0" * ((-len(body)) % 8)]
    return b"".join(parts)


def from_binary_batch(body: bytes) -> list[SeriesWindow]:
    """Decode a batch body (for Python clients and the tests)."""
    if len(body) < 8:
        raise ValueError("series batch body shorter than its item count")
    (k,) = struct.unpack_from("<I", body, 0)
    off, out = 8, []
    for i in range(k):
        if off + 8 > len(body):
            raise ValueError(f"series batch body ends before item {i}")
        (n,) = struct.unpack_from("<I", body, off)
        off += 8
        out.append(from_binary(body[off:off + n]))
        off += n + (-n) % 8
    if off != len(body):
        raise ValueError(f"series batch body has {len(body) - off} bytes after its items")
    return out


def wants_binary(accept: str | None, media_type: str = SERIES_MEDIA_TYPE) -> bool:
    """True when the Accept header names ``media_type`` (the binary series type by default)
    without q=0."""
    if not accept:
        return False
    for part in accept.split(","):
        media, *params = (p.strip() for p in part.split(";"))
        if media.lower() == media_type:
            return not any(p.replace(" ", "") in ("q=0", "q=0.0") for p in params)
    return False
