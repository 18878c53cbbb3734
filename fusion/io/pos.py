"""RTKLIB ``.pos`` solution reader (docs/formats.md, docs/real-data.md).

The header tells the layout: its column line (``%  GPST  latitude(deg) ...``) names the
time system (GPST, UTC or JST) and the position columns: geodetic (``latitude(deg)``, or
``latitude(d'")`` for degrees minutes seconds), ECEF (``x-ecef(m)``) or ENU baseline
(``e-baseline(m)``, relative to the header's ``ref pos``), with optional velocity columns.
Times are ``yyyy/mm/dd hh:mm:ss.sss`` or ``week tow``. Everything is returned as geodetic
WGS84 latitude/longitude/height (via pymap3d) with north/east/up standard deviations and
velocities, on the ``t_gps_s`` time base.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pymap3d as pm

from fusion.errors import InputFormatError
from fusion.io._common import (
    _TO_BLANK,
    PathLike,
    decode_text,
    display,
    parse_table_lines,
    read_bytes,
)
from fusion.io._pos_time import calendar_to_t_gps_s, to_gps_scale, week_tow_to_t_gps_s

F64 = npt.NDArray[np.float64]

_POS_COLUMNS = {
    "llh": ("latitude", "longitude", "height"),
    "xyz-ecef": ("x-ecef", "y-ecef", "z-ecef"),
    "enu": ("e-baseline", "n-baseline", "u-baseline"),
}
_SD_COLUMNS = {
    "llh": ("sdn", "sde", "sdu"),
    "xyz-ecef": ("sdx", "sdy", "sdz"),
    "enu": ("sdn", "sde", "sdu"),
}
_VEL_COLUMNS = {
    "llh": ("vn", "ve", "vu"),
    "xyz-ecef": ("vx", "vy", "vz"),
    "enu": ("vn", "ve", "vu"),
}
_DEFAULT_HEADER = [
    "latitude(deg)",
    "longitude(deg)",
    "height(m)",
    "Q",
    "ns",
    "sdn(m)",
    "sde(m)",
    "sdu(m)",
    "sdne(m)",
    "sdeu(m)",
    "sdun(m)",
    "age(s)",
    "ratio",
]
_DEFAULT_VEL = ["vn(m/s)", "ve(m/s)", "vu(m/s)", "sdvn", "sdve", "sdvu", "sdvne", "sdveu", "sdvun"]
TIME_SYSTEMS = ("GPST", "UTC", "JST")
_CALENDAR_RE = re.compile(r"\d{4}/\d{1,2}/\d{1,2}")


@dataclass(frozen=True)
class PosSolution:
    """One RTKLIB solution file, one entry an epoch, on the ``t_gps_s`` time base."""

    t_gps_s: F64
    lat_deg: F64
    lon_deg: F64
    h_m: F64
    q: npt.NDArray[np.int8]
    ns: npt.NDArray[np.int16]
    sd_n_m: F64
    sd_e_m: F64
    sd_u_m: F64
    v_n_m_s: F64 | None
    v_e_m_s: F64 | None
    v_u_m_s: F64 | None
    layout: str  # 'llh', 'xyz-ecef' or 'enu'
    pos_mode: str | None
    ref_llh: tuple[float, float, float] | None
    time_system: str = "GPST"
    age_s: F64 | None = None
    ratio: F64 | None = None
    line: npt.NDArray[np.int64] | None = None  # 1-based line of each epoch, for messages
    source: str = ""

    @property
    def n_epochs(self) -> int:
        return int(self.t_gps_s.shape[0])

    @property
    def has_velocity(self) -> bool:
        return self.v_n_m_s is not None


def _key(column: str) -> str:
    """'sdn(m)' -> 'sdn', "latitude(d'\\")" -> 'latitude'."""
    return column.split("(", 1)[0]


@dataclass
class _Header:
    pos_mode: str | None = None
    ref_llh: tuple[float, float, float] | None = None
    columns: list[str] | None = None
    time_system: str = "GPST"
    column_line: int | None = None


