"""RTKLIB .pos reader: sample and real files, every layout and time format, and refusals."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pymap3d as pm
import pytest

from fusion.io import PosSolution, read_pos
from fusion.timing.timebase import (
    gpst_calendar_to_t_gps_s,
    t_gps_s_to_gpst_calendar,
    t_gps_s_to_week_sow,
)

LLH_HEAD = (
    "%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)"
    "   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio"
)
LINE = (
    "1998/05/14 09:59:{s:02d}.000   48.131418946   11.550087681   568.8921   {q}   7   0.3000"
    "   0.3000   0.6000   0.0000   0.0000   0.0000   1.00    1.2"
)
REF = "% ref pos   :  48.131600000   11.549700000   567.0000"


def _data_lines(path: Path) -> list[str]:
    return [s for s in path.read_text().splitlines() if s.strip() and not s.startswith("%")]


def _calendar(t_gps_s: float) -> str:
    dt = t_gps_s_to_gpst_calendar(t_gps_s)
    return dt.strftime("%Y/%m/%d %H:%M:%S.") + f"{dt.microsecond // 1000:03d}"


def test_sample_llh(sample_dir: Path) -> None:
    path = sample_dir / "rover1_cp.pos"
    lines = _data_lines(path)
    sol = read_pos(path)
    assert isinstance(sol, PosSolution)
    assert sol.n_epochs == len(lines)
    assert sol.layout == "llh"
    assert sol.pos_mode == "Kinematic"
    assert sol.ref_llh == (48.1316, 11.5497, 567.0)
    assert sol.time_system == "GPST"
    first = lines[0].split()
    assert sol.t_gps_s[0] == gpst_calendar_to_t_gps_s(datetime(1998, 5, 14, 9, 59, 8))
    week, sow = t_gps_s_to_week_sow(sol.t_gps_s[0])
    assert (week, sow) == (957, 381548.0)  # as the header's obs start says
    assert sol.lat_deg[0] == float(first[2]) and sol.lon_deg[0] == float(first[3])
    assert sol.h_m[0] == float(first[4])
    assert sol.q.dtype == np.int8 and sol.ns.dtype == np.int16
    assert set(np.unique(sol.q)) <= {1, 2}
    assert sol.q[0] == 2 and sol.q[-1] == 1  # float first, then fixed
    assert sol.sd_n_m[0] == 0.3 and sol.sd_u_m[-1] == 0.01
    assert sol.v_n_m_s is None and not sol.has_velocity
    assert sol.line is not None and sol.line[0] == 9
    assert (np.diff(sol.t_gps_s) >= 1.0).all()  # 1 Hz with outages
    pr = read_pos(sample_dir / "rover1_pr.pos")
    assert pr.pos_mode == "DGPS/DGNSS" and set(np.unique(pr.q)) == {4}


def test_real_with_velocity(real_dir: Path) -> None:
    path = real_dir / "gnss_1934_sf.pos"
    lines = _data_lines(path)
    sol = read_pos(path)
    assert sol.n_epochs == len(lines) == 2197
    assert sol.pos_mode is None and sol.ref_llh is None
    assert sol.t_gps_s[0] == gpst_calendar_to_t_gps_s(
        datetime(2025, 7, 8, 19, 34, 18, 499000, tzinfo=UTC)
    )
    np.testing.assert_allclose(np.diff(sol.t_gps_s), 0.25, atol=1e-6)  # 4 Hz, no gaps
    assert int((sol.q == 1).sum()) == 2189 and int((sol.q == 2).sum()) == 8
    assert sol.ns.min() == 19 and sol.ns.max() == 24
    assert sol.v_n_m_s is not None and sol.v_e_m_s is not None and sol.v_u_m_s is not None
    for k, arr in ((15, sol.v_n_m_s), (16, sol.v_e_m_s), (17, sol.v_u_m_s)):
        np.testing.assert_array_equal(arr, [float(s.split()[k]) for s in lines])
    assert np.hypot(sol.v_n_m_s, sol.v_e_m_s).max() == pytest.approx(16.3, abs=0.1)


def test_3600_lines_read_whole(sample_dir: Path, tmp_path: Path) -> None:
    """An hour of epochs: every one read, in order, one second apart (speed:
    scripts/bench_readers.py)."""
    src = _data_lines(sample_dir / "rover1_cp.pos")
    t0 = 2374 * 604800.0
    out = [LLH_HEAD]
    for i in range(3600):
        tok = src[i % len(src)].split()
        out.append(f"{_calendar(t0 + i)} " + " ".join(tok[2:]))
    p = tmp_path / "long.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    assert sol.n_epochs == 3600
    np.testing.assert_allclose(np.diff(sol.t_gps_s), 1.0, atol=1e-6)


def _pos_from_sample(sample_dir: Path) -> PosSolution:
    return read_pos(sample_dir / "rover1_cp.pos")


def _enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Closed-form ECEF -> ENU rotation (independent of the reader)."""
    p, lam = np.radians(lat_deg), np.radians(lon_deg)
    return np.array(
        [
            [-np.sin(lam), np.cos(lam), 0.0],
            [-np.sin(p) * np.cos(lam), -np.sin(p) * np.sin(lam), np.cos(p)],
            [np.cos(p) * np.cos(lam), np.cos(p) * np.sin(lam), np.sin(p)],
        ]
    )


