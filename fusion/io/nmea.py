"""NMEA 0183 GNSS log reader: GGA / RMC (/ GST, VTG, ZDA, HDT, THS) -> ``PosSolution``.

A strict reader of our own (no third-party parser): every sentence's checksum is verified and
every field it uses is checked; the result is the same ``fusion.io.PosSolution`` the RTKLIB
``.pos`` reader returns, plus what only NMEA carries (``NmeaLog``: heading, counts, notes).

Sentences read (talkers GP, GN, GL, GA, GB, and BD / GQ / GI; HDT and THS also from HE, HN
and IN); any other sentence, and proprietary ones (``$P...``), are checked and ignored:

GGA  time, latitude, longitude, fix quality, satellites, HDOP, altitude above the geoid and
     geoid separation: ellipsoidal height ``h = altitude + separation`` (an empty separation
     is taken as 0 and counted in the notes). One epoch per GGA time; epochs without a GGA
     are dropped and counted.
RMC  date (``ddmmyy``), speed over ground (knots) and course (deg true) -> ``v_n = s cos(c)``,
     ``v_e = s sin(c)`` (no vertical velocity). Status V or mode N: no velocity.
VTG  speed and course of the epoch when its RMC has none.
ZDA  date, when a log has no RMC.
GST  latitude / longitude / altitude sigma (m) -> ``sd_n_m, sd_e_m, sd_u_m``.
HDT, THS  true heading (THS only with mode A) -> ``NmeaLog.heading_deg``.

Epochs: a sentence with a time (GGA, RMC, GST, ZDA) whose UTC time differs from the current
epoch's starts a new epoch; sentences without a time (VTG, HDT, THS) belong to the epoch of
the last timed sentence before them. The date of an epoch is its RMC's (or ZDA's); epochs
without one take the neighbouring epoch's date, a day later after midnight (the time of day
falling by more than 12 h). Time: UTC date + time -> ``t_gps_s`` with the leap seconds of
``fusion.timing.timebase`` (a ``23:59:60`` leap second is read as such).

Fix quality -> RTKLIB Q: 4 RTK fixed -> 1, 5 RTK float -> 2, 2 DGPS -> 4, 1 SPS and 3 PPS
-> 5 (single); 0 (invalid), 6 (dead reckoning), 7 (manual) and 8 (simulator) are not GNSS
fixes: their epochs are dropped and counted. Standard deviation: GST's sigmas when the epoch
has them, else ``HDOP x UERE(Q) / sqrt(2)`` per horizontal axis and ``1.5 x HDOP x UERE(Q)``
up (``UERE_M``: a GGA has no VDOP).

Errors (``InputFormatError`` naming file, line and field):

- A line that is not a sentence with a valid checksum (no ``$``, no ``*hh``, a checksum that
  does not match, non-ASCII bytes: transmission noise or a truncated last line) is skipped and
  counted (``NmeaLog.skipped``, the notes) when it is isolated: a corrupt line between good
  ones. Two corrupt lines in a row, or more than ``max_corrupt_fraction`` of the lines (at
  least one line is always allowed), raise naming the first; ``strict=True`` raises on the
  first corrupt line.
- A sentence whose checksum holds but whose field is malformed (a latitude that is not
  ``ddmm.mmmm``, an unknown hemisphere, a quality outside 0..8, ...) raises: the receiver
  wrote it, it is not line noise.
- Time going backwards (or repeating in a later epoch) raises at the line of the epoch that
  goes back; a date that does not follow raises at its RMC / ZDA line.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, date, datetime, timedelta
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.errors import InputFormatError
from fusion.io._common import NUMBER_RE, PathLike, display, read_bytes
from fusion.io.pos import PosSolution
from fusion.timing.timebase import GPS_EPOCH, gps_minus_utc_s

F64 = npt.NDArray[np.float64]

__all__ = ["GNSS_TALKERS", "HEADING_TALKERS", "NmeaLog", "QUALITY_TO_Q", "UERE_M", "read_nmea",
           "nmea_checksum"]

GNSS_TALKERS = ("GP", "GN", "GL", "GA", "GB", "BD", "GQ", "GI")
HEADING_TALKERS = (*GNSS_TALKERS, "HE", "HN", "IN")
#: GGA fix quality -> RTKLIB Q (1 fix, 2 float, 4 DGPS, 5 single); others are dropped
QUALITY_TO_Q: dict[int, int] = {4: 1, 5: 2, 2: 4, 1: 5, 3: 5}
_DROPPED_QUALITY = {0: "invalid", 6: "dead reckoning", 7: "manual input", 8: "simulator"}
#: user equivalent range error per RTKLIB Q, for the sd from HDOP where no GST gives one (m)
UERE_M: dict[int, float] = {1: 0.02, 2: 0.3, 4: 0.7, 5: 3.0}
VDOP_PER_HDOP = 1.5
KNOT_M_S = 1852.0 / 3600.0
_TIMED = ("GGA", "RMC", "GST", "ZDA")
_TIME_RE = re.compile(r"(\d{2})(\d{2})(\d{2})(?:\.(\d{1,6}))?")
_LAT_RE = re.compile(r"(\d{2})(\d{2}(?:\.\d+)?)")
_LON_RE = re.compile(r"(\d{3})(\d{2}(?:\.\d+)?)")
_DATE_RE = re.compile(r"(\d{2})(\d{2})(\d{2})")
_HEX = set("0123456789abcdefABCDEF")


def nmea_checksum(body: str) -> str:
    """XOR of the characters between ``$`` and ``*``, as two upper-case hex digits."""
    c = 0
    for ch in body.encode("ascii"):
        c ^= ch
    return f"{c:02X}"


@dataclass(frozen=True)
class NmeaLog:
    """An NMEA log read: the solution, the heading per epoch, and what was skipped or dropped."""

    solution: PosSolution
    heading_deg: F64  # true heading per epoch from HDT/THS, NaN where none
    sd_from_gst: npt.NDArray[np.bool_]  # per epoch: sd from GST (else from HDOP)
    counts: dict[str, int]
    skipped: tuple[tuple[int, str], ...]  # (line, reason) of every corrupt line skipped
    notes: tuple[str, ...]
    source: str = ""

    @property
    def has_heading(self) -> bool:
        return bool(np.isfinite(self.heading_deg).any())

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.source, "epochs": self.solution.n_epochs, "counts": dict(self.counts),
                "skipped_lines": [{"line": ln, "reason": r} for ln, r in self.skipped[:20]],
                "n_skipped": len(self.skipped),
                "n_heading": int(np.isfinite(self.heading_deg).sum()),
                "n_sd_from_gst": int(self.sd_from_gst.sum()), "notes": list(self.notes)}


@dataclass
class _Epoch:
    tod_us: int
    line: int  # first line of the epoch
    date: date | None = None
    date_line: int | None = None
    gga: dict[str, Any] | None = None
    rmc: dict[str, Any] | None = None
    vtg: dict[str, Any] | None = None
    gst: dict[str, Any] | None = None
    heading_deg: float | None = None


class _Fields:
    """The fields of one sentence, with checked conversions that name the field on error."""

    def __init__(self, kind: str, fields: list[str], names: tuple[str, ...], file: str,
                 line: int) -> None:
        self.kind, self.names, self.file, self.line = kind, names, file, line
        self.f = [x.strip() for x in fields]
        self.n = len(self.f)

    def fail(self, i: int, message: str) -> InputFormatError:
        return InputFormatError(message, file=self.file, line=self.line,
                                field=f"{self.kind} {self.names[i]}")

    def raw(self, i: int) -> str:
        return self.f[i] if i < self.n else ""

    def need(self, count: int) -> None:
        if len(self.f) < count:
            raise InputFormatError(
                f"{len(self.f)} fields, a {self.kind} sentence has at least {count} "
                f"({', '.join(self.names[:count])})", file=self.file, line=self.line,
                field=f"{self.kind} {self.names[len(self.f)]}")

    def number(self, i: int, lo: float = -math.inf, hi: float = math.inf) -> float | None:
        s = self.raw(i)
        if not s:
            return None
        v = float(s) if NUMBER_RE.fullmatch(s) is not None else math.nan
        if not math.isfinite(v):
            raise self.fail(i, f"{s!r} is not a number")
        if not lo <= v <= hi:
            raise self.fail(i, f"{s} is outside [{lo:g}, {hi:g}]")
        return v

    def integer(self, i: int, lo: int, hi: int) -> int | None:
        s = self.raw(i)
        if not s:
            return None
        if not s.isdigit():
            raise self.fail(i, f"{s!r} is not an integer")
        v = int(s)
        if not lo <= v <= hi:
            raise self.fail(i, f"{v} is outside {lo}..{hi}")
        return v

    def letter(self, i: int, allowed: str) -> str | None:
        s = self.raw(i)
        if not s:
            return None
        if len(s) != 1 or s not in allowed:
            raise self.fail(i, f"{s!r} is not one of {', '.join(allowed)}")
        return s

    def time_us(self, i: int) -> int | None:
        s = self.raw(i)
        if not s:
            return None
        m = _TIME_RE.fullmatch(s)
        if m is None:
            raise self.fail(i, f"{s!r} is not hhmmss.ss")
        hh, mm, ss = int(m[1]), int(m[2]), int(m[3])
        if hh > 23 or mm > 59 or ss > 60 or (ss == 60 and (hh, mm) != (23, 59)):
            raise self.fail(i, f"{s!r} is not a time of day (hh 0..23, mm 0..59, ss 0..59, "
                               "or 23:59:60 in a leap second)")
        frac = int((m[4] or "").ljust(6, "0"))
        return ((hh * 60 + mm) * 60 + ss) * 1_000_000 + frac

    def angle(self, i: int, j: int, is_lat: bool) -> float | None:
        """ddmm.mmmm / dddmm.mmmm in field i, hemisphere in field j -> signed degrees."""
        s, h = self.raw(i), self.raw(j)
        if not s and not h:
            return None
        what = "latitude" if is_lat else "longitude"
        m = (_LAT_RE if is_lat else _LON_RE).fullmatch(s)
        if m is None:
            form = "ddmm.mmmm" if is_lat else "dddmm.mmmm"
            raise self.fail(i, f"{what} {s!r} is not {form}")
        deg, minutes = int(m[1]), float(m[2])
        if minutes >= 60.0:
            raise self.fail(i, f"{what} {s!r}: minutes {minutes:g} >= 60")
        v = deg + minutes / 60.0
        if v > (90.0 if is_lat else 180.0):
            raise self.fail(i, f"{what} {s!r} beyond {90 if is_lat else 180} deg")
        hemi = self.letter(j, "NS" if is_lat else "EW")
        if hemi is None:
            raise self.fail(j, f"{what} without its hemisphere")
        return -v if hemi in "SW" else v


_NAMES: dict[str, tuple[str, ...]] = {
    "GGA": ("time", "latitude", "N/S", "longitude", "E/W", "quality", "satellites", "HDOP",
            "altitude", "altitude unit", "geoid separation", "separation unit",
            "differential age", "station id"),
    "RMC": ("time", "status", "latitude", "N/S", "longitude", "E/W", "speed", "course", "date",
            "magnetic variation", "variation E/W", "mode", "navigational status"),
    "VTG": ("course true", "T", "course magnetic", "M", "speed knots", "N", "speed km/h", "K",
            "mode"),
    "GST": ("time", "rms", "semi-major sigma", "semi-minor sigma", "orientation",
            "latitude sigma", "longitude sigma", "altitude sigma"),
    "ZDA": ("time", "day", "month", "year", "zone hours", "zone minutes"),
    "HDT": ("heading", "T"),
    "THS": ("heading", "mode"),
}


def _gga(f: _Fields) -> dict[str, Any] | None:
    f.need(10)
    quality = f.integer(5, 0, 8)
    if quality is None:
        raise f.fail(5, "empty fix quality")
    t = f.time_us(0)
    if quality in _DROPPED_QUALITY:
        return {"tod": t, "quality": quality} if t is not None else None
    if t is None:
        raise f.fail(0, "empty time in a fix")
    lat, lon = f.angle(1, 2, True), f.angle(3, 4, False)
    if lat is None or lon is None:
        raise f.fail(1 if lat is None else 3, "empty position in a fix")
    alt = f.number(8, -20_000.0, 1.0e6)
    if alt is None:
        raise f.fail(8, "empty altitude in a fix")
    f.letter(9, "M")
    sep = f.number(10, -200.0, 200.0) if len(f.f) > 10 else None
    if len(f.f) > 11:
        f.letter(11, "M")
    return {"tod": t, "quality": quality, "lat": lat, "lon": lon, "alt": alt, "sep": sep,
            "ns": f.integer(6, 0, 999), "hdop": f.number(7, 0.0, 100.0),
            "age": f.number(12, 0.0, 1.0e6) if len(f.f) > 12 else None}


def _date(f: _Fields, i: int) -> date | None:
    s = f.raw(i)
    if not s:
        return None
    m = _DATE_RE.fullmatch(s)
    if m is None:
        raise f.fail(i, f"{s!r} is not ddmmyy")
    yy = int(m[3])
    try:
        return date(2000 + yy if yy < 80 else 1900 + yy, int(m[2]), int(m[1]))
    except ValueError:
        raise f.fail(i, f"{s!r} is not a date (ddmmyy)") from None


def _velocity(speed_m_s: float | None, course_deg: float | None) -> tuple[float, float] | None:
    if speed_m_s is None:
        return None
    if course_deg is None:
        return (0.0, 0.0) if speed_m_s == 0.0 else None
    c = math.radians(course_deg)
    return speed_m_s * math.cos(c), speed_m_s * math.sin(c)


def _rmc(f: _Fields) -> dict[str, Any] | None:
    f.need(9)
    status = f.letter(1, "AV")
    t = f.time_us(0)
    d = _date(f, 8)
    mode = f.letter(11, "ADEFMNPRSO") if len(f.f) > 11 else None
    if status != "A" or mode == "N":
        return None if t is None else {"tod": t, "date": d, "v": None}
    if t is None:
        raise f.fail(0, "empty time with status A")
    if d is None:
        raise f.fail(8, "empty date with status A")
    f.angle(2, 3, True)
    f.angle(4, 5, False)
    speed = f.number(6, 0.0, 1.0e5)
    course = f.number(7, 0.0, 360.0)
    return {"tod": t, "date": d,
            "v": _velocity(None if speed is None else speed * KNOT_M_S, course)}


def _vtg(f: _Fields) -> dict[str, Any] | None:
    f.need(8)
    mode = f.letter(8, "ADEFMNPRSO") if len(f.f) > 8 else None
    if mode == "N":
        return None
    course = f.number(0, 0.0, 360.0)
    kn, kmh = f.number(4, 0.0, 1.0e5), f.number(6, 0.0, 2.0e5)
    speed = kn * KNOT_M_S if kn is not None else (None if kmh is None else kmh / 3.6)
    v = _velocity(speed, course)
    return None if v is None else {"v": v}


def _gst(f: _Fields) -> dict[str, Any] | None:
    f.need(8)
    t = f.time_us(0)
    sd = [f.number(k, 0.0, 1.0e6) for k in (5, 6, 7)]
    if t is None or sd[0] is None or sd[1] is None:
        return None if t is None else {"tod": t, "sd": None}
    return {"tod": t, "sd": (sd[0], sd[1], sd[2])}


def _zda(f: _Fields) -> dict[str, Any] | None:
    f.need(4)
    t = f.time_us(0)
    dd, mm, yy = f.integer(1, 1, 31), f.integer(2, 1, 12), f.integer(3, 1980, 2200)
    if t is None:
        return None
    if dd is None or mm is None or yy is None:
        return {"tod": t, "date": None}
    try:
        return {"tod": t, "date": date(yy, mm, dd)}
    except ValueError:
        raise f.fail(1, f"{dd:02d}.{mm:02d}.{yy} is not a date") from None


def _hdt(f: _Fields) -> dict[str, Any] | None:
    f.need(1)
    h = f.number(0, 0.0, 360.0)
    return None if h is None else {"heading": h}


def _ths(f: _Fields) -> dict[str, Any] | None:
    f.need(2)
    h = f.number(0, 0.0, 360.0)
    mode = f.letter(1, "AEMSV")
    return None if h is None or mode != "A" else {"heading": h}


_PARSERS: dict[str, Callable[[_Fields], dict[str, Any] | None]] = {
    "GGA": _gga, "RMC": _rmc, "VTG": _vtg, "GST": _gst, "ZDA": _zda, "HDT": _hdt, "THS": _ths}


def _corrupt_reason(text: str) -> tuple[str, str] | None:
    """(reason, field) when a line is not a sentence with a valid checksum, else None."""
    s = text.strip()
    if not s.startswith(("$", "!")):
        return "not an NMEA sentence (no leading '$')", "start"
    star = s.rfind("*")
    if star < 0:
        return "no checksum ('*hh' missing: a truncated line?)", "checksum"
    cs = s[star + 1:]
    if len(cs) != 2 or not set(cs) <= _HEX:
        return f"checksum {cs!r} is not two hex digits", "checksum"
    want = nmea_checksum(s[1:star])
    if cs.upper() != want:
        return f"checksum {cs} does not match the sentence ({want})", "checksum"
    return None


def _split_lines(raw: bytes) -> list[bytes]:
    lines = raw.split(b"\n")
    if lines and lines[-1] == b"":
        lines.pop()
    return [ln.rstrip(b"\r") for ln in lines]


def _dates(epochs: list[_Epoch], name: str) -> list[date]:
    """The UTC date of every epoch (see the module docstring)."""
    first = next((k for k, e in enumerate(epochs) if e.date is not None), None)
    if first is None:
        raise InputFormatError("no RMC or ZDA sentence gives the date (GGA has only the time "
                               "of day)", file=name, field="RMC date")
    half_day_us = 12 * 3600 * 1_000_000
    out: list[date] = [date.min] * len(epochs)
    first_date = epochs[first].date
    assert first_date is not None
    out[first] = first_date
    for k in range(first - 1, -1, -1):  # before the first date: back from it
        later = epochs[k + 1]
        rolled = epochs[k].tod_us - later.tod_us > half_day_us
        out[k] = out[k + 1] - timedelta(days=1 if rolled else 0)
    for k in range(first + 1, len(epochs)):
        e, prev = epochs[k], epochs[k - 1]
        inferred = out[k - 1] + timedelta(days=1 if prev.tod_us - e.tod_us > half_day_us else 0)
        if e.date is None:
            out[k] = inferred
        elif e.date < inferred:
            raise InputFormatError(
                f"date {e.date.isoformat()} goes back from {inferred.isoformat()} (the epoch of "
                f"line {prev.line})", file=name, line=e.date_line, field="date")
        else:
            out[k] = e.date
    return out


def _t_gps_s(epochs: list[_Epoch], dates: list[date], name: str) -> F64:
    leap_of: dict[date, int] = {}
    t = np.empty(len(epochs), dtype=np.float64)
    for k, (e, d) in enumerate(zip(epochs, dates, strict=True)):
        if d not in leap_of:
            leap_of[d] = gps_minus_utc_s(datetime(d.year, d.month, d.day, tzinfo=UTC))
        day_start = datetime(d.year, d.month, d.day, tzinfo=UTC)
        if e.tod_us >= 86_400_000_000:
            nxt = day_start + timedelta(days=1)
            if gps_minus_utc_s(nxt) != leap_of[d] + 1:
                raise InputFormatError(
                    f"23:59:60 on {d.isoformat()}, a day without a leap second (leap second "
                    "table of fusion.timing.timebase)", file=name, line=e.line, field="time")
        days = (day_start - GPS_EPOCH).days
        t[k] = days * 86400.0 + e.tod_us * 1e-6 + leap_of[d]
    return t


def read_nmea(path: PathLike, display_name: str | None = None, *, strict: bool = False,
              max_corrupt_fraction: float = 0.01) -> NmeaLog:
    """Read an NMEA 0183 log into a ``PosSolution`` (``NmeaLog.solution``) on ``t_gps_s``.

    ``strict``: the first corrupt line raises; else isolated corrupt lines are skipped and
    counted, up to ``max_corrupt_fraction`` of the lines (at least one).
    """
    name = display(path, display_name)
    raw = read_bytes(path, name)
    counts: dict[str, int] = {}

    def count(key: str, n: int = 1) -> None:
        counts[key] = counts.get(key, 0) + n

    skipped: list[tuple[int, int, str, str]] = []  # (sequence, line, reason, field)
    epochs: list[_Epoch] = []
    cur: _Epoch | None = None
    n_lines = 0
    for i, b in enumerate(_split_lines(raw)):
        lineno = i + 1
        if not b.strip():
            continue
        n_lines += 1
        try:
            text = b.decode("ascii")
        except UnicodeDecodeError as exc:
            bad: tuple[str, str] | None = (f"non-ASCII byte 0x{b[exc.start]:02x}", "start")
        else:
            bad = _corrupt_reason(text)
        if bad is not None:
            if strict:
                raise InputFormatError(bad[0], file=name, line=lineno, field=bad[1])
            skipped.append((n_lines, lineno, bad[0], bad[1]))
            continue
        s = text.strip()
        body = s[1:s.rfind("*")]
        fields = body.split(",")
        addr = fields[0]
        if addr.startswith("P") or len(addr) != 5:
            count("ignored")
            continue
        talker, kind = addr[:2], addr[2:]
        if kind not in _PARSERS:
            count("ignored")
            continue
        if talker not in (HEADING_TALKERS if kind in ("HDT", "THS") else GNSS_TALKERS):
            count(f"ignored talker {talker}")
            continue
        count(kind)
        rec = _PARSERS[kind](_Fields(kind, fields[1:], _NAMES[kind], name, lineno))
        if rec is None:
            count(f"{kind} without data")
            continue
        rec["line"] = lineno
        if kind in _TIMED:
            tod = rec["tod"]
            if cur is None or tod != cur.tod_us:
                cur = _Epoch(tod_us=tod, line=lineno)
                epochs.append(cur)
        elif cur is None:
            count(f"{kind} before the first timed sentence")
            continue
        _attach(cur, kind, rec, name, count)

    _check_corrupt(skipped, n_lines, max_corrupt_fraction, name)
    if not epochs:
        raise InputFormatError("no GGA, RMC, GST or ZDA sentence with a time: not an NMEA 0183 "
                               "GNSS log?", file=name, field="GGA")
    dates = _dates(epochs, name)
    t_all = _t_gps_s(epochs, dates, name)
    back = np.flatnonzero(np.diff(t_all) <= 0)
    if back.size:
        k = int(back[0]) + 1
        dt = t_all[k] - t_all[k - 1]
        kind = "repeats" if dt == 0 else f"goes back {-dt:.3f} s from"
        raise InputFormatError(f"UTC time {kind} the epoch of line {epochs[k - 1].line}; "
                               "epochs must increase", file=name, line=epochs[k].line,
                               field="time")
    return _assemble(epochs, t_all, counts, skipped, name)


def _attach(e: _Epoch, kind: str, rec: dict[str, Any], name: str,
            count: Callable[[str], None]) -> None:
    if kind in ("RMC", "ZDA") and rec["date"] is not None:
        if e.date is None:
            e.date, e.date_line = rec["date"], rec["line"]
        elif e.date != rec["date"]:
            raise InputFormatError(f"date {rec['date'].isoformat()} differs from "
                                   f"{e.date.isoformat()} of the same epoch (line "
                                   f"{e.date_line})", file=name, line=rec["line"],
                                   field=f"{kind} date")
    slot = {"GGA": "gga", "RMC": "rmc", "VTG": "vtg", "GST": "gst"}.get(kind)
    if slot is not None:
        if getattr(e, slot) is not None:
            count(f"{kind} repeated in an epoch (first kept)")
        else:
            setattr(e, slot, rec)
    elif kind in ("HDT", "THS") and e.heading_deg is None:
        e.heading_deg = float(rec["heading"])


def _check_corrupt(skipped: list[tuple[int, int, str, str]], n_lines: int, fraction: float,
                   name: str) -> None:
    if not skipped:
        return
    for (s0, l0, r0, f0), (s1, _l1, _r1, _f1) in zip(skipped[:-1], skipped[1:], strict=True):
        if s1 == s0 + 1:
            raise InputFormatError(f"{r0}, and the next line is corrupt too: not an isolated "
                                   "bad sentence (a broken log, or not NMEA 0183)",
                                   file=name, line=l0, field=f0)
    limit = max(1, math.floor(fraction * n_lines))
    if len(skipped) > limit:
        _, l0, r0, f0 = skipped[0]
        raise InputFormatError(f"{r0}; {len(skipped)} of {n_lines} lines are corrupt (more than "
                               f"{fraction:.0%})", file=name, line=l0, field=f0)


def _assemble(epochs: list[_Epoch], t_all: F64, counts: dict[str, int],
              skipped: list[tuple[int, int, str, str]], name: str) -> NmeaLog:
    notes: list[str] = []
    keep: list[int] = []
    no_gga: list[int] = []
    dropped: dict[int, list[int]] = {}
    for k, e in enumerate(epochs):
        if e.gga is None:
            no_gga.append(k)
        elif e.gga["quality"] in _DROPPED_QUALITY:
            dropped.setdefault(e.gga["quality"], []).append(k)
        else:
            keep.append(k)
    if skipped:
        shown = ", ".join(f"line {ln} ({r})" for _, ln, r, _ in skipped[:5])
        more = f" and {len(skipped) - 5} more" if len(skipped) > 5 else ""
        notes.append(f"skipped {len(skipped)} corrupt line(s): {shown}{more}")
    if no_gga:
        notes.append(f"dropped {len(no_gga)} epoch(s) without a GGA sentence, first at line "
                     f"{epochs[no_gga[0]].line}")
    for qual, ks in sorted(dropped.items()):
        notes.append(f"dropped {len(ks)} epoch(s) of GGA quality {qual} "
                     f"({_DROPPED_QUALITY[qual]}), first at line {_gga_line(epochs[ks[0]])}")
    counts.update({"epochs": len(epochs), "epochs_kept": len(keep),
                   "epochs_without_gga": len(no_gga),
                   **{f"epochs_quality_{qual}": len(ks) for qual, ks in dropped.items()},
                   "corrupt_lines_skipped": len(skipped)})
    if not keep:
        raise InputFormatError("no GGA sentence with a GNSS fix (quality 1..5): "
                               + ("; ".join(notes) or "no epochs"), file=name, field="GGA quality")
    ep = [epochs[k] for k in keep]
    n = len(ep)
    g: list[dict[str, Any]] = [e.gga for e in ep if e.gga is not None]
    q = np.array([QUALITY_TO_Q[x["quality"]] for x in g], dtype=np.int8)
    sep = np.array([np.nan if x["sep"] is None else x["sep"] for x in g])
    if np.isnan(sep).any():
        notes.append(f"GGA geoid separation empty at {int(np.isnan(sep).sum())} epoch(s): the "
                     "height there is the altitude field (taken as ellipsoidal)")
    h = np.array([x["alt"] for x in g]) + np.nan_to_num(sep)
    hdop = np.array([np.nan if x["hdop"] is None else x["hdop"] for x in g])
    if np.isnan(hdop).any():
        notes.append(f"HDOP empty at {int(np.isnan(hdop).sum())} epoch(s): taken as 1")
    hdop = np.where(np.isnan(hdop), 1.0, hdop)
    uere = np.array([UERE_M[int(v)] for v in q])
    sd_h = hdop * uere / math.sqrt(2.0)
    sd_n, sd_e, sd_u = sd_h.copy(), sd_h.copy(), VDOP_PER_HDOP * hdop * uere
    from_gst = np.zeros(n, dtype=bool)
    for k, e in enumerate(ep):
        if e.gst is not None and e.gst["sd"] is not None:
            a, b, c = e.gst["sd"]
            sd_n[k], sd_e[k] = a, b
            sd_u[k] = c if c is not None else VDOP_PER_HDOP * max(a, b)
            from_gst[k] = True
    if not from_gst.all():
        notes.append(f"sd from HDOP x UERE of the fix quality at {int((~from_gst).sum())} of {n} "
                     "epoch(s) (no GST sigmas)")
    v_n, v_e = _velocities(ep, t_all[keep], notes)
    heading = np.array([np.nan if e.heading_deg is None else e.heading_deg for e in ep])
    age = np.array([np.nan if x["age"] is None else x["age"] for x in g])
    lines = np.array([x["line"] for x in g], dtype=np.int64)
    t = np.asarray(t_all[keep], dtype=np.float64)
    arrays: list[npt.NDArray[Any]] = [t, q, sd_n, sd_e, sd_u, heading, from_gst, lines]
    sol = PosSolution(
        t_gps_s=t,
        lat_deg=np.array([x["lat"] for x in g]),
        lon_deg=np.array([x["lon"] for x in g]),
        h_m=h,
        q=q,
        ns=np.array([x["ns"] or 0 for x in g], dtype=np.int16),
        sd_n_m=sd_n, sd_e_m=sd_e, sd_u_m=sd_u,
        v_n_m_s=v_n, v_e_m_s=v_e, v_u_m_s=None,
        layout="llh", pos_mode=None, ref_llh=None, time_system="UTC",
        age_s=None if np.isnan(age).all() else age,
        ratio=None, line=lines, source=name)
    for a in (*arrays, sol.lat_deg, sol.lon_deg, sol.h_m, sol.ns, v_n, v_e, sol.age_s):
        if a is not None:
            a.setflags(write=False)
    return NmeaLog(solution=sol, heading_deg=heading, sd_from_gst=from_gst, counts=counts,
                   skipped=tuple((ln, r) for _, ln, r, _ in skipped), notes=tuple(notes),
                   source=name)


def _gga_line(e: _Epoch) -> int:
    return int(e.gga["line"]) if e.gga is not None else e.line


def _velocities(ep: list[_Epoch], t: F64, notes: list[str]) -> tuple[F64 | None, F64 | None]:
    """RMC (else VTG) velocity per epoch; isolated gaps interpolated, none when half lack it."""
    v = np.full((len(ep), 2), np.nan)
    for k, e in enumerate(ep):
        vel = e.rmc["v"] if e.rmc is not None else None
        if vel is None and e.vtg is not None:
            vel = e.vtg["v"]
        if vel is not None:
            v[k] = vel
    have = np.isfinite(v[:, 0])
    if have.all():
        return v[:, 0].copy(), v[:, 1].copy()
    if have.sum() < max(2, len(ep) / 2):
        notes.append(f"no speed/course (RMC, VTG) at {int((~have).sum())} of {len(ep)} epochs: "
                     "no velocity from the log")
        return None, None
    notes.append(f"speed/course missing at {int((~have).sum())} epoch(s): interpolated from "
                 "the neighbouring epochs")
    vn = np.interp(t, t[have], v[have, 0])
    ve = np.interp(t, t[have], v[have, 1])
    return vn, ve
