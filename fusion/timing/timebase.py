"""GPS time scale: leap seconds, week / seconds-of-week, calendar conversions.

Inside fusion every time is ``t_gps_s``: seconds of GPS time since the GPS epoch
1980-01-06T00:00:00 GPST. GPS time has no leap seconds; UTC does, so
``GPS time = UTC + gps_minus_utc_s(date)``.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import numpy as np
import numpy.typing as npt

GPS_EPOCH = datetime(1980, 1, 6, tzinfo=UTC)
SECONDS_PER_WEEK = 604_800

# (first UTC instant at which the new value holds, GPS - UTC in seconds).
# Source: IERS Bulletin C. No leap second has been inserted after 2016-12-31 up to the
# date of this table (2026-12); extend it when IERS announces one.
LEAP_SECOND_TABLE: tuple[tuple[datetime, int], ...] = tuple(
    (datetime(y, m, 1, tzinfo=UTC), n)
    for (y, m, n) in (
        (1980, 1, 0),
        (1981, 7, 1),
        (1982, 7, 2),
        (1983, 7, 3),
        (1985, 7, 4),
        (1988, 1, 5),
        (1990, 1, 6),
        (1991, 1, 7),
        (1992, 7, 8),
        (1993, 7, 9),
        (1994, 7, 10),
        (1996, 1, 11),
        (1997, 7, 12),
        (1999, 1, 13),
        (2006, 1, 14),
        (2009, 1, 15),
        (2012, 7, 16),
        (2015, 7, 17),
        (2017, 1, 18),
    )
)


def _as_utc(dt: datetime) -> datetime:
    if dt.tzinfo is None:
        return dt.replace(tzinfo=UTC)
    return dt.astimezone(UTC)


def gps_minus_utc_s(utc: datetime) -> int:
    """Leap seconds GPS - UTC in force at the UTC instant ``utc`` (naive = UTC)."""
    utc = _as_utc(utc)
    if utc < GPS_EPOCH:
        raise ValueError(f"{utc.isoformat()} is before the GPS epoch 1980-01-06")
    value = 0
    for start, n in LEAP_SECOND_TABLE:
        if utc >= start:
            value = n
        else:
            break
    return value


def utc_to_t_gps_s(utc: datetime) -> float:
    """UTC instant -> seconds of GPS time since the GPS epoch."""
    utc = _as_utc(utc)
    return (utc - GPS_EPOCH).total_seconds() + gps_minus_utc_s(utc)


def gpst_calendar_to_t_gps_s(gpst: datetime) -> float:
    """A calendar date-time read on the GPS time scale (as RTKLIB's 'GPST' column)."""
    return (_as_utc(gpst) - GPS_EPOCH).total_seconds()


def t_gps_s_to_gpst_calendar(t_gps_s: float) -> datetime:
    return GPS_EPOCH + timedelta(seconds=float(t_gps_s))


def week_sow_to_t_gps_s(week: npt.ArrayLike, sow: npt.ArrayLike) -> npt.NDArray[np.float64]:
    return np.asarray(week, dtype=np.float64) * SECONDS_PER_WEEK + np.asarray(sow, np.float64)


def t_gps_s_to_week_sow(
    t_gps_s: npt.ArrayLike,
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    t = np.asarray(t_gps_s, dtype=np.float64)
    week = np.floor(t / SECONDS_PER_WEEK).astype(np.int64)
    sow = t - week.astype(np.float64) * SECONDS_PER_WEEK
    return week, sow
