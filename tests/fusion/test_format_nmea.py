"""The imu-log-nmea format (fusion.formats.nmea_log): an IMU log whose GNSS is an NMEA 0183 log.

drive_0708's RTKLIB solution is written out here as NMEA (RMC + GGA + GST per epoch, with an
ignored GSA, a proprietary sentence and one corrupt GST line among them) and the NMEA bundle
must give the .pos bundle's track and solution; a simulated recording (fusion.simulate) is
written as an IMU CSV + NMEA and solved against its truth.
"""

from __future__ import annotations

import json
import math
import shutil
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest
from drive_0708_example import BUNDLE

from fusion.config import parse_config
from fusion.errors import InputFormatError
from fusion.formats import describe, detect, entry_for, load_recording, preprocess
from fusion.formats.nmea_log import BUNDLE_FILE, FORMAT, NmeaImuLogBundle
from fusion.io import PosSolution, read_nmea, read_pos
from fusion.io.nmea import KNOT_M_S, nmea_checksum
from fusion.pipeline import Preprocessed, load_truth, solve
from fusion.simulate import SimParams, simulate_run
from fusion.timing.timebase import GPS_EPOCH, gps_minus_utc_s, t_gps_s_to_gpst_calendar

Q_TO_GGA = {1: 4, 2: 5, 4: 2, 5: 1}
GEOID_SEPARATION_M = -16.789


def _s(body: str) -> str:
    return f"${body}*{nmea_checksum(body)}"


def _angle(v: float, deg_digits: int, hemis: str) -> str:
    a = abs(v)
    d = math.floor(a)
    minutes = (a - d) * 60.0
    text = f"{d:0{deg_digits}d}{minutes:011.8f}"  # 8 decimals of minutes: 1.9e-9 deg
    return f"{text},{hemis[0] if v >= 0 else hemis[1]}"


def nmea_from_solution(sol: PosSolution, *, with_gst: bool = True,
                       hdop: float = 0.7) -> list[str]:
    """RMC, GGA (and GST) sentences of every epoch of a solution, in UTC."""
    out: list[str] = []
    for k in range(sol.n_epochs):
        gpst = t_gps_s_to_gpst_calendar(float(sol.t_gps_s[k]))
        utc = gpst - timedelta(seconds=gps_minus_utc_s(gpst))
        utc = GPS_EPOCH + timedelta(milliseconds=round((utc - GPS_EPOCH).total_seconds() * 1e3))
        hms = utc.strftime("%H%M%S") + f".{utc.microsecond // 1000:03d}"
        ddmmyy = utc.strftime("%d%m%y")
        lat = _angle(float(sol.lat_deg[k]), 2, "NS")
        lon = _angle(float(sol.lon_deg[k]), 3, "EW")
        speed = course = ""
        if sol.v_n_m_s is not None and sol.v_e_m_s is not None:
            vn, ve = float(sol.v_n_m_s[k]), float(sol.v_e_m_s[k])
            speed = f"{math.hypot(vn, ve) / KNOT_M_S:.5f}"
            if math.hypot(vn, ve) > 0:
                course = f"{math.degrees(math.atan2(ve, vn)) % 360.0:.4f}"
        out.append(_s(f"GNRMC,{hms},A,{lat},{lon},{speed},{course},{ddmmyy},,,D"))
        alt = float(sol.h_m[k]) - GEOID_SEPARATION_M
        out.append(_s(f"GNGGA,{hms},{lat},{lon},{Q_TO_GGA[int(sol.q[k])]},{int(sol.ns[k]):02d},"
                      f"{hdop:.1f},{alt:.4f},M,{GEOID_SEPARATION_M:.3f},M,1.0,0000"))
        if with_gst:
            out.append(_s(f"GNGST,{hms},0.5,{sol.sd_n_m[k]:.5f},{sol.sd_e_m[k]:.5f},0.0,"
                          f"{sol.sd_n_m[k]:.5f},{sol.sd_e_m[k]:.5f},{sol.sd_u_m[k]:.5f}"))
    return out


