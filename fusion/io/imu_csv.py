"""Timestamped IMU logs in physical units (README section 6), e.g. ``imu_1934.csv``.

The columns are declared by the caller (0-based indices): ``tick_ms`` or ``time_s``, and
``ax ay az`` (g or m/s^2), ``gx gy gz`` (deg/s or rad/s) on the IMU's own axes. The
rotation to the body frame and the time base are applied later, not here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError
from fusion.io._common import (
    PathLike,
    _fast_table,
    blank_comments,
    decode_text,
    display,
    read_bytes,
    scan_table,
)

F64 = npt.NDArray[np.float64]
COLUMN_KEYS = ("tick_ms", "time_s", "ax", "ay", "az", "gx", "gy", "gz")
_AXES = ("ax", "ay", "az", "gx", "gy", "gz")


@dataclass(frozen=True)
class ImuLog:
    """IMU samples on its own axes: ``f_imu_m_s2`` specific force, ``omega_imu_rad_s`` rate.

    ``line_end_offsets[i]`` is the byte offset just past the line end of sample i in the file
    (what a time tag's byte count must reach for the line to have been logged completely).
    """

    tick_ms: F64 | None
    time_s: F64 | None
    f_imu_m_s2: F64
    omega_imu_rad_s: F64
    line_end_offsets: npt.NDArray[np.int64]
    line: npt.NDArray[np.int64]
    source: str = ""

    @property
    def n_samples(self) -> int:
        return int(self.f_imu_m_s2.shape[0])


def _check_args(columns: dict[str, int], acc_unit: str, gyro_unit: str, name: str) -> None:
    unknown = [k for k in columns if k not in COLUMN_KEYS]
    if unknown:
        raise InputFormatError(
            f"unknown column key {unknown[0]!r}; allowed: {', '.join(COLUMN_KEYS)}",
            file=name,
            field="columns",
        )
    missing = [k for k in _AXES if k not in columns]
    if missing or not ("tick_ms" in columns or "time_s" in columns):
        what = ", ".join(missing) if missing else "tick_ms or time_s"
        raise InputFormatError(f"columns not declared: {what}", file=name, field="columns")
    idx = list(columns.values())
    if any(isinstance(i, bool) or not isinstance(i, int) or i < 0 for i in idx):
        raise InputFormatError("column indices must be integers >= 0", file=name, field="columns")
    if len(set(idx)) != len(idx):
        raise InputFormatError("two keys share a column index", file=name, field="columns")
    if acc_unit not in ("g", "m_s2"):
        raise InputFormatError(
            f"acc_unit {acc_unit!r} not 'g' or 'm_s2'", file=name, field="acc_unit"
        )
    if gyro_unit not in ("deg_s", "rad_s"):
        raise InputFormatError(
            f"gyro_unit {gyro_unit!r} not 'deg_s' or 'rad_s'", file=name, field="gyro_unit"
        )


def _sniff(line: str) -> str | None:
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return None


def read_imu_csv(
    path: PathLike,
    *,
    columns: dict[str, int],
    acc_unit: str = "g",
    gyro_unit: str = "deg_s",
    delimiter: str | None = None,
    has_header: bool = False,
    g_m_s2: float = 9.80665,
    display_name: str | None = None,
) -> ImuLog:
    """Read a CSV IMU log; every line must have the same number of fields."""
    name = display(path, display_name)
    _check_args(columns, acc_unit, gyro_unit, name)
    raw = read_bytes(path, name)
    text = decode_text(raw, name)
    body = blank_comments(text) if ("#" in text or "%" in text) else text
    rows = body.split("\n")
    data_idx = [i for i, s in enumerate(rows) if s.strip()]
    if has_header and data_idx:
        rows[data_idx[0]] = ""
        data_idx = data_idx[1:]
    if not data_idx:
        raise InputFormatError("no data lines", file=name)
    first = rows[data_idx[0]]
    sep = delimiter if delimiter is not None else _sniff(first)
    n_fields = len(first.split(sep) if sep is not None else first.split())
    need = max(columns.values()) + 1
    if n_fields < need:
        raise InputFormatError(
            f"{n_fields} fields, but column index {need - 1} is declared",
            file=name,
            line=data_idx[0] + 1,
            field="columns",
        )
    by_index = {i: k for k, i in columns.items()}
    field_names = [by_index.get(i, f"column {i + 1}") for i in range(n_fields)]
    body = "\n".join(rows)
    values = None
    if sep is not None and sep != " ":
        values = _fast_table(body, sep if sep != "\t" else "\t")
    elif sep is None:
        values = _fast_table(body, r"\s+")
    if values is None or values.shape != (len(data_idx), n_fields):
        values, _ = scan_table(
            body, name=name, field_names=field_names, splitter=sep, what="fields"
        )
    return _build(values, columns, acc_unit, gyro_unit, g_m_s2, raw, text, data_idx, name)


def _line_end_offsets(raw: bytes, data_idx: list[int]) -> npt.NDArray[np.int64]:
    """Byte offset just past each data line's end (after '\\n', or the file end)."""
    nl = np.flatnonzero(np.frombuffer(raw, np.uint8) == 0x0A).astype(np.int64) + 1
    ends = np.append(nl, len(raw)) if (raw and not raw.endswith(b"\n")) else nl
    return ends[np.asarray(data_idx, dtype=np.int64)]


def _build(
    values: F64,
    columns: dict[str, int],
    acc_unit: str,
    gyro_unit: str,
    g_m_s2: float,
    raw: bytes,
    text: str,
    data_idx: list[int],
    name: str,
) -> ImuLog:
    acc = values[:, [columns[k] for k in ("ax", "ay", "az")]]
    gyro = values[:, [columns[k] for k in ("gx", "gy", "gz")]]
    f = acc * g_m_s2 if acc_unit == "g" else acc
    w = np.deg2rad(gyro) if gyro_unit == "deg_s" else gyro
    lines = np.asarray(data_idx, dtype=np.int64) + 1
    times = {k: values[:, columns[k]].copy() for k in ("tick_ms", "time_s") if k in columns}
    for key, t in times.items():
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise InputFormatError(
                f"{key} {t[i]:g} goes back from the previous sample's {t[i - 1]:g}",
                file=name,
                line=int(lines[i]),
                field=key,
            )
    if b"\r" in raw and raw.count(b"\n") != text.count("\n"):
        raise InputFormatError(
            "lone CR line ends: byte offsets cannot be matched to lines", file=name
        )
    offsets = _line_end_offsets(raw, data_idx)
    arrays = [f, w, offsets, lines, *times.values()]
    for a in arrays:
        a.setflags(write=False)
    return ImuLog(
        tick_ms=times.get("tick_ms"),
        time_s=times.get("time_s"),
        f_imu_m_s2=f,
        omega_imu_rad_s=w,
        line_end_offsets=offsets,
        line=lines,
        source=name,
    )