def _ref_pos(tokens: list[str], name: str, lineno: int) -> tuple[float, float, float]:
    def fail(msg: str) -> InputFormatError:
        return InputFormatError(msg, file=name, line=lineno, field="ref pos")

    try:
        v = [float(t) for t in tokens]
    except ValueError:
        raise fail(f"not numbers: {' '.join(tokens)}") from None
    if not np.isfinite(v).all():
        raise fail("not finite")
    if len(v) == 7:  # d m s  d m s  h
        v = [_dms(v[0], v[1], v[2], tokens[0]), _dms(v[3], v[4], v[5], tokens[3]), v[6]]
    elif len(v) != 3:
        raise fail(f"expected lat lon h or x y z, found {len(v)} values")
    if np.hypot(np.hypot(v[0], v[1]), v[2]) > 1.0e6:  # ECEF metres
        lat, lon, h = pm.ecef2geodetic(v[0], v[1], v[2])
        return float(lat), float(lon), float(h)
    if not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180):
        raise fail(f"latitude/longitude {v[0]} {v[1]} out of range")
    return v[0], v[1], v[2]


def _dms(d: float, m: float, s: float, deg_token: str) -> float:
    sign = -1.0 if deg_token.strip().startswith("-") else 1.0
    return sign * (abs(d) + m / 60.0 + s / 3600.0)


def _parse_header(lines: list[str], name: str) -> _Header:
    head = _Header()
    for i, raw in enumerate(lines):
        if not raw.lstrip().startswith("%"):
            continue
        text = raw.lstrip()[1:].strip()
        lower = text.lower()
        if lower.startswith("pos mode") and ":" in text:
            head.pos_mode = text.split(":", 1)[1].strip() or None
        elif lower.startswith("ref pos") and ":" in text:
            head.ref_llh = _ref_pos(text.split(":", 1)[1].split(), name, i + 1)
        else:
            tokens = text.translate(_TO_BLANK).split()
            if tokens and tokens[0] in TIME_SYSTEMS and len(tokens) > 1:
                head.time_system, head.columns, head.column_line = tokens[0], tokens[1:], i + 1
    return head


def _layout(columns: list[str], name: str, line: int | None) -> tuple[str, bool]:
    keys = [_key(c) for c in columns]
    for layout, pos in _POS_COLUMNS.items():
        if pos[0] in keys:
            missing = [k for k in (*pos, "Q", "ns", *_SD_COLUMNS[layout]) if k not in keys]
            if missing:
                raise InputFormatError(
                    f"{layout} layout without column(s) {', '.join(missing)}",
                    file=name,
                    line=line,
                    field=missing[0],
                )
            dms = layout == "llh" and "deg" not in columns[keys.index("latitude")]
            return layout, dms
    raise InputFormatError(
        f"unknown layout: no latitude(deg), x-ecef(m) or e-baseline(m) column in "
        f"{' '.join(columns)}",
        file=name,
        line=line,
        field="columns",
    )


_DATE_RE = re.compile(r"\d{4}/\d{1,2}/\d{1,2}")
_TIME_RE = re.compile(r"\d{1,2}:\d{1,2}:\d{1,2}(\.\d*)?")


def _prescan(lines: list[str], head: _Header, calendar: bool, dms: bool, name: str) -> None:
    """Field count and date/time form of every data line, in the file's own fields (date
    and time as 2 columns); the numbers are checked by the table parse after this."""
    assert head.columns is not None
    names = (
        [f"{head.time_system} date", f"{head.time_system} time"] if calendar else ["week", "tow"]
    )
    for c in head.columns:
        names += [c] * (3 if dms and _key(c) in ("latitude", "longitude") else 1)
    for i, s in enumerate(lines):
        if not s.strip() or s.lstrip().startswith("%"):
            continue
        tok = s.translate(_TO_BLANK).split()
        if calendar and _DATE_RE.fullmatch(tok[0]) is None:
            raise InputFormatError(
                f"date {tok[0]!r} is not yyyy/mm/dd", file=name, line=i + 1, field=head.time_system
            )
        if calendar and len(tok) > 1 and _TIME_RE.fullmatch(tok[1]) is None:
            raise InputFormatError(
                f"time {tok[1]!r} is not hh:mm:ss.sss",
                file=name,
                line=i + 1,
                field=head.time_system,
            )
        if len(tok) != len(names):
            field = names[len(tok)] if len(tok) < len(names) else f"column {len(names) + 1}"
            raise InputFormatError(
                f"expected {len(names)} fields ({' '.join(names)}), found {len(tok)}",
                file=name,
                line=i + 1,
                field=field,
            )