# --------------------------------------------------------------------------- registry


def test_the_registry_lists_the_format() -> None:
    d = next(x for x in describe() if x["name"] == "imu-log-nmea")
    assert d["metadata_file"] == BUNDLE_FILE == "imulog-nmea.json"
    assert d["format"] == FORMAT == "imu-log-nmea/1"
    roles = {r["key"]: r["required"] for r in d["roles"]}
    assert roles == {"imu_file": True, "nmea_file": True, "tag_file": False}
    names = [f["name"] for f in d["fields"]]
    assert "columns" in names and "mounting_rpy_deg" in names and "nmea_strict" in names
    json.dumps(d)  # what GET /api/v1/formats returns must be JSON


# --------------------------------------------------------------------------- drive_0708


DRIVE_FILES = ("imu_1934.csv", "imu_1934.csv.tag", "gnss_1934_sf.pos")


@pytest.fixture(scope="module")
def drive_folders(real_drive_dir: Path, tmp_path_factory: pytest.TempPathFactory,
                  ) -> tuple[Path, Path, int]:
    """(.pos bundle folder, NMEA bundle folder, line of the corrupt GST sentence)."""
    pos_dir = tmp_path_factory.mktemp("drive_pos")
    nmea_dir = tmp_path_factory.mktemp("drive_nmea")
    for f in DRIVE_FILES:
        shutil.copy(real_drive_dir / f, pos_dir / f)
    for f in DRIVE_FILES[:2]:
        shutil.copy(real_drive_dir / f, nmea_dir / f)
    (pos_dir / "imulog.json").write_text(json.dumps(BUNDLE))
    lines = nmea_from_solution(read_pos(real_drive_dir / "gnss_1934_sf.pos"))
    # what real logs carry besides: another sentence, a proprietary one, a corrupt line
    lines.insert(3, _s("GNGSA,A,3,05,13,15,18,24,29,,,,,,,1.2,0.7,1.0,1"))
    lines.insert(4, _s("PUBX,00,193400.50,4005.79761,N"))
    k_bad = [i for i, s in enumerate(lines) if "GST" in s][100]  # its epoch keeps GGA, RMC
    lines[k_bad] = lines[k_bad].replace(",0.5,", ",0.6,")  # checksum no longer matches
    (nmea_dir / "gnss_1934.nmea").write_text("\r\n".join(lines) + "\r\n")
    doc = {k: v for k, v in BUNDLE.items() if k != "pos_file"}
    doc.update({"format": FORMAT, "nmea_file": "gnss_1934.nmea"})
    (nmea_dir / BUNDLE_FILE).write_text(json.dumps(doc))
    return pos_dir, nmea_dir, k_bad + 1


@pytest.fixture(scope="module")
def drive_pre(drive_folders: tuple[Path, Path, int]) -> tuple[Preprocessed, Preprocessed]:
    pos_dir, nmea_dir, _ = drive_folders
    return preprocess(load_recording(pos_dir)), preprocess(load_recording(nmea_dir))


