"""Epoch times of RTKLIB solutions: calendar or week/tow, GPST, UTC or JST -> ``t_gps_s``."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError
from fusion.timing.timebase import GPS_EPOCH, SECONDS_PER_WEEK, gps_minus_utc_s, week_sow_to_t_gps_s

F64 = npt.NDArray[np.float64]
JST_MINUS_UTC_S = 9 * 3600


def _days_from_civil(
    y: npt.NDArray[np.int64], m: npt.NDArray[np.int64], d: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm)."""
    y = y - (m <= 2)
    era = np.floor_divide(y, 400)
    yoe = y - era * 400
    doy = (153 * (m + np.where(m > 2, -3, 9)) + 2) // 5 + d - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    return era * 146097 + doe - 719468


_GPS_EPOCH_DAYS = 3657  # 1980-01-06 in days since 1970-01-01


def _fail_first(
    ok: npt.NDArray[np.bool_], lines: npt.NDArray[np.int64], name: str, field: str, message: str
) -> None:
    if not ok.all():
        i = int(np.argmin(ok))
        raise InputFormatError(message, file=name, line=int(lines[i]), field=field)


def calendar_to_t_gps_s(cols: F64, lines: npt.NDArray[np.int64], name: str, field: str) -> F64:
    """(n, 6) year month day hour minute second -> seconds since 1980-01-06 on that scale."""
    ymdhm = cols[:, :5]
    _fail_first(
        (ymdhm == np.round(ymdhm)).all(axis=1),
        lines,
        name,
        field,
        "date and time fields must be integers (yyyy/mm/dd hh:mm:ss.sss)",
    )
    y, mo, d, hh, mm = (cols[:, k].astype(np.int64) for k in range(5))
    sec = cols[:, 5]
    _fail_first((y >= 1980) & (y <= 2200), lines, name, field, "year outside 1980..2200")
    _fail_first((mo >= 1) & (mo <= 12), lines, name, field, "month outside 1..12")
    mo_c = np.clip(mo, 1, 12)
    next_y = np.where(mo_c == 12, y + 1, y)
    next_m = np.where(mo_c == 12, 1, mo_c + 1)
    dim = _days_from_civil(next_y, next_m, np.ones_like(y)) - _days_from_civil(
        y, mo_c, np.ones_like(y)
    )
    _fail_first((d >= 1) & (d <= dim), lines, name, field, "day outside the month")
    _fail_first((hh >= 0) & (hh <= 23), lines, name, field, "hour outside 0..23")
    _fail_first((mm >= 0) & (mm <= 59), lines, name, field, "minute outside 0..59")
    _fail_first((sec >= 0) & (sec < 60), lines, name, field, "second outside [0, 60)")
    days = _days_from_civil(y, mo, d) - _GPS_EPOCH_DAYS
    return days.astype(np.float64) * 86400.0 + hh * 3600.0 + mm * 60.0 + sec


def week_tow_to_t_gps_s(
    week: F64, tow: F64, lines: npt.NDArray[np.int64], name: str, field: str
) -> F64:
    _fail_first(
        (week == np.round(week)) & (week >= 0) & (week < 10000),
        lines,
        name,
        field,
        "GPS week must be an integer 0..9999",
    )
    _fail_first(
        (tow >= 0) & (tow < SECONDS_PER_WEEK),
        lines,
        name,
        field,
        f"time of week outside [0, {SECONDS_PER_WEEK})",
    )
    return week_sow_to_t_gps_s(week, tow)


def to_gps_scale(t: F64, time_system: str) -> F64:
    """Seconds since 1980-01-06 read on GPST, UTC or JST -> ``t_gps_s`` (leap seconds added)."""
    if time_system == "GPST":
        return t
    t_utc = t - JST_MINUS_UTC_S if time_system == "JST" else t

    def leap(x: float) -> int:
        return gps_minus_utc_s(GPS_EPOCH + timedelta(seconds=float(x)))

    first, last = leap(t_utc[0]), leap(t_utc[-1])
    if first == last:
        return t_utc + first
    return t_utc + np.array([leap(x) for x in t_utc], dtype=np.float64)
