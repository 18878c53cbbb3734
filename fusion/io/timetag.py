"""RTKLIB stream time-tag (``.tag``) reader (docs/real-data.md).

Layout (little-endian): a 60-byte ASCII header ``TIMETAG RTKLIB <version>`` zero padded,
uint32 ``tick_f`` (the logger's millisecond tick at the start), uint32 start time (Unix
seconds read on the GPS time scale), float64 fraction of a second, then records of
(uint32 ms since the log start, uint32 bytes of the log written by then).

The version after ``TIMETAG RTKLIB`` names the build that wrote the file (``demo5``, ``EX``
of RTKLIB-EX, ``2.4.3 b34``, ...); the layout is the same for all of them, so any version is
read alike and kept in ``TimeTag.header`` / ``TimeTag.version``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError
from fusion.io._common import PathLike, display, read_bytes

HEADER_TEXT_BYTES = 60
HEADER_BYTES = HEADER_TEXT_BYTES + 4 + 4 + 8
RECORD_BYTES = 8
MAGIC = b"TIMETAG RTKLIB"
UNIX_AT_GPS_EPOCH_S = 315_964_800  # 1980-01-06T00:00:00 in Unix seconds
_RECORD = np.dtype([("tick_ms", "<u4"), ("byte_offset", "<u4")])


@dataclass(frozen=True)
class TimeTag:
    """Time tags of a logged stream: when (``tick_ms`` after the start) the log held
    ``byte_offset`` bytes. ``start_t_gps_s`` is the GPS time of tick 0."""

    start_t_gps_s: float
    tick_f: int
    tick_ms: npt.NDArray[np.uint32]
    byte_offset: npt.NDArray[np.uint64]
    header: str = ""

    @property
    def version(self) -> str:
        """The RTKLIB build named in the header (``demo5``, ``EX``, ...)."""
        return self.header[len(MAGIC):].strip()

    @property
    def t_gps_s(self) -> npt.NDArray[np.float64]:
        """GPS time of every record."""
        return self.start_t_gps_s + self.tick_ms.astype(np.float64) * 1e-3


def read_timetag(path: PathLike, display_name: str | None = None) -> TimeTag:
    name = display(path, display_name)
    raw = read_bytes(path, name)
    if len(raw) < HEADER_BYTES:
        raise InputFormatError(
            f"{len(raw)} bytes: shorter than the {HEADER_BYTES}-byte time-tag header",
            file=name,
            field="header",
        )
    if not raw.startswith(MAGIC):
        raise InputFormatError(
            f"not an RTKLIB time-tag file: header starts {raw[:16]!r}, expected {MAGIC!r}",
            file=name,
            field="header",
        )
    header = raw[:HEADER_TEXT_BYTES].split(b"\x00", 1)[0].decode("ascii", "replace")
    tick_f, start_unix = np.frombuffer(raw, "<u4", 2, HEADER_TEXT_BYTES)
    (fraction,) = np.frombuffer(raw, "<f8", 1, HEADER_TEXT_BYTES + 8)
    if not (np.isfinite(fraction) and 0.0 <= fraction < 1.0):
        raise InputFormatError(
            f"fraction of second {fraction} outside [0, 1)", file=name, field="start time"
        )
    if int(start_unix) < UNIX_AT_GPS_EPOCH_S:
        raise InputFormatError(
            f"start time {int(start_unix)} (Unix s) is before the GPS epoch",
            file=name,
            field="start time",
        )
    body = len(raw) - HEADER_BYTES
    if body % RECORD_BYTES:
        raise InputFormatError(
            f"{body} bytes after the header: not a whole number of {RECORD_BYTES}-byte records "
            f"(truncated after record {body // RECORD_BYTES - 1})",
            file=name,
            epoch=body // RECORD_BYTES,
            field="record",
        )
    records = np.frombuffer(raw, _RECORD, offset=HEADER_BYTES)
    tick_ms = records["tick_ms"].copy()
    byte_offset = records["byte_offset"].astype(np.uint64)
    for arr, what in ((tick_ms, "tick_ms"), (byte_offset, "byte_offset")):
        back = np.flatnonzero(np.diff(arr.astype(np.int64)) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise InputFormatError(
                f"record {i}: {what} {int(arr[i])} is less than the previous {int(arr[i - 1])}",
                file=name,
                epoch=i,
                field=what,
            )
        arr.setflags(write=False)
    return TimeTag(
        start_t_gps_s=float(int(start_unix) - UNIX_AT_GPS_EPOCH_S) + float(fraction),
        tick_f=int(tick_f),
        tick_ms=tick_ms,
        byte_offset=byte_offset,
        header=header,
    )
