"""Timestamped IMU logs in physical units (docs/real-data.md), e.g. ``imu_1934.csv``.

The columns are declared by the caller (0-based indices): ``tick_ms`` or ``time_s``, and
``ax ay az`` (g or m/s^2), ``gx gy gz`` (deg/s or rad/s) on the IMU's own axes. The
rotation to the body frame and the time base are applied later, not here.

Real logs as the logger wrote them (walk_0827 of the shared data)
    A logger started or stopped in the middle of a line leaves a partial first or last line
    (fewer fields than the others, or an empty last field): it is skipped with a note naming
    the line and its byte range. The byte offsets of the other lines stay those of the file as
    it is, so a ``.tag``'s byte counts still line up. A line with the wrong number of fields
    anywhere else is an error naming the line.
    Samples whose time does not advance (a repeated or a backward tick) are dropped with a note
    (how many, the first line); gaps (an interval over 3x the median) are counted and the
    longest reported. Only when more than ``MAX_DROPPED_FRACTION`` of the samples would be
    dropped is the log refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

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
#: more samples than this share dropped for a time that does not advance: the log is refused
MAX_DROPPED_FRACTION = 0.1
#: an interval longer than this many median intervals is a gap
GAP_FACTOR = 3.0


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
    #: what the reader skipped, dropped or found (sentences for the preprocessing report)
    notes: tuple[str, ...] = ()
    #: [{"line", "byte_start", "byte_end", "fields", "why"}] of the partial lines skipped
    skipped_lines: tuple[dict[str, Any], ...] = ()
    #: {"key", "n_duplicate", "n_backward", "first_dropped_line", "n_gaps", "longest_gap",
    #:  "longest_gap_at_line", "median_interval"} in the time column's unit (ms or s)
    timing: dict[str, Any] = dataclasses.field(default_factory=dict)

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
    sep = delimiter if delimiter is not None else _sniff_lines(
        [rows[i] for i in data_idx[:2]])
    need = max(columns.values()) + 1
    skipped = _partial_ends(rows, data_idx, sep, raw)
    for sk in skipped:
        rows[sk["line"] - 1] = ""
        data_idx.remove(sk["line"] - 1)
    first = rows[data_idx[0]]
    n_fields = _count(first, sep)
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
    return _build(values, columns, acc_unit, gyro_unit, g_m_s2, raw, text, data_idx, name,
                  tuple(skipped))


def _sniff_lines(lines: list[str]) -> str | None:
    """The separator of the first line, or of the second when the first (maybe a partial
    line) shows none; blanks (None) also split tabs."""
    s1 = _sniff(lines[0])
    s2 = _sniff(lines[1]) if len(lines) > 1 else s1
    if s1 is None and s2 not in (None, "\t"):
        return s2
    return s1


def _count(line: str, sep: str | None) -> int:
    return len(line.split(sep) if sep is not None else line.split())


def _partial_ends(rows: list[str], data_idx: list[int], sep: str | None,
                  raw: bytes) -> list[dict[str, Any]]:
    """The first and last data lines when they are partial: fewer fields than the line next
    to them, or an empty last field (the logger cut the line). Byte ranges are of ``raw``."""
    if len(data_idx) < 3:
        return []
    nl = np.flatnonzero(np.frombuffer(raw, np.uint8) == 0x0A)

    def byte_range(i: int) -> tuple[int, int]:
        start = 0 if i == 0 else int(nl[i - 1]) + 1
        end = int(nl[i]) + 1 if i < nl.size else len(raw)
        return start, end

    def cut(i: int, neighbour: int, where: str) -> dict[str, Any] | None:
        line, ref = rows[i], rows[neighbour]
        n, n_ref = _count(line, sep), _count(ref, sep)
        empty_last = sep is not None and line.rstrip().endswith(sep)
        if n >= n_ref and not empty_last:
            return None
        a, b = byte_range(i)
        why = (f"{n} fields, the line {'after' if where == 'first' else 'before'} it has {n_ref}"
               if n < n_ref else
               f"its last field is empty ({n} fields)")
        if where == "last" and b == len(raw) and not raw.endswith(b"\n"):
            why += ", no line end"
        return {"line": i + 1, "byte_start": a, "byte_end": b, "fields": n, "why": why,
                "where": where}

    out = [c for c in (cut(data_idx[0], data_idx[1], "first"),
                       cut(data_idx[-1], data_idx[-2], "last")) if c is not None]
    return out


def _advancing(t: F64) -> npt.NDArray[np.bool_]:
    """Samples whose time is later than every earlier sample's (the first always)."""
    keep = np.ones(t.size, bool)
    if t.size > 1:
        keep[1:] = t[1:] > np.maximum.accumulate(t)[:-1]
    return keep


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
    skipped: tuple[dict[str, Any], ...] = (),
) -> ImuLog:
    acc = values[:, [columns[k] for k in ("ax", "ay", "az")]]
    gyro = values[:, [columns[k] for k in ("gx", "gy", "gz")]]
    f = acc * g_m_s2 if acc_unit == "g" else acc
    w = np.deg2rad(gyro) if gyro_unit == "deg_s" else gyro
    lines = np.asarray(data_idx, dtype=np.int64) + 1
    times: dict[str, F64] = {k: values[:, columns[k]].copy() for k in ("tick_ms", "time_s")
                             if k in columns}
    notes = [f"{name} line {sk['line']} (bytes {sk['byte_start']}..{sk['byte_end']}) skipped: "
             f"a partial {sk['where']} line ({sk['why']}); the other lines keep their byte "
             "offsets, so a .tag's byte counts still line up" for sk in skipped]
    key = "tick_ms" if "tick_ms" in times else "time_s"
    t = times[key]
    keep = _advancing(t)
    timing: dict[str, Any] = {"key": key, "n_duplicate": 0, "n_backward": 0,
                              "first_dropped_line": None}
    if not keep.all():
        drop = np.flatnonzero(~keep)
        prev_max = np.maximum.accumulate(t)[drop - 1]
        n_dup = int(np.count_nonzero(t[drop] == prev_max))
        n_back = int(drop.size - n_dup)
        i = int(drop[0])
        if drop.size > MAX_DROPPED_FRACTION * t.size:
            raise InputFormatError(
                f"{key} {t[i]:g} goes back from the previous sample's {t[i - 1]:g}; "
                f"{drop.size} of {t.size} samples do not advance in time (more than "
                f"{MAX_DROPPED_FRACTION:.0%}): the time column cannot be used",
                file=name, line=int(lines[i]), field=key)
        timing.update(n_duplicate=n_dup, n_backward=n_back, first_dropped_line=int(lines[i]))
        notes.append(
            f"{name}: {drop.size} samples dropped whose {key} does not advance ({n_dup} "
            f"repeated, {n_back} going back; the first at line {int(lines[i])}): each is "
            "the later of two samples with one time, or stamped before its predecessor")
        f, w, lines = f[keep], w[keep], lines[keep]
        times = {k: v[keep] for k, v in times.items()}
        data_idx = [d for d, k in zip(data_idx, keep, strict=True) if k]
        t = times[key]
    steps = np.diff(t)
    med = float(np.median(steps)) if steps.size else 0.0
    gaps = np.flatnonzero(steps > GAP_FACTOR * med) if steps.size else np.zeros(0, np.int64)
    timing.update(median_interval=med if steps.size else None, n_gaps=int(gaps.size),
                  longest_gap=None,
                  longest_gap_at_line=None)
    if gaps.size:
        j = int(gaps[np.argmax(steps[gaps])])
        timing.update(longest_gap=float(steps[j]), longest_gap_at_line=int(lines[j + 1]))
        notes.append(
            f"{name}: {gaps.size} gaps in the samples (intervals over {GAP_FACTOR:g}x the "
            f"median {med:g} {key.split('_')[-1]}); the longest {steps[j]:g} "
            f"{key.split('_')[-1]} before line {int(lines[j + 1])}: the strapdown integrates "
            "across each gap with the last sample held")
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
        notes=tuple(notes),
        skipped_lines=skipped,
        timing=timing,
    )