def _signed_sqrt(v: float) -> float:
    return float(np.sign(v) * np.sqrt(abs(v)))


def test_ecef_layout_roundtrip(sample_dir: Path, tmp_path: Path) -> None:
    ref = _pos_from_sample(sample_dir)
    x, y, z = pm.geodetic2ecef(ref.lat_deg, ref.lon_deg, ref.h_m)
    out = [
        "% ref pos   : 4177894.1234  853668.5678 4731300.0000",
        "%  GPST                   x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)"
        "   sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio",
    ]
    for i in range(ref.n_epochs):
        R = _enu_rotation(ref.lat_deg[i], ref.lon_deg[i])
        P_enu = np.diag([ref.sd_e_m[i] ** 2, ref.sd_n_m[i] ** 2, ref.sd_u_m[i] ** 2])
        P = R.T @ P_enu @ R
        sd = [
            np.sqrt(P[0, 0]),
            np.sqrt(P[1, 1]),
            np.sqrt(P[2, 2]),
            _signed_sqrt(P[0, 1]),
            _signed_sqrt(P[1, 2]),
            _signed_sqrt(P[2, 0]),
        ]
        out.append(
            f"{_calendar(ref.t_gps_s[i])} {x[i]:.6f} {y[i]:.6f} {z[i]:.6f} {ref.q[i]} "
            f"{ref.ns[i]} " + " ".join(f"{v:.9f}" for v in sd) + " 1.00 1.2"
        )
    p = tmp_path / "ecef.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    assert sol.layout == "xyz-ecef"
    np.testing.assert_array_equal(sol.t_gps_s, ref.t_gps_s)
    np.testing.assert_allclose(sol.lat_deg, ref.lat_deg, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.lon_deg, ref.lon_deg, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.h_m, ref.h_m, rtol=0, atol=1e-3)
    for got, want in ((sol.sd_n_m, ref.sd_n_m), (sol.sd_e_m, ref.sd_e_m), (sol.sd_u_m, ref.sd_u_m)):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-8)
    np.testing.assert_array_equal(sol.q, ref.q)
    assert sol.ref_llh is not None
    lat0, lon0, h0 = pm.ecef2geodetic(4177894.1234, 853668.5678, 4731300.0)
    np.testing.assert_allclose(sol.ref_llh, (lat0, lon0, h0), rtol=0, atol=1e-9)


def test_ecef_velocity(real_dir: Path, tmp_path: Path) -> None:
    ref = read_pos(real_dir / "gnss_1934_sf.pos")
    assert ref.v_n_m_s is not None and ref.v_e_m_s is not None and ref.v_u_m_s is not None
    n = 400
    x, y, z = pm.geodetic2ecef(ref.lat_deg[:n], ref.lon_deg[:n], ref.h_m[:n])
    vx, vy, vz = pm.enu2ecefv(
        ref.v_e_m_s[:n], ref.v_n_m_s[:n], ref.v_u_m_s[:n], ref.lat_deg[:n], ref.lon_deg[:n]
    )
    out = [
        "%  GPST x-ecef(m) y-ecef(m) z-ecef(m) Q ns sdx(m) sdy(m) sdz(m) sdxy(m) sdyz(m) "
        "sdzx(m) age(s) ratio vx(m/s) vy(m/s) vz(m/s) sdvx sdvy sdvz sdvxy sdvyz sdvzx"
    ]
    for i in range(n):
        out.append(
            f"{_calendar(ref.t_gps_s[i])} {x[i]:.6f} {y[i]:.6f} {z[i]:.6f} 1 20 0.01 0.01 0.01 "
            f"0 0 0 0 0 {vx[i]:.9f} {vy[i]:.9f} {vz[i]:.9f} 0.05 0.05 0.05 0 0 0"
        )
    p = tmp_path / "ecefv.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    assert sol.v_n_m_s is not None and sol.v_e_m_s is not None and sol.v_u_m_s is not None
    np.testing.assert_allclose(sol.v_n_m_s, ref.v_n_m_s[:n], atol=1e-8)
    np.testing.assert_allclose(sol.v_e_m_s, ref.v_e_m_s[:n], atol=1e-8)
    np.testing.assert_allclose(sol.v_u_m_s, ref.v_u_m_s[:n], atol=1e-8)
    np.testing.assert_allclose(sol.sd_n_m, 0.01, rtol=1e-9)


