"""DAQ file reader: scans of the sensor assembly in volts (README section 1).

Text: one scan a line, numbers separated by blanks, tabs, commas or semicolons (mixed
allowed), '.' decimal point; '#' or '%' start a comment (whole line or rest of line); blank
lines are ignored. Binary: little-endian float32/float64, channels interleaved, no header.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError
from fusion.io._common import PathLike, decode_text, display, parse_table, read_bytes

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


@dataclass(frozen=True)
class DaqRecord:
    """Scans in volts: ``volts[i, k]`` is scan i of channel ``channels[k]``."""

    volts: npt.NDArray[np.float64]
    channels: tuple[str, ...]

    @property
    def n_scans(self) -> int:
        return int(self.volts.shape[0])

    def channel(self, name: str) -> npt.NDArray[np.float64]:
        try:
            k = self.channels.index(name)
        except ValueError:
            raise KeyError(f"no DAQ channel {name!r}; channels are {self.channels}") from None
        return self.volts[:, k]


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
    return DaqRecord(volts=volts, channels=chans)