def _check_range(
    ok: npt.NDArray[np.bool_], lines: npt.NDArray[np.int64], name: str, field: str, what: str
) -> None:
    if not ok.all():
        i = int(np.argmin(ok))
        raise InputFormatError(what, file=name, line=int(lines[i]), field=field)


def _int_column(
    values: F64, lines: npt.NDArray[np.int64], name: str, field: str, lo: int, hi: int
) -> F64:
    ok = (values == np.round(values)) & (values >= lo) & (values <= hi)
    if not ok.all():
        i = int(np.argmin(ok))
        raise InputFormatError(
            f"{values[i]:g} is not an integer in {lo}..{hi}",
            file=name,
            line=int(lines[i]),
            field=field,
        )
    return values


def read_pos(path: PathLike, display_name: str | None = None) -> PosSolution:
    """Read an RTKLIB .pos file (llh, xyz-ecef or enu layout; GPST, UTC or JST)."""
    name = display(path, display_name)
    raw = read_bytes(path, name)
    text = decode_text(raw, name)
    lines = text.split("\n")
    head = _parse_header(lines, name)
    first = next(
        (i for i, s in enumerate(lines) if s.strip() and not s.lstrip().startswith("%")), None
    )
    if first is None:
        raise InputFormatError("no solution epochs (only header lines)", file=name)
    calendar = _CALENDAR_RE.match(lines[first].strip()) is not None
    if head.columns is None:  # no column header: RTKLIB's default llh columns
        n_tok = len(lines[first].split())
        head.columns = _DEFAULT_HEADER + (_DEFAULT_VEL if n_tok == 24 else [])
    layout, dms = _layout(head.columns, name, head.column_line)

    fields: list[str] = [head.time_system] * (6 if calendar else 2)
    for c in head.columns:
        fields += [c] * (3 if dms and _key(c) in ("latitude", "longitude") else 1)
    body = "\n".join("" if s.lstrip().startswith("%") else s for s in lines)
    if calendar:
        body = body.replace("/", " ").replace(":", " ")
    _prescan(lines, head, calendar, dms, name)
    values, line_no = parse_table_lines(body, name=name, field_names=fields, what="values")

    ncol_time = 6 if calendar else 2
    if calendar:
        t = calendar_to_t_gps_s(values[:, :6], line_no, name, head.time_system)
    else:
        t = week_tow_to_t_gps_s(values[:, 0], values[:, 1], line_no, name, head.time_system)
    t = to_gps_scale(t, head.time_system)
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0)) + 1
        kind = "repeats" if dt[i - 1] == 0 else f"goes back {-dt[i - 1]:.3f} s from"
        raise InputFormatError(
            f"epoch time {kind} the previous epoch (line {int(line_no[i - 1])}); "
            "epochs must increase",
            file=name,
            line=int(line_no[i]),
            field=head.time_system,
        )

    col: dict[str, F64] = {}
    k = ncol_time
    for c in head.columns:
        width = 3 if dms and _key(c) in ("latitude", "longitude") else 1
        if width == 3:
            d, m, s = values[:, k], values[:, k + 1], values[:, k + 2]
            sign = np.where(np.signbit(d), -1.0, 1.0)
            col[_key(c)] = sign * (np.abs(d) + m / 60.0 + s / 3600.0)
        else:
            col[_key(c)] = values[:, k]
        k += width
    full = {_key(c): c for c in head.columns}

    q = _int_column(col["Q"], line_no, name, full["Q"], 1, 6).astype(np.int8)
    ns = _int_column(col["ns"], line_no, name, full["ns"], 0, 32767).astype(np.int16)
    lat, lon, h, sd_n, sd_e, sd_u, vel = _geodetic(layout, col, full, head, line_no, name)
    extra = {key: col.get(key) for key in ("age", "ratio")}
    arrays = [t, lat, lon, h, q, ns, sd_n, sd_e, sd_u, *vel, *extra.values(), line_no]
    for a in arrays:
        if a is not None:
            a.setflags(write=False)
    return PosSolution(
        t_gps_s=t,
        lat_deg=lat,
        lon_deg=lon,
        h_m=h,
        q=q,
        ns=ns,
        sd_n_m=sd_n,
        sd_e_m=sd_e,
        sd_u_m=sd_u,
        v_n_m_s=vel[0],
        v_e_m_s=vel[1],
        v_u_m_s=vel[2],
        layout=layout,
        pos_mode=head.pos_mode,
        ref_llh=head.ref_llh,
        time_system=head.time_system,
        age_s=extra["age"],
        ratio=extra["ratio"],
        line=line_no,
        source=name,
    )