def test_enu_layout_roundtrip(sample_dir: Path, tmp_path: Path) -> None:
    ref = _pos_from_sample(sample_dir)
    lat0, lon0, h0 = 48.1316, 11.5497, 567.0
    e, n, u = pm.geodetic2enu(ref.lat_deg, ref.lon_deg, ref.h_m, lat0, lon0, h0)
    out = [
        REF,
        "%  GPST               e-baseline(m)  n-baseline(m)  u-baseline(m)   Q  ns   sde(m)"
        "   sdn(m)   sdu(m)  sden(m)  sdnu(m)  sdue(m) age(s)  ratio    ve(m/s)    vn(m/s)"
        "    vu(m/s)      sdve      sdvn      sdvu     sdven     sdvnu     sdvue",
    ]
    for i in range(ref.n_epochs):
        out.append(
            f"{_calendar(ref.t_gps_s[i])} {e[i]:.6f} {n[i]:.6f} {u[i]:.6f} {ref.q[i]} 7 "
            f"{ref.sd_e_m[i]:.4f} {ref.sd_n_m[i]:.4f} {ref.sd_u_m[i]:.4f} 0 0 0 1.0 1.2 "
            f"{i * 0.001:.3f} {-i * 0.002:.3f} 0.5 0 0 0 0 0 0"
        )
    p = tmp_path / "enu.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    assert sol.layout == "enu"
    np.testing.assert_allclose(sol.lat_deg, ref.lat_deg, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.lon_deg, ref.lon_deg, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.h_m, ref.h_m, rtol=0, atol=1e-3)
    np.testing.assert_array_equal(sol.sd_u_m, ref.sd_u_m)
    idx = np.arange(ref.n_epochs)
    assert sol.v_e_m_s is not None and sol.v_n_m_s is not None and sol.v_u_m_s is not None
    np.testing.assert_allclose(sol.v_e_m_s, idx * 0.001, atol=1e-12)  # ve vn vu order
    np.testing.assert_allclose(sol.v_n_m_s, -idx * 0.002, atol=1e-12)
    np.testing.assert_array_equal(sol.v_u_m_s, 0.5)


def test_week_tow_time(sample_dir: Path, tmp_path: Path) -> None:
    ref = _pos_from_sample(sample_dir)
    text = (sample_dir / "rover1_cp.pos").read_text().splitlines()
    out = []
    for s in text:
        if s.startswith("%") or not s.strip():
            out.append(s)
            continue
        tok = s.split()
        t = gpst_calendar_to_t_gps_s(datetime.strptime(" ".join(tok[:2]), "%Y/%m/%d %H:%M:%S.%f"))
        week, sow = t_gps_s_to_week_sow(t)
        out.append(f"{int(week):4d} {float(sow):10.3f} " + " ".join(tok[2:]))
    p = tmp_path / "tow.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    np.testing.assert_array_equal(sol.t_gps_s, ref.t_gps_s)
    np.testing.assert_array_equal(sol.lat_deg, ref.lat_deg)


@pytest.mark.parametrize(("system", "shift_s"), [("UTC", -12.0), ("JST", -12.0 + 9 * 3600)])
def test_utc_and_jst_time_systems(
    sample_dir: Path, tmp_path: Path, system: str, shift_s: float
) -> None:
    ref = _pos_from_sample(sample_dir)
    lines = _data_lines(sample_dir / "rover1_cp.pos")
    out = [LLH_HEAD.replace("GPST", system.ljust(4))]
    for t, s in zip(ref.t_gps_s, lines, strict=True):
        out.append(_calendar(t + shift_s) + " " + " ".join(s.split()[2:]))
    p = tmp_path / "utc.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    assert sol.time_system == system
    np.testing.assert_array_equal(sol.t_gps_s, ref.t_gps_s)  # 12 leap seconds in 1998