def test_drive_nmea_reads_the_pos_epochs(drive_folders: tuple[Path, Path, int]) -> None:
    pos_dir, nmea_dir, bad_line = drive_folders
    pos = read_pos(pos_dir / "gnss_1934_sf.pos")
    log = read_nmea(nmea_dir / "gnss_1934.nmea", display_name="gnss_1934.nmea")
    sol = log.solution
    assert sol.n_epochs == pos.n_epochs == 2197
    np.testing.assert_allclose(sol.t_gps_s, pos.t_gps_s, rtol=0, atol=1e-6)  # UTC + 18 s
    np.testing.assert_allclose(sol.lat_deg, pos.lat_deg, rtol=0, atol=2e-9)
    np.testing.assert_allclose(sol.lon_deg, pos.lon_deg, rtol=0, atol=2e-9)
    np.testing.assert_allclose(sol.h_m, pos.h_m, rtol=0, atol=1e-6)  # altitude + separation
    np.testing.assert_array_equal(sol.q, pos.q)  # 2189 fixed, 8 float
    assert np.count_nonzero(sol.q == 2) == 8
    assert sol.v_n_m_s is not None and sol.v_e_m_s is not None and pos.v_n_m_s is not None
    assert pos.v_e_m_s is not None
    np.testing.assert_allclose(sol.v_n_m_s, pos.v_n_m_s, rtol=0, atol=1e-4)
    np.testing.assert_allclose(sol.v_e_m_s, pos.v_e_m_s, rtol=0, atol=1e-4)
    # every epoch's sd from its GST but the one whose GST line is corrupt: from HDOP there
    assert log.skipped == ((bad_line, log.skipped[0][1]),)
    assert "checksum" in log.skipped[0][1]
    k = int(np.flatnonzero(~log.sd_from_gst)[0])
    assert np.count_nonzero(~log.sd_from_gst) == 1
    assert sol.sd_n_m[k] == pytest.approx(0.7 * 0.02 / math.sqrt(2))
    np.testing.assert_allclose(np.delete(sol.sd_n_m, k), np.delete(pos.sd_n_m, k), atol=1e-5)
    assert log.counts["GGA"] == log.counts["RMC"] == 2197 and log.counts["ignored"] == 2


def test_drive_nmea_bundle_gives_the_pos_track(
        drive_folders: tuple[Path, Path, int],
        drive_pre: tuple[Preprocessed, Preprocessed]) -> None:
    _, nmea_dir, bad_line = drive_folders
    assert detect(nmea_dir).name == "imu-log-nmea"
    rec = load_recording(nmea_dir)
    assert isinstance(rec, NmeaImuLogBundle) and entry_for(rec).name == "imu-log-nmea"
    a, b = drive_pre
    ta, tb = a.tracks["carrier_phase"], b.tracks["carrier_phase"]
    np.testing.assert_allclose(tb.t_gps_s, ta.t_gps_s, rtol=0, atol=1e-6)
    # base = first epoch; positions moved to the IMU through the lever arm like the .pos's
    np.testing.assert_allclose(tb.p_ned_m, ta.p_ned_m, rtol=0, atol=1e-4)  # measured 4e-8 m
    np.testing.assert_allclose(tb.v_ned_m_s[:, :2], ta.v_ned_m_s[:, :2], rtol=0, atol=1e-3)
    assert np.all(np.isnan(tb.v_ned_m_s[:, 2]))  # NMEA has no vertical velocity
    np.testing.assert_array_equal(tb.q, ta.q)
    # the same time base: tag, logger delay and the residual offset estimated from the course
    sa, sb = a.report["sync"], b.report["sync"]
    assert sb["residual_offset_s"] == pytest.approx(sa["residual_offset_s"], abs=1e-3)
    np.testing.assert_allclose(b.t_gps_s, a.t_gps_s, rtol=0, atol=1e-3)
    np.testing.assert_allclose(b.imu.f_b_m_s2, a.imu.f_b_m_s2, rtol=0, atol=1e-3)
    # the report says where the GNSS came from and what was skipped
    assert b.report["recording"]["bundle"]["format"] == FORMAT
    assert b.report["recording"]["nmea_file"] == "gnss_1934.nmea"
    nm = b.report["gps"]["carrier_phase"]["nmea"]
    assert nm["n_skipped"] == 1 and nm["skipped_lines"][0]["line"] == bad_line
    assert any(f"line {bad_line}" in n for n in b.report["notes"])


def test_drive_nmea_solve_matches_the_pos_solve(
        drive_pre: tuple[Preprocessed, Preprocessed]) -> None:
    cfg = parse_config({"update": {"every_s": 4}})
    a, b = (solve(p, cfg) for p in drive_pre)
    d = np.hypot(b.series["fused_north_m"] - a.series["fused_north_m"],
                 b.series["fused_east_m"] - a.series["fused_east_m"])
    assert np.all(np.isfinite(d))
    assert float(np.max(d)) < 0.005, float(np.max(d))  # measured 1.4e-5 m
    wa, wb = a.metrics["withheld"]["fused"], b.metrics["withheld"]["fused"]
    assert wb["n_epochs"] == wa["n_epochs"] > 1500
    assert wb["rms_m"] == pytest.approx(wa["rms_m"], abs=0.005)