#: what a MEMS IMU of the usual class can output (the largest common full scales): a sample
#: beyond is not a measurement (a misdeclared unit or column, or a corrupted line)
IMU_RANGE_ACC_G = 16.0
IMU_RANGE_GYRO_DEG_S = 2000.0


def check_imu_range(log: ImuLog, *, accelerometer_g: float = IMU_RANGE_ACC_G,
                    gyroscope_deg_s: float = IMU_RANGE_GYRO_DEG_S, g_m_s2: float = 9.80665,
                    key: str = "imulog.json sensor_range") -> None:
    """Refuse the first sample beyond the IMU's full scales (|f| per axis in g, |w| per axis
    in deg/s), naming the file, its line and the column, with the count of samples beyond.
    Called after parsing (by the format's loader), on the IMU's own axes."""
    checks = (("accelerometer_g", log.f_imu_m_s2 / g_m_s2, accelerometer_g, ("ax", "ay", "az"),
               "g"),
              ("gyroscope_deg_s", np.degrees(log.omega_imu_rad_s), gyroscope_deg_s,
               ("gx", "gy", "gz"), "deg/s"))
    for what, values, limit, names, unit in checks:
        bad = np.abs(values) > limit
        if not np.any(bad):
            continue
        rows = np.flatnonzero(np.any(bad, axis=1))
        i = int(rows[0])
        j = int(np.argmax(bad[i]))
        more = (f"; {rows.size} samples beyond, the last at line {int(log.line[rows[-1]])}"
                if rows.size > 1 else "")
        raise InputFormatError(
            f"{names[j]} = {values[i, j]:g} {unit} is beyond what the IMU can output "
            f"(+-{limit:g} {unit}, {key}.{what}){more}",
            file=log.source, line=int(log.line[i]), field=names[j])