def test_leap_second_boundary_inside_a_file(tmp_path: Path) -> None:
    # 2016-12-31 23:59:59 UTC (17 s) -> 2017-01-01 00:00:00 UTC (18 s): 2 s of GPS time apart
    out = [LLH_HEAD.replace("GPST", "UTC ")]
    for stamp in ("2016/12/31 23:59:58.000", "2016/12/31 23:59:59.000", "2017/01/01 00:00:00.000"):
        out.append(stamp + LINE.format(s=0, q=1)[23:])
    p = tmp_path / "leap.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    np.testing.assert_array_equal(np.diff(sol.t_gps_s), [1.0, 2.0])
    assert sol.t_gps_s[2] == gpst_calendar_to_t_gps_s(datetime(2017, 1, 1, 0, 0, 18))


def test_dms_latitude_longitude(sample_dir: Path, tmp_path: Path) -> None:
    ref = _pos_from_sample(sample_dir)
    out = [
        "% ref pos   :  48 07 53.76000   11 32 58.92000   567.0000",
        "%  GPST                  latitude(d'\")   longitude(d'\")  height(m)   Q  ns   sdn(m)"
        "   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio",
    ]

    def dms(v: float) -> str:
        a = abs(v)
        d, m = int(a), int((a - int(a)) * 60)
        s = (a - d - m / 60.0) * 3600.0
        return f"{'-' if v < 0 else ''}{d} {m:02d} {s:011.8f}"

    for i in range(ref.n_epochs):
        out.append(
            f"{_calendar(ref.t_gps_s[i])} {dms(ref.lat_deg[i])} {dms(-ref.lon_deg[i])} "
            f"{ref.h_m[i]:.4f} {ref.q[i]} 7 0.3 0.3 0.6 0 0 0 1 1.2"
        )
    p = tmp_path / "dms.pos"
    p.write_text("\n".join(out) + "\n")
    sol = read_pos(p)
    np.testing.assert_allclose(sol.lat_deg, ref.lat_deg, rtol=0, atol=1e-11)
    np.testing.assert_allclose(sol.lon_deg, -ref.lon_deg, rtol=0, atol=1e-11)
    assert sol.ref_llh == pytest.approx((48.1316, 11.5497, 567.0), abs=1e-12)


def test_negative_zero_degrees_in_dms(tmp_path: Path) -> None:
    head = LLH_HEAD.replace("latitude(deg)", "latitude(d'\")").replace(
        "longitude(deg)", "longitude(d'\")"
    )
    p = tmp_path / "z.pos"
    p.write_text(
        head + "\n1998/05/14 09:59:08.000 -0 30 00.0 -0 15 00.0 500.0 1 7 0.1 0.1 0.1 0 0 0 1 9\n"
    )
    sol = read_pos(p)
    assert sol.lat_deg[0] == -0.5 and sol.lon_deg[0] == -0.25


def test_no_column_header_defaults_to_llh(sample_dir: Path, tmp_path: Path) -> None:
    lines = _data_lines(sample_dir / "rover1_cp.pos")
    p = tmp_path / "bare.pos"
    p.write_text("\n".join(lines) + "\n")
    sol = read_pos(p)
    ref = _pos_from_sample(sample_dir)
    np.testing.assert_array_equal(sol.lat_deg, ref.lat_deg)
    assert sol.line is not None and sol.line[0] == 1


def _file(tmp_path: Path, *lines: str) -> Path:
    p = tmp_path / "bad.pos"
    p.write_text("\n".join(lines) + "\n")
    return p


GOOD = [LINE.format(s=s, q=1) for s in range(8, 12)]


def _replace_token(line: str, k: int, value: str) -> str:
    tok = line.split()
    tok[k] = value
    return " ".join(tok)


