"""DAQ file reader: scans of the sensor assembly in volts (docs/formats.md).

Text: one scan a line, numbers separated by blanks, tabs, commas or semicolons (mixed
allowed), '.' decimal point; '#' or '%' start a comment (whole line or rest of line); blank
lines are ignored. Binary: little-endian float32/float64, channels interleaved, no header.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError
from fusion.io._common import (
    PathLike,
    blank_comments,
    decode_text,
    display,
    parse_table,
    read_bytes,
)

STANDARD_CHANNELS: tuple[str, ...] = (
    "acc_x",
    "acc_y",
    "acc_z",
    "gyro_x",
    "gyro_y",
    "gyro_z",
    "temperature",
    "time_reference",
)
REQUIRED_CHANNELS: tuple[str, ...] = (
    "acc_x",
    "acc_y",
    "acc_z",
    "gyro_z",
    "temperature",
    "time_reference",
)
DAQ_ENCODINGS: tuple[str, ...] = ("text", "float32", "float64")


DAQ_RANGE_V: tuple[float, float] = (-10.0, 10.0)  # the paper's DAQ: 16 bit over +-10 V


@dataclass(frozen=True)
class DaqRecord:
    """Scans in volts: ``volts[i, k]`` is scan i of channel ``channels[k]``.

    ``where(i)`` / ``scan_name(i)`` locate scan i for an error: its 1-based line in a text
    file (found again in ``path`` only when asked: errors are rare, reads are not), or its
    0-based index and byte offset in a binary file.
    """

    volts: npt.NDArray[np.float64]
    channels: tuple[str, ...]
    encoding: str = "text"
    source: str = ""
    path: str | None = None

    def _line(self, scan: int) -> int | None:
        if self.encoding != "text" or self.path is None:
            return None
        try:
            text = decode_text(Path(self.path).read_bytes(), self.source)
        except (OSError, InputFormatError):  # pragma: no cover - read a moment ago
            return None
        lines = _scan_lines(text, self.n_scans, self.source)
        return int(lines[scan])

    @property
    def n_scans(self) -> int:
        return int(self.volts.shape[0])

    def channel(self, name: str) -> npt.NDArray[np.float64]:
        try:
            k = self.channels.index(name)
        except ValueError:
            raise KeyError(f"no DAQ channel {name!r}; channels are {self.channels}") from None
        return self.volts[:, k]

    def where(self, scan: int) -> dict[str, int | None]:
        """``InputFormatError`` location of a scan: {"line": n} (text) or {"epoch": i}."""
        line = self._line(scan)
        if line is not None:
            return {"line": line, "epoch": None}
        return {"line": None, "epoch": int(scan)}

    def scan_name(self, scan: int) -> str:
        """'line 2001' (text) or 'scan 2000 (0-based, byte offset 64000)' (binary)."""
        line = self._line(scan)
        if line is not None:
            return f"line {line}"
        item = 4 if self.encoding == "float32" else 8
        return (f"scan {scan} (0-based, byte offset {scan * item * len(self.channels)})")


def check_range(
    daq: DaqRecord, name: str, values: npt.NDArray[np.float64], lo: float, hi: float, *,
    channel: str, unit: str, what: str, key: str,
) -> None:
    """Refuse the first sample of ``values`` (one per scan) outside [lo, hi], naming the
    file, its line (or scan), the channel, the limit and where the limit is declared
    (``key``), with the count and the span of the samples outside."""
    bad = (values < lo) | (values > hi)
    if not np.any(bad):
        return
    idx = np.flatnonzero(bad)
    i = int(idx[0])
    more = (f"; {idx.size} samples outside, the last at {daq.scan_name(int(idx[-1]))}"
            if idx.size > 1 else "")
    raise InputFormatError(
        f"{channel} = {values[i]:g} {unit} is outside {what} [{lo:g}, {hi:g}] {unit} "
        f"({key}){more}",
        file=name, field=channel, **daq.where(i),
    )


def check_daq_range(daq: DaqRecord, range_v: tuple[float, float], name: str,
                    key: str = "run.json daq_range_v") -> None:
    """Every channel within the DAQ's input range: a value outside cannot have been converted
    (a DAQ clips at its range), so the file is not what the DAQ wrote (or the range is
    declared wrong): refused naming the line (or scan) and the channel."""
    lo, hi = range_v
    for k, ch in enumerate(daq.channels):
        check_range(daq, name, daq.volts[:, k], lo, hi, channel=ch, unit="V",
                    what="the DAQ's range", key=key)


def check_channels(channels: Sequence[str], name: str) -> tuple[str, ...]:
    """Validate a channel list (run.json ``daq_channels``); errors name ``name``."""
    if isinstance(channels, str) or not all(isinstance(c, str) and c for c in channels):
        raise InputFormatError(
            "must be a list of non-empty channel names", file=name, field="daq_channels"
        )
    chans = tuple(channels)
    dup = sorted({c for c in chans if chans.count(c) > 1})
    if dup:
        raise InputFormatError(
            f"channel names repeated: {', '.join(dup)}", file=name, field="daq_channels"
        )
    missing = [c for c in REQUIRED_CHANNELS if c not in chans]
    if missing:
        raise InputFormatError(
            f"required channels missing: {', '.join(missing)} "
            f"(need {', '.join(REQUIRED_CHANNELS)})",
            file=name,
            field="daq_channels",
        )
    return chans


def _read_binary(
    raw: bytes, encoding: str, chans: tuple[str, ...], name: str
) -> npt.NDArray[np.float64]:
    dtype = np.dtype("<f4") if encoding == "float32" else np.dtype("<f8")
    scan_bytes = dtype.itemsize * len(chans)
    head = raw[:4096]
    if head and all(32 <= b < 127 or b in (9, 10, 13) for b in head) and b"\n" in head:
        # printable ASCII with line ends: a text DAQ file declared as binary
        raise InputFormatError(
            f"looks like a text file (printable lines), but run.json says daq_encoding "
            f"{encoding!r}; set daq_encoding to \"text\"",
            file=name,
            field="daq_encoding",
        )
    if len(raw) % scan_bytes:
        raise InputFormatError(
            f"size {len(raw)} bytes is not a whole number of scans of {len(chans)} {encoding} "
            f"values ({scan_bytes} bytes): {len(raw) // scan_bytes} scans and "
            f"{len(raw) % scan_bytes} bytes left over; wrong daq_encoding or daq_channels?",
            file=name,
            field="daq_encoding",
        )
    volts = np.frombuffer(raw, dtype=dtype).reshape(-1, len(chans)).astype(np.float64)
    bad = ~np.isfinite(volts)
    if bad.any():
        scan, k = (int(v) for v in np.argwhere(bad)[0])
        raise InputFormatError(
            f"scan {scan} (0-based) channel {chans[k]}: value {volts[scan, k]} is not finite",
            file=name,
            epoch=scan,
            field=chans[k],
        )
    return volts


def read_daq(
    path: PathLike,
    *,
    encoding: str,
    channels: Sequence[str] = STANDARD_CHANNELS,
    display_name: str | None = None,
) -> DaqRecord:
    """Read a DAQ file (text, float32 or float64) into volts, one row a scan."""
    name = display(path, display_name)
    chans = check_channels(channels, name)
    if encoding not in DAQ_ENCODINGS:
        raise InputFormatError(
            f"unknown encoding {encoding!r}; expected one of {', '.join(DAQ_ENCODINGS)}",
            file=name,
            field="daq_encoding",
        )
    raw = read_bytes(path, name)
    if not raw:
        raise InputFormatError("empty file: no scans", file=name)
    if encoding == "text":
        text = decode_text(raw, name)
        volts = parse_table(text, name=name, field_names=chans, what="channels")
        if volts.shape[0] == 0:
            raise InputFormatError("no scans: only comments or blank lines", file=name)
    else:
        volts = _read_binary(raw, encoding, chans, name)
    volts.setflags(write=False)
    return DaqRecord(volts=volts, channels=chans, encoding=encoding, source=name,
                     path=os.fspath(path))


def _scan_lines(text: str, n_scans: int, name: str) -> npt.NDArray[np.int64]:
    """1-based line of each scan: the lines with data once comments are blanked."""
    body = blank_comments(text) if ("#" in text or "%" in text) else text
    lines = np.array([i + 1 for i, s in enumerate(body.split("\n")) if s.strip()],
                     dtype=np.int64)
    if lines.size != n_scans:  # pragma: no cover - parse_table reads exactly these lines
        raise InputFormatError(f"{n_scans} scans but {lines.size} data lines", file=name)
    return lines
