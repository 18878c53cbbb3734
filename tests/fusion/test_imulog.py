"""Timestamped IMU log + single-antenna RTK -> Preprocessed (fusion.formats.imu_log).

Synthetic closed cases (mounting, tag mapping of a CRLF log, the upload spec) and the real
drive_0708 (skipped when FIELD_DATA_DIR holds none).
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from drive_0708_example import MOUNTING_RPY_DEG

from fusion.config import parse_config
from fusion.errors import ConfigError
from fusion.evaluation.degrade import with_noisy_track
from fusion.evaluation.withheld import score_withheld
from fusion.formats.imu_log import (
    ImuLogSpec,
    load_imu_log_recording,
    load_imu_log_spec,
)
from fusion.io import read_imu_csv, read_timetag
from fusion.io.timetag import UNIX_AT_GPS_EPOCH_S
from fusion.pipeline import Preprocessed, solve
from fusion.sensors.mounting import mounting_matrix
from fusion.timing.ticksync import tag_arrival_t_gps_s, tick_sync_from_tag
from fusion.timing.timebase import gpst_calendar_to_t_gps_s

COLUMNS = {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6}
G = 9.80665


# --------------------------------------------------------------------------- mounting


def test_mounting_single_rotations_are_right_handed() -> None:
    # yaw +90: the IMU's x axis points to body y (right)
    assert mounting_matrix([(0, 0, 90)]) @ [1, 0, 0] == pytest.approx([0, 1, 0], abs=1e-12)
    # pitch +90: IMU x -> body -z (up); roll +90: IMU y -> body z
    assert mounting_matrix([(0, 90, 0)]) @ [1, 0, 0] == pytest.approx([0, 0, -1], abs=1e-12)
    assert mounting_matrix([(90, 0, 0)]) @ [0, 1, 0] == pytest.approx([0, 0, 1], abs=1e-12)


def test_mounting_list_is_applied_in_order() -> None:
    a, b = (0.0, 0.0, 90.0), (90.0, 0.0, 0.0)
    C = mounting_matrix([a, b])
    np.testing.assert_allclose(C, mounting_matrix([b]) @ mounting_matrix([a]), atol=1e-12)
    # first yaw 90 (x -> y), then roll 90 (y -> z): IMU x ends on body z
    np.testing.assert_allclose(C @ [1, 0, 0], [0, 0, 1], atol=1e-12)
    # z-up IMU with roll 180, yaw 180: x -> -x, y -> y, z -> -z
    assert mounting_matrix([(180, 0, 180)]) == pytest.approx(np.diag([-1.0, 1.0, -1.0]),
                                                             abs=1e-12)


def test_mounting_needs_triples() -> None:
    with pytest.raises(ConfigError) as info:
        mounting_matrix([(0, 0)])
    assert info.value.key == "mounting_rpy_deg[0]"


# --------------------------------------------------------------------------- tag mapping


def _write_tag(path: Path, start_t_gps_s: float, records: list[tuple[int, int]]) -> None:
    whole = math.floor(start_t_gps_s)
    head = b"TIMETAG RTKLIB demo5".ljust(60, b"\x00")
    head += struct.pack("<IId", 12345, whole + UNIX_AT_GPS_EPOCH_S, start_t_gps_s - whole)
    path.write_bytes(head + b"".join(struct.pack("<II", a, b) for a, b in records))


def _synthetic_log(tmp_path: Path, *, rate: float = 20e-6, seed: int = 5):
    """A 120 s CRLF IMU log written in chunks, its tag, and an LF copy of the log.

    Sample k is taken at GPS time T_s(k) = start + 0.3 + (tick_k - tick_0)(1 + rate) / 1000;
    it reaches the logger 20..45 ms later; the logger flushes what it has every 15-17 ms.
    """
    rng = np.random.default_rng(seed)
    n = 12000
    tick = 50_000 + np.cumsum(rng.integers(8, 12, n))
    start = 1_400_000_000.25
    t_sample = start + 0.3 + (tick - tick[0]) * 1e-3 * (1.0 + rate)
    t_arrive = t_sample + 0.020 + rng.uniform(0.0, 0.025, n)
    t_arrive = np.maximum.accumulate(t_arrive)  # the stream keeps its order
    lines = [f"0.0,0.0,1.0,0.1,0.2,0.3,{int(k)}" for k in tick]
    crlf = "".join(s + "\r\n" for s in lines).encode()
    ends = np.cumsum([len(s) + 2 for s in lines])
    records = []
    t = start
    while t < t_arrive[-1] + 0.05:
        t += rng.uniform(0.015, 0.017)
        written = int(ends[np.searchsorted(t_arrive, t, side="right") - 1]) if t >= t_arrive[0] \
            else 0
        records.append((int(round((t - start) * 1000)), written))
    (tmp_path / "crlf.csv").write_bytes(crlf)
    (tmp_path / "lf.csv").write_bytes(crlf.replace(b"\r\n", b"\n"))
    _write_tag(tmp_path / "log.tag", start, records)
    return tick, t_sample, t_arrive


def test_tag_arrival_is_the_first_record_covering_the_line(tmp_path: Path) -> None:
    # lines end (LF copy) at 4, 8, 12; in the CRLF original at 5, 10, 15
    (tmp_path / "x.csv").write_bytes(b"1,2\n3,4\n5,6\n")
    _write_tag(tmp_path / "x.tag", 100.5, [(10, 4), (20, 10), (30, 14), (40, 15)])
    tag = read_timetag(tmp_path / "x.tag")
    ends = np.array([4, 8, 12])
    crlf = tag_arrival_t_gps_s(ends, tag, line_ends_before=np.array([1, 2, 3]))
    assert crlf == pytest.approx([100.52, 100.52, 100.54])
    as_is = tag_arrival_t_gps_s(ends, tag)
    assert as_is == pytest.approx([100.51, 100.52, 100.53])
    # a line the tag never covered has no arrival time
    assert np.isnan(tag_arrival_t_gps_s(np.array([16]), tag))[0]


@pytest.mark.parametrize("name", ["lf.csv", "crlf.csv"])
def test_tag_mapping_of_a_synthetic_crlf_log(tmp_path: Path, name: str) -> None:
    tick, t_sample, t_arrive = _synthetic_log(tmp_path)
    from fusion.timing.ticksync import line_end_adjustment

    log = read_imu_csv(tmp_path / name, columns=COLUMNS)
    tag = read_timetag(tmp_path / "log.tag")
    raw = (tmp_path / name).read_bytes()
    adjust, how = line_end_adjustment(log, raw, tag, "auto")
    assert (adjust is not None) == (name == "lf.csv"), how
    arrival = tag_arrival_t_gps_s(log.line_end_offsets, tag, adjust)
    # the arrival is at or after the true arrival, by less than one flush interval
    assert np.all(arrival >= t_arrive - 1.5e-3)
    assert np.all(arrival <= t_arrive + 0.018)
    sync = tick_sync_from_tag(log.tick_ms, arrival, tag=tag, logger_delay_s=0.020)
    assert sync.rate_ppm == pytest.approx(20.0, abs=3.0)
    # lower envelope minus the minimum latency (20 ms) is the sampling time, within 3 ms
    err = sync.t_gps_s(log.tick_ms) - t_sample
    assert np.max(np.abs(err)) < 0.003
    assert sync.residual_min_s > -0.002
    assert sync.residual_max_s < 0.05


def test_tag_mapping_without_the_crlf_adjustment_drifts(tmp_path: Path) -> None:
    """Counting LF bytes against the CRLF tag maps lines to too-early records."""
    tick, t_sample, _ = _synthetic_log(tmp_path)
    log = read_imu_csv(tmp_path / "lf.csv", columns=COLUMNS)
    tag = read_timetag(tmp_path / "log.tag")
    arrival = tag_arrival_t_gps_s(log.line_end_offsets, tag, None)
    sync = tick_sync_from_tag(log.tick_ms, arrival, tag=tag, logger_delay_s=0.020)
    err = sync.t_gps_s(log.tick_ms) - t_sample
    assert np.max(np.abs(err)) > 0.5  # 2 of 46 bytes a line: the clock runs 4 % fast


# --------------------------------------------------------------------------- upload spec


def test_spec_round_trip_and_defaults() -> None:
    doc = {"columns": COLUMNS, "acc_unit": "g", "gyro_unit": "deg_s",
           "mounting_rpy_deg": [[180, 0, 180], [0, -6.79, 5.35]], "time_source": "tag",
           "logger_delay_s": 0.125, "residual_offset": "estimate",
           "lever_arm_imu_m": [0, 0, -0.65], "lever_arm_antenna_m": [0, -0.05, -0.65]}
    spec = ImuLogSpec.from_dict(doc)
    assert spec.mounting_rpy_deg == MOUNTING_RPY_DEG
    assert ImuLogSpec.from_dict(spec.to_dict()) == spec
    assert ImuLogSpec.from_dict({"columns": COLUMNS}).residual_offset == "estimate"


@pytest.mark.parametrize(("doc", "key"), [
    ({"columns": {**COLUMNS, "speed": 7}}, "columns.speed"),
    ({"columns": {k: v for k, v in COLUMNS.items() if k != "gz"}}, "columns.gz"),
    ({"columns": {**COLUMNS, "gz": -1}}, "columns.gz"),
    ({"columns": COLUMNS, "acc_unit": "mg"}, "acc_unit"),
    ({"columns": COLUMNS, "mounting_rpy_deg": [[180, 0]]}, "mounting_rpy_deg[0]"),
    ({"columns": COLUMNS, "mounting_rpy_deg": [[180, "x", 0]]}, "mounting_rpy_deg[0][1]"),
    ({"columns": COLUMNS, "time_source": "offset"}, "time_offset_s"),
    ({"columns": COLUMNS, "time_source": "pps"}, "time_source"),
    ({"columns": COLUMNS, "residual_offset": "auto"}, "residual_offset"),
    ({"columns": COLUMNS, "lever_arm_antenna_m": [0, 0]}, "lever_arm_antenna_m"),
    ({"columns": COLUMNS, "tag": "x.tag"}, "tag"),
    ({"acc_unit": "g"}, "columns"),
])
def test_spec_errors_name_the_key(doc: dict, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        ImuLogSpec.from_dict(doc)
    assert info.value.key == key, str(info.value)


# --------------------------------------------------------------------------- real drive

_KW = {
    "columns": COLUMNS, "mounting_rpy_deg": MOUNTING_RPY_DEG, "logger_delay_s": 0.125,
    "lever_arm_imu_m": (0.0, 0.0, -0.65), "lever_arm_antenna_m": (0.0, -0.05, -0.65),
}


@pytest.fixture(scope="module")
def drive(real_drive_dir: Path) -> Preprocessed:
    return load_imu_log_recording(real_drive_dir / "imu_1934.csv",
                                  real_drive_dir / "gnss_1934_sf.pos",
                                  tag=real_drive_dir / "imu_1934.csv.tag", **_KW)


def test_real_tag_mapping(drive: Preprocessed) -> None:
    s = drive.report["sync"]
    from datetime import datetime

    start = gpst_calendar_to_t_gps_s(datetime(2025, 7, 8, 19, 34, 21, 854000))
    assert s["tag_start_t_gps_s"] == pytest.approx(start, abs=1e-6)
    assert s["line_end_adjust"].startswith("crlf")
    assert s["n_samples_mapped"] == 54860
    assert abs(s["rate_ppm"]) < 100.0  # a crystal: tens of ppm
    r = s["arrival_minus_envelope_s"]
    assert r["min"] > -0.005 and r["p99"] < 0.03 and r["max"] < 0.1
    # the first sample is taken within half a second of the log start (before the delay)
    t = drive.t_gps_s
    assert 0.0 < t[0] - start + s["logger_delay_s"] - s["residual_offset_s"] < 0.5
    dt = np.diff(t)
    assert dt.min() > 0.007 and dt.max() < 0.013  # irregular 8-11 ms steps kept


def test_real_mounting(drive: Preprocessed) -> None:
    cal = drive.report["calibration"]
    f = cal["rest_specific_force_body_g"]
    # (0, 0, -g) up to the slope where the car stood (< 3 deg) and the accelerometer scale
    assert abs(f[0]) < 0.05 and abs(f[1]) < 0.05
    assert f[2] == pytest.approx(-1.0, abs=0.03)
    assert cal["rest"]["duration_s"] > 30.0
    # while driving: gyro z (z down) correlates positively with the course rate (east of
    # north), lateral specific force ~ v * course rate, and ~ 0 on straights
    tr = drive.tracks["carrier_phase"]
    t = tr.t_gps_s
    v = tr.v_ned_m_s
    assert v is not None
    speed = np.hypot(v[:, 0], v[:, 1])
    chi = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    chi_rate = np.gradient(chi, t)
    m = (speed > 2.0) & (t > drive.t_gps_s[0] + 1) & (t < drive.t_gps_s[-1] - 1)
    wz = np.interp(t, drive.t_gps_s, drive.imu.omega_z_nav_rad_s)
    assert np.corrcoef(wz[m], chi_rate[m])[0, 1] > 0.95
    # 0.5 s means of the lateral specific force at the epochs
    fy = drive.imu.f_b_m_s2[:, 1]
    cs = np.concatenate([[0.0], np.cumsum(0.5 * (fy[1:] + fy[:-1]) * np.diff(drive.t_gps_s))])
    fy_ep = (np.interp(t + 0.25, drive.t_gps_s, cs) - np.interp(t - 0.25, drive.t_gps_s, cs)) / 0.5
    a_lat = speed * chi_rate
    assert np.corrcoef(fy_ep[m], a_lat[m])[0, 1] > 0.9
    straight = m & (np.abs(chi_rate) < 0.01)
    assert straight.sum() > 200
    assert abs(float(np.mean(fy_ep[straight]))) < 0.3  # m/s^2 (road camber, 1.7 deg)
    # the two mounting rotations composed the other way round leave a worse rest x
    from fusion.sensors.mounting import mounting_matrix as mm

    wrong = mm([MOUNTING_RPY_DEG[1], MOUNTING_RPY_DEG[0]])
    right = mm(MOUNTING_RPY_DEG)
    f_imu = np.linalg.solve(right, np.asarray(f))  # back to the IMU axes
    assert abs((wrong @ f_imu)[0]) > abs(f[0]) + 0.002  # 4.7 vs 1.2 mg (rest cut by the GNSS)


def test_real_lever_arm_moves_the_track_5_cm(drive: Preprocessed, real_drive_dir: Path) -> None:
    g = drive.report["gps"]["carrier_phase"]
    assert g["lever_arm"]["horizontal_offset_m"] == pytest.approx(0.05)
    assert "carrier_phase" in g["source"]
    raw = load_imu_log_recording(
        real_drive_dir / "imu_1934.csv", real_drive_dir / "gnss_1934_sf.pos",
        tag=real_drive_dir / "imu_1934.csv.tag", estimate_offset=False,
        **{**_KW, "lever_arm_antenna_m": (0.0, 0.0, -0.65)})
    d = drive.tracks["carrier_phase"].p_ned_m[:, :2] - raw.tracks["carrier_phase"].p_ned_m[:, :2]
    assert np.hypot(d[:, 0], d[:, 1]) == pytest.approx(0.05, abs=1e-9)


def test_real_chain_4s_forward_rms(drive: Preprocessed) -> None:
    """Positions every 4 s: forward filter with the paper's noise settings.

    Measured 4.3 m RMS (an independent implementation: 4.2 m); the bar of 10 m leaves room for
    tuning changes, while the INS alone drifts to kilometres on this drive.
    """
    sol = solve(drive, parse_config({"update": {"every_s": 4}}))
    s = score_withheld(drive, sol)
    assert s["n_epochs"] > 1500  # 3 of 4 epochs withheld while driving
    assert np.isfinite(s["rms_m"]) and s["rms_m"] < 10.0
    assert s["ins_alone_rms_m"] > 10 * s["rms_m"]


def test_real_noisy_and_velocity_aiding(drive: Preprocessed) -> None:
    noisy = with_noisy_track(drive, 0.5, seed=1)
    assert noisy.tracks["carrier_phase"] is not drive.tracks["carrier_phase"]
    s_noisy = score_withheld(noisy, solve(noisy, parse_config({"update": {"every_s": 1}})),
                             reference=drive)
    s_pv = score_withheld(drive, solve(drive, parse_config(
        {"update": {"every_s": 1}, "observations": ["position", "velocity"]})))
    # velocity aiding at 1 s beats positions alone, and clean beats 0.5 m noise
    assert s_pv["rms_m"] < 0.5
    assert s_pv["rms_m"] < s_noisy["rms_m"] < 3.0


def test_real_constant_offset_and_spec(drive: Preprocessed, real_drive_dir: Path) -> None:
    """A constant tick offset equal to the tag fit's gives the same time base."""
    s = drive.report["sync"]
    spec = ImuLogSpec.from_dict({
        "columns": COLUMNS, "mounting_rpy_deg": [list(r) for r in MOUNTING_RPY_DEG],
        "time_source": "offset", "time_offset_s": s["offset_s"], "logger_delay_s": 0.125,
        "residual_offset": s["residual_offset_s"],
    })
    pre = load_imu_log_spec(spec, real_drive_dir / "imu_1934.csv",
                            real_drive_dir / "gnss_1934_sf.pos")
    # without the rate term: 12.6 ppm over 550 s is 7 ms at the end
    assert np.max(np.abs(pre.t_gps_s - drive.t_gps_s)) < 0.02
    assert pre.report["sync"]["method"] == "constant"
    with pytest.raises(ConfigError):
        load_imu_log_spec(ImuLogSpec.from_dict({"columns": COLUMNS}),
                          real_drive_dir / "imu_1934.csv", real_drive_dir / "gnss_1934_sf.pos")