def _geodetic(
    layout: str,
    col: dict[str, F64],
    full: dict[str, str],
    head: _Header,
    line_no: npt.NDArray[np.int64],
    name: str,
) -> tuple[F64, F64, F64, F64, F64, F64, tuple[F64 | None, F64 | None, F64 | None]]:
    """Positions, north/east/up sd and velocities of any layout."""
    for key in _SD_COLUMNS[layout]:
        _check_range(col[key] >= 0, line_no, name, full[key], "negative standard deviation")
    vel: tuple[F64 | None, F64 | None, F64 | None]
    vkeys = _VEL_COLUMNS[layout]
    has_vel = all(k in col for k in vkeys)
    if layout == "llh":
        lat, lon, h = col["latitude"], col["longitude"], col["height"]
        _check_range(np.abs(lat) <= 90, line_no, name, full["latitude"], "latitude beyond 90 deg")
        _check_range(
            np.abs(lon) <= 180, line_no, name, full["longitude"], "longitude beyond 180 deg"
        )
        sd = (col["sdn"], col["sde"], col["sdu"])
        vel = (col["vn"], col["ve"], col["vu"]) if has_vel else (None, None, None)
        return lat, lon, h, *sd, vel
    if layout == "enu":
        if head.ref_llh is None:
            raise InputFormatError(
                "enu baseline layout needs the header's 'ref pos' line",
                file=name,
                line=head.column_line,
                field="ref pos",
            )
        lat, lon, h = pm.enu2geodetic(
            col["e-baseline"], col["n-baseline"], col["u-baseline"], *head.ref_llh
        )
        sd = (col["sdn"], col["sde"], col["sdu"])
        vel = (col["vn"], col["ve"], col["vu"]) if has_vel else (None, None, None)
        return np.asarray(lat), np.asarray(lon), np.asarray(h), *sd, vel
    x, y, z = col["x-ecef"], col["y-ecef"], col["z-ecef"]
    r = np.sqrt(x * x + y * y + z * z)
    _check_range(
        (r > 6.0e6) & (r < 7.0e6),
        line_no,
        name,
        full["x-ecef"],
        "ECEF position not near the earth's surface (|r| outside 6000..7000 km)",
    )
    lat, lon, h = (np.asarray(a) for a in pm.ecef2geodetic(x, y, z))
    sd_n, sd_e, sd_u = _ecef_sd_to_neu(col, lat, lon)
    if has_vel:
        ve, vn, vu = pm.ecef2enuv(col["vx"], col["vy"], col["vz"], lat, lon)
        vel = (
            np.asarray(vn),
            np.asarray(ve),
            np.asarray(vu),
        )
    else:
        vel = (None, None, None)
    return lat, lon, h, sd_n, sd_e, sd_u, vel


def _ecef_sd_to_neu(col: dict[str, F64], lat: F64, lon: F64) -> tuple[F64, F64, F64]:
    """ECEF covariance (RTKLIB sdxy etc. are signed square roots) rotated to east/north/up."""
    n = lat.shape[0]
    P = np.zeros((n, 3, 3))
    for i, key in enumerate(("sdx", "sdy", "sdz")):
        P[:, i, i] = col[key] ** 2
    for (i, j), key in (((0, 1), "sdxy"), ((1, 2), "sdyz"), ((2, 0), "sdzx")):
        if key in col:
            c = col[key]
            P[:, i, j] = P[:, j, i] = np.sign(c) * c * c
    # rows of R: ECEF unit vectors expressed in e, n, u (pymap3d does the rotation)
    R = np.empty((n, 3, 3))
    for j in range(3):
        unit = [np.full(n, 1.0 if j == m else 0.0) for m in range(3)]
        R[:, :, j] = np.stack(pm.ecef2enuv(*unit, lat, lon), axis=-1)
    P_enu = R @ P @ np.transpose(R, (0, 2, 1))
    sd = np.sqrt(np.clip(np.diagonal(P_enu, axis1=1, axis2=2), 0.0, None))
    return sd[:, 1].copy(), sd[:, 0].copy(), sd[:, 2].copy()