@pytest.mark.parametrize(
    ("lines", "line", "field", "match"),
    [
        ([REF, LLH_HEAD], None, None, "no solution epochs"),
        ([LLH_HEAD, *GOOD[:2], GOOD[2] + " 7"], 4, "column 16", "found 16"),
        ([LLH_HEAD, *GOOD[:2], GOOD[2].rsplit(maxsplit=1)[0]], 4, "ratio", "found 14"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 4, "abc")], 3, "height(m)", "not a number"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 3, "nan")], 3, "longitude(deg)", "not finite"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 5, "0")], 3, "Q", "1..6"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 5, "7")], 3, "Q", "1..6"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 5, "1.5")], 3, "Q", "1..6"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 6, "-1")], 3, "ns", "0..32767"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 7, "-0.3")], 3, "sdn(m)", "negative"),
        ([LLH_HEAD, GOOD[0], _replace_token(GOOD[1], 2, "91.0")], 3, "latitude(deg)", "beyond 90"),
        ([LLH_HEAD, *GOOD[:3], GOOD[2]], 5, "GPST", "repeats"),
        ([LLH_HEAD, GOOD[0], GOOD[2], GOOD[1]], 4, "GPST", "goes back 1.000 s"),
        ([LLH_HEAD, GOOD[0], GOOD[1].replace("1998/05/14", "1998/13/14")], 3, "GPST", "month"),
        ([LLH_HEAD, GOOD[0], GOOD[1].replace("1998/05/14", "1998/02/30")], 3, "GPST", "day"),
        ([LLH_HEAD, GOOD[0], GOOD[1].replace("09:59:09", "09:61:09")], 3, "GPST", "minute"),
        ([LLH_HEAD, GOOD[0], GOOD[1].replace("09:59:09.000", "09:59:60.000")], 3, "GPST", "second"),
        (
            [LLH_HEAD, GOOD[0], GOOD[1].replace("1998/05/14", "1998-05-14")],
            3,
            "GPST",
            "not yyyy/mm/dd",
        ),
        (
            [LLH_HEAD, GOOD[0], GOOD[1].replace("09:59:09.000", "09:59;09.000")],
            3,
            "GPST",
            "not hh:mm:ss",
        ),
        (
            [LLH_HEAD.replace("latitude(deg)", "northing(m)   "), *GOOD],
            1,
            "columns",
            "unknown layout",
        ),
        ([LLH_HEAD.replace(" Q ", " q "), *GOOD], 1, "Q", "without column"),
        (
            [
                "%  GPST e-baseline(m) n-baseline(m) u-baseline(m) Q ns sde(m) sdn(m) sdu(m) "
                "sden(m) sdnu(m) sdue(m) age(s) ratio",
                *GOOD,
            ],
            1,
            "ref pos",
            "needs the header",
        ),
        (["% ref pos   :  48.1 11.5", LLH_HEAD, *GOOD], 1, "ref pos", "found 2 values"),
        (["% ref pos   :  48.1 x 11.5", LLH_HEAD, *GOOD], 1, "ref pos", "not numbers"),
        (
            [
                "%  GPST x-ecef(m) y-ecef(m) z-ecef(m) Q ns sdx(m) sdy(m) sdz(m) sdxy(m) sdyz(m) "
                "sdzx(m) age(s) ratio",
                *GOOD,
            ],
            2,
            "x-ecef(m)",
            "earth's surface",
        ),
        (
            [LLH_HEAD, "957 381548.0" + GOOD[0][23:], "957 604800.0" + GOOD[0][23:]],
            3,
            "GPST",
            "time of week",
        ),
    ],
)
def test_errors(
    tmp_path: Path, raises_at, lines: list[str], line: int | None, field: str | None, match: str
) -> None:
    p = _file(tmp_path, *lines)
    raises_at(
        lambda: read_pos(p, display_name="rover1.pos"),
        file="rover1.pos",
        line=line,
        field=field,
        match=match,
    )


def test_binary_and_empty(tmp_path: Path, raises_at) -> None:
    p = tmp_path / "x.pos"
    p.write_bytes(b"%  GPST\n\x00\x01\x02")
    raises_at(lambda: read_pos(p, display_name="x.pos"), file="x.pos", line=2, match="NUL")
    p.write_bytes(b"")
    raises_at(lambda: read_pos(p, display_name="x.pos"), file="x.pos", match="no solution")


def test_calendar_helper_consistency() -> None:
    """The vectorised calendar -> t_gps_s conversion agrees with timebase across years."""
    t0 = gpst_calendar_to_t_gps_s(datetime(1980, 1, 6))
    days = np.arange(0, 80 * 366, 97)
    from fusion.io._pos_time import calendar_to_t_gps_s

    dts = [datetime(1980, 1, 6) + timedelta(days=int(d), seconds=12345.5) for d in days]
    cols = np.array(
        [[d.year, d.month, d.day, d.hour, d.minute, d.second + d.microsecond / 1e6] for d in dts]
    )
    got = calendar_to_t_gps_s(cols, np.arange(len(dts)), "x", "GPST")
    want = np.array([gpst_calendar_to_t_gps_s(d) for d in dts]) - t0
    np.testing.assert_array_equal(got, want)