# --------------------------------------------------------------------------- errors


def _doc(**changes: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {"format": FORMAT, "imu_file": "imu.csv", "nmea_file": "gnss.nmea",
                           "time_offset_s": 1.0e9,
                           "columns": {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5,
                                       "time_s": 6}}
    doc.update(changes)
    return {k: v for k, v in doc.items() if v is not None}


@pytest.mark.parametrize(("changes", "field"), [
    ({"format": "imu-log/1"}, "format"),
    ({"nmea_file": None}, "nmea_file"),
    ({"pos_file": "gnss.pos"}, "pos_file"),
    ({"nmea_strict": "yes"}, "nmea_strict"),
    ({"nmea_file": "other.nmea"}, "nmea_file"),
    ({"nmea_file": "../gnss.nmea"}, "nmea_file"),
    ({"tag_file": "imu.tag"}, "tag_file"),
    ({"acc_unit": "mg"}, "acc_unit"),
])
def test_bad_bundles_name_the_field(tmp_path: Path, changes: dict[str, Any], field: str) -> None:
    (tmp_path / "imu.csv").write_text("0,0,1,0,0,0,0\n")
    (tmp_path / "gnss.nmea").write_text("\n")
    (tmp_path / BUNDLE_FILE).write_text(json.dumps(_doc(**changes)))
    with pytest.raises(InputFormatError) as info:
        load_recording(tmp_path)
    assert info.value.file == BUNDLE_FILE and info.value.field == field, str(info.value)


def test_nmea_errors_name_the_uploaded_file(tmp_path: Path) -> None:
    (tmp_path / "imu.csv").write_text("0,0,1,0,0,0,0\n0,0,1,0,0,0,0.01\n")
    good = _s("GPGGA,120000.00,4807.0380,N,01131.0000,E,4,08,0.9,545.4,M,46.9,M,,")
    bad = _s("GPGGA,120001.00,4807.0380,X,01131.0000,E,4,08,0.9,545.4,M,46.9,M,,")
    (tmp_path / "gnss.nmea").write_text("\n".join([good, bad]) + "\n")
    (tmp_path / BUNDLE_FILE).write_text(json.dumps(_doc()))
    with pytest.raises(InputFormatError) as info:
        load_recording(tmp_path, {"gnss.nmea": "my receiver.nmea"})
    e = info.value
    assert (e.file, e.line, e.field) == ("my receiver.nmea", 2, "GGA N/S"), str(e)
    # the IMU side is checked as the imu-log's: a sample beyond the declared full scale
    (tmp_path / "imu.csv").write_text("0,0,1,0,0,0,0\n0,0,1,0,0,300,0.01\n")
    (tmp_path / BUNDLE_FILE).write_text(json.dumps(_doc(sensor_range={"gyroscope_deg_s": 250})))
    with pytest.raises(InputFormatError) as info:
        load_recording(tmp_path)
    assert (info.value.file, info.value.line, info.value.field) == ("imu.csv", 2, "gz")
    assert f"{BUNDLE_FILE} sensor_range" in info.value.message
    # strict: the first corrupt line is refused, not skipped
    lines = [good, good.replace("*", "0*"), _s(good[1:good.rfind("*")].replace("120000", "120002"))]
    (tmp_path / "gnss.nmea").write_text("\n".join(lines) + "\n")
    (tmp_path / BUNDLE_FILE).write_text(json.dumps(_doc(nmea_strict=True)))
    with pytest.raises(InputFormatError) as info:
        load_recording(tmp_path)
    assert (info.value.line, info.value.field) == (2, "checksum"), str(info.value)


# --------------------------------------------------------------------------- simulated


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A simulated drive (fusion.simulate) as an IMU CSV + NMEA log, and its truth.csv."""
    out = tmp_path_factory.mktemp("sim")
    p = SimParams(seed=3, rest0_s=120.0, rest1_s=20.0, laps=2.0, stops=1)
    res = simulate_run(out / "run", p)
    tr = res.truth
    rng = np.random.default_rng(11)
    n = tr.t_gps_s.size
    f = tr.f_b_m_s2 + rng.normal(0.0, 0.01, (n, 3)) + np.array([0.02, -0.01, 0.03])
    w = tr.omega_b_rad_s + rng.normal(0.0, np.radians(0.03), (n, 3)) + np.radians(0.05)
    time_s = tr.t_gps_s - res.t0_gps_s
    folder = out / "bundle"
    folder.mkdir()
    np.savetxt(folder / "imu.csv", np.column_stack([f, w, time_s]), fmt="%.7f", delimiter=",")
    # the GNSS at the IMU (the antenna-baseline centre) with 1 cm noise, 1 Hz; float first
    te = tr.gnss.t_gps_s
    ned = tr.gnss.centre_ned_m + rng.normal(0.0, 0.01, tr.gnss.centre_ned_m.shape)
    base = (p.base_lat_deg, p.base_lon_deg, p.base_h_m)
    lat, lon, h = pymap3d.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2], *base)
    vn = np.interp(te, tr.t_gps_s, tr.v_ne_m_s[:, 0])
    ve = np.interp(te, tr.t_gps_s, tr.v_ne_m_s[:, 1])
    m = te.size
    q = np.where(te < te[0] + 20.0, 2, 1).astype(np.int8)
    sd = np.where(q == 1, 0.01, 0.3)
    sol = PosSolution(t_gps_s=te, lat_deg=np.asarray(lat), lon_deg=np.asarray(lon),
                      h_m=np.asarray(h), q=q, ns=np.full(m, 14, np.int16), sd_n_m=sd, sd_e_m=sd,
                      sd_u_m=2 * sd, v_n_m_s=vn, v_e_m_s=ve, v_u_m_s=None, layout="llh",
                      pos_mode=None, ref_llh=None)
    (folder / "gnss.nmea").write_text("\n".join(nmea_from_solution(sol)) + "\n")
    doc = _doc(time_offset_s=res.t0_gps_s, base_llh=list(base), acc_unit="m_s2",
               gyro_unit="rad_s", residual_offset=0.0, pitch_compensation="none")
    (folder / BUNDLE_FILE).write_text(json.dumps(doc))
    assert res.gps_minus_utc_s == 12  # 1998: the NMEA times are GPS - 12 s
    return folder, res.files["truth"]


def test_simulated_recording_as_nmea(simulated: tuple[Path, Path]) -> None:
    folder, truth_csv = simulated
    pre = preprocess(load_recording(folder))
    tr = pre.tracks["carrier_phase"]
    assert tr.q[0] == 2 and tr.q[-1] == 1  # GGA quality 5 (float) -> Q 2, 4 (fixed) -> Q 1
    assert tr.sd_n_m[0] == pytest.approx(0.3) and tr.sd_n_m[-1] == pytest.approx(0.01)
    truth = load_truth(truth_csv)
    # the NMEA positions are the truth (+ 1 cm) at the right GPS time: the leap seconds hold
    north = np.interp(tr.t_gps_s, truth.t_gps_s, truth.north_m)
    east = np.interp(tr.t_gps_s, truth.t_gps_s, truth.east_m)
    err = np.hypot(tr.p_ned_m[:, 0] - north, tr.p_ned_m[:, 1] - east)
    assert float(np.sqrt(np.mean(err ** 2))) < 0.03
    sol = solve(pre, parse_config({"update": {"every_s": 1}}), truth=truth)
    rms = sol.metrics["horizontal_rms_m"]
    assert rms is not None and rms < 0.05, rms  # measured 0.018 m
