"""Small simulated recordings of every input kind, for the configuration matrix (imported by
name: tests/ is on sys.path). Each is a complete folder (its metadata file and the files it
names) plus ``truth.csv``; a few minutes long at most, so that a solve takes a fraction of a
second once compiled.

DAQ runs (``fusion.simulate``): text with a separate marker, float32 with a marker that
swallows a PPS pulse, float64 with a GPS outage and missing PPS pulses, text on a date after the
2017 leap second, text starting seconds after the 1999-01-01 leap second. IMU logs: the
calibrated sensors of a simulated DAQ run written as a timestamped CSV in g and deg/s, the
carrier-phase solution of antenna 1 as the single-antenna .pos (its lever arm declared), timed
by an RTKLIB .tag written as a logger would (lines arriving 20-30 ms after sampling, flushed
every 10 ms) or by a constant offset.
"""

from __future__ import annotations

import json
import math
import shutil
import struct
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from fusion.simulate import SimParams, simulate_run

DAQ_KINDS = ("daq_text", "daq_float32_swallow", "daq_float64_outage", "daq_leap_2017",
             "daq_leap_step_1999")
IMU_LOG_KINDS = ("imulog_tag", "imulog_offset")
KINDS = DAQ_KINDS + IMU_LOG_KINDS
UNIX_AT_GPS_EPOCH_S = 315964800  # 1980-01-06 in Unix seconds (the .tag's GPS time scale)
LOGGER_DELAY_S = 0.02


def sim_params(kind: str) -> SimParams:
    base = SimParams(seed=21, duration_s=210.0, rest0_s=120.0, rest1_s=8.0, daq_lead_s=30.0,
                     gps_lag_s=5.0, float_s=10.0, marker_after_s=20.0, stops=1, stop_s=6.0)
    if kind == "daq_float32_swallow":
        return base.with_(seed=22, encoding="float32", marker_swallows_pps=True, clock_ppm=-63.0,
                          antenna_1_to_2_azimuth_in_body_deg=90.0)
    if kind == "daq_float64_outage":
        return base.with_(seed=23, encoding="float64", outages=((150.0, 165.0),), refloat_s=4.0,
                          missing_pps=3, clock_ppm=88.0)
    if kind == "daq_leap_2017":
        return base.with_(seed=24, start_utc=datetime(2019, 6, 3, 7, 45, 12, 300000, tzinfo=UTC),
                          base_lat_deg=-33.9, base_lon_deg=18.4, base_h_m=20.0)
    if kind == "daq_leap_step_1999":  # starts seconds after the 12 -> 13 s leap second
        return base.with_(seed=26, start_utc=datetime(1999, 1, 1, 0, 0, 3, 700000, tzinfo=UTC),
                          clock_ppm=-12.0)
    return base


def make_recording(kind: str, folder: Path) -> Path:
    """Write the recording of ``kind`` into ``folder`` (created); returns it."""
    if kind in DAQ_KINDS:
        simulate_run(folder, sim_params(kind))
        return folder
    if kind not in IMU_LOG_KINDS:
        raise ValueError(f"unknown kind {kind!r}")
    daq = folder.parent / f".{folder.name}-daq"
    simulate_run(daq, sim_params("daq_text").with_(seed=25))
    _imu_log_from_daq(daq, folder, time_source="tag" if kind == "imulog_tag" else "offset")
    shutil.rmtree(daq)
    return folder


def _imu_log_from_daq(daq: Path, out: Path, time_source: str) -> None:
    from fusion.pipeline import load_recording, preprocess

    pre = preprocess(load_recording(daq))
    out.mkdir(parents=True, exist_ok=True)
    t = pre.t_gps_s
    f_g = pre.imu.f_b_m_s2 / 9.80665
    w = pre.imu.omega_b_deg_s
    tick_ms = np.round((t - t[0]) * 1000.0, 3)
    lines = [f"{a:.6f},{b:.6f},{c:.6f},{d:.5f},{e:.5f},{g:.5f},{k:.3f}"
             for a, b, c, d, e, g, k in zip(f_g[:, 0], f_g[:, 1], f_g[:, 2], w[:, 0], w[:, 1],
                                            w[:, 2], tick_ms, strict=True)]
    body = "".join(s + "\n" for s in lines).encode()
    (out / "imu.csv").write_bytes(body)
    shutil.copy(daq / "rover1_cp.pos", out / "gnss.pos")
    shutil.copy(daq / "truth.csv", out / "truth.csv")
    run = json.loads((daq / "run.json").read_text())
    half = 0.5 * float(run["antenna_baseline_m"])
    az = math.radians(float(run["antenna_1_to_2_azimuth_in_body_deg"]))
    doc: dict = {
        "format": "imu-log/1", "imu_file": "imu.csv", "pos_file": "gnss.pos",
        "columns": {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6},
        "acc_unit": "g", "gyro_unit": "deg_s",
        # antenna 1 sits half the baseline behind the centre along the 1 -> 2 direction
        "lever_arm_antenna_m": [-half * math.cos(az), -half * math.sin(az), 0.0],
        "gps_velocity": "positions", "residual_offset": 0.0,
    }
    if time_source == "offset":
        doc["time_offset_s"] = float(t[0])
    else:
        rng = np.random.default_rng(3)
        arrive = np.maximum.accumulate(t + LOGGER_DELAY_S + rng.uniform(0.0, 0.01, t.size))
        ends = np.cumsum([len(s) + 1 for s in lines])
        start = float(t[0]) - 0.5
        records = []
        k = 0.0
        while start + k / 1000.0 < arrive[-1] + 0.05:
            k += 10.0
            now = start + k / 1000.0
            j = np.searchsorted(arrive, now, side="right") - 1
            records.append((int(k), int(ends[j]) if j >= 0 else 0))
        whole = math.floor(start)
        head = b"TIMETAG RTKLIB demo5".ljust(60, b"\x00")
        head += struct.pack("<IId", 1000, whole + UNIX_AT_GPS_EPOCH_S, start - whole)
        (out / "imu.csv.tag").write_bytes(
            head + b"".join(struct.pack("<II", a, b) for a, b in records))
        doc["tag_file"] = "imu.csv.tag"
        doc["logger_delay_s"] = LOGGER_DELAY_S
        doc["tag_line_ends"] = "none"
    (out / "imulog.json").write_text(json.dumps(doc, indent=2))


def metadata_file(folder: Path) -> str:
    return "imulog.json" if (folder / "imulog.json").is_file() else "run.json"
