"""A simulated IMU-log drive over hills, through the whole loader: the slope modes against truth.

Not the shared drive: another place, another mounting (IMU upside down and turned, plus a
small misalignment), a 50 Hz log with a time_s column in m/s^2 and rad/s, a constant time
offset instead of a tag file, and terrain built to hurt a level-driving model: a 10 % ramp
entered within 2 s, rolling hills, a banked bend, and the car pitching on its suspension
(0.5 deg per m/s^2). The RTK solution is the truth plus 1 cm noise at 5 Hz.

The exact motion: horizontal speed v(t), yaw rate r(t), height h(s) along the path and a
cross slope phi(s); the body pitch is the road grade plus the suspension pitch. The body
specific force is ``f_b = R_x(phi)^T R_y(theta)^T (a - g)`` in the heading frame and the body
rates follow from the Euler rates (z-y-x).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest

from fusion.config import parse_config
from fusion.evaluation.withheld import score_withheld
from fusion.formats.imu_log import (
    load_imu_log_recording,
)
from fusion.pipeline import Preprocessed, solve
from fusion.sensors.mounting import mounting_matrix
from fusion.simulate.gnss import Solution
from fusion.simulate.writer import write_pos

G = 9.80665
RATE_HZ = 50.0
T0_GPS_S = 1_400_000_000.0  # 2024-05-18
BASE = (-33.8688, 151.2093, 40.0)  # southern hemisphere, east longitude
MOUNT = [(180.0, 0.0, 90.0), (0.8, -1.5, 2.0)]
ACC_BIAS_M_S2 = (0.03, -0.02, 0.05)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _drive(terrain: bool = True) -> dict[str, np.ndarray]:
    """The motion; ``terrain=False``: the same drive on a flat, level road (suspension pitch
    kept)."""
    t = np.arange(0.0, 260.0, 1.0 / RATE_HZ)
    # speed: rest 40 s, off, several stops and goes
    v = 6.0 * _smoothstep((t - 40) / 6) - 4.0 * _smoothstep((t - 90) / 4) \
        + 6.0 * _smoothstep((t - 110) / 5) - 8.0 * _smoothstep((t - 200) / 6) \
        + 5.0 * _smoothstep((t - 215) / 4)
    r = np.radians(18.0) * (_smoothstep((t - 60) / 2) - _smoothstep((t - 66) / 2)) \
        - np.radians(12.0) * (_smoothstep((t - 130) / 3) - _smoothstep((t - 145) / 3)) \
        + np.radians(25.0) * (_smoothstep((t - 220) / 2) - _smoothstep((t - 226) / 2))
    r = r * np.clip(v / 3.0, 0.0, 1.0)  # no turning on the spot
    dt = 1.0 / RATE_HZ
    psi = np.radians(30.0) + np.cumsum(r) * dt
    s = np.cumsum(v) * dt
    # terrain along the path (s: horizontal distance): a 10 % ramp down over 25 m from
    # s = 30 m, then hills of 4 m every 400 m; dh/ds in closed form
    x = np.clip((s - 30.0) / 25.0, 0.0, 1.0)
    ramp_slope = -0.10 * 6 * x * (1 - x)  # d/ds of -2.5 m * smoothstep((s - 30) / 25)
    k_h = 2 * np.pi / 400.0
    hill_slope = np.where(s > 120.0, 4.0 * k_h * np.cos(k_h * (s - 120.0)), 0.0)
    dh_ds = (ramp_slope + hill_slope) if terrain else np.zeros(t.size)
    grade = np.arctan(dh_ds)
    a_long = np.gradient(v, t)
    theta = grade + np.radians(0.5) * a_long  # + suspension pitch (squat / dive)
    phi = (np.radians(2.0) * np.sin(2 * np.pi * s / 300.0) + np.radians(1.0)) if terrain \
        else np.zeros(t.size)
    vz = -v * dh_ds  # down
    a = np.column_stack([a_long, v * r, np.gradient(vz, t)])
    dphi, dth = np.gradient(phi, t), np.gradient(theta, t)
    w = np.column_stack([
        dphi - r * np.sin(theta),
        dth * np.cos(phi) + r * np.sin(phi) * np.cos(theta),
        -dth * np.sin(phi) + r * np.cos(phi) * np.cos(theta),
    ])
    sf = a - np.array([0.0, 0.0, G])
    cphi, sphi, cth, sth = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    # body = R_x(phi)^T R_y(theta)^T heading
    x1 = cth * sf[:, 0] - sth * sf[:, 2]
    z1 = sth * sf[:, 0] + cth * sf[:, 2]
    f_b = np.column_stack([x1, cphi * sf[:, 1] + sphi * z1, -sphi * sf[:, 1] + cphi * z1])
    north = np.cumsum(v * np.cos(psi)) * dt
    east = np.cumsum(v * np.sin(psi)) * dt
    down = np.cumsum(vz) * dt
    return {"t": t, "f_b": f_b, "w_b": w, "north": north, "east": east, "down": down,
            "v": v, "theta": theta, "phi": phi}


def write_recording(d: Path, m: dict[str, np.ndarray],
                    mounting_rpy_deg: list[tuple[float, float, float]], seed: int = 7) -> None:
    """imu.csv (50 Hz, m/s^2 and rad/s, on the IMU's axes) and rover.pos (5 Hz RTK) of a drive.

    The IMU is mounted with ``mounting_rpy_deg`` (``v_b = C v_imu``) whether or not the loader
    is told; accelerometer biases (0.03, -0.02, 0.05) m/s^2, gyro biases (0.1, -0.2, 0.15) deg/s.
    """
    rng = np.random.default_rng(seed)
    n = m["t"].size
    C = mounting_matrix(mounting_rpy_deg)  # v_b = C v_imu
    f_imu = m["f_b"] @ C  # = (C^T f_b^T)^T
    w_imu = m["w_b"] @ C
    f_imu = f_imu + rng.normal(0, 0.02, (n, 3)) + np.array(ACC_BIAS_M_S2)
    w_imu = w_imu + rng.normal(0, np.radians(0.05), (n, 3)) + np.radians([0.1, -0.2, 0.15])
    time_s = m["t"] + 0.0002 * rng.standard_normal(n)
    table = np.column_stack([time_s, f_imu, w_imu])
    np.savetxt(d / "imu.csv", table, fmt="%.6f", delimiter=",",
               header="time_s,ax,ay,az,gx,gy,gz", comments="")
    # RTK at 5 Hz: truth + 1 cm
    k = np.arange(0, n, int(RATE_HZ / 5))
    ned = np.column_stack([m["north"][k], m["east"][k], m["down"][k]])
    ned = ned + rng.normal(0, 0.01, ned.shape)
    lat, lon, hgt = pymap3d.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2], *BASE)
    sol = Solution(t_gps_s=T0_GPS_S + m["t"][k], ned_m=ned,
                   llh=np.column_stack([lat, lon, hgt]), q=np.ones(k.size, np.int64),
                   ns=np.full(k.size, 12, np.int64), sd_neu_m=np.full((k.size, 3), 0.01),
                   ratio=np.full(k.size, 50.0), mode="Kinematic")
    write_pos(d / "rover.pos", sol, BASE)


@pytest.fixture(scope="module")
def hills(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    d = tmp_path_factory.mktemp("hills")
    m = _drive()
    write_recording(d, m, MOUNT)
    return d, m


def _load(d: Path, mode: str,
          mounting_rpy_deg: list[tuple[float, float, float]] | None = None) -> Preprocessed:
    """The recording through the loader, declaring ``mounting_rpy_deg`` (default: MOUNT)."""
    return load_imu_log_recording(
        d / "imu.csv", d / "rover.pos",
        columns={"time_s": 0, "ax": 1, "ay": 2, "az": 3, "gx": 4, "gy": 5, "gz": 6},
        acc_unit="m_s2", gyro_unit="rad_s", has_header=True,
        mounting_rpy_deg=MOUNT if mounting_rpy_deg is None else mounting_rpy_deg,
        time_offset_s=T0_GPS_S, pitch_compensation=mode)


def _forward_rms(pre: Preprocessed, aug: dict[str, Any] | None = None,
                 model: str = "augmented") -> tuple[float, float]:
    """(forward, smoothed) RMS at the withheld epochs, positions every 4 s."""
    doc: dict[str, Any] = {"model": model, "update": {"every_s": 4},
                           "observations": ["position"], "smoother": True}
    if model == "augmented":
        doc["augmented"] = dict(aug or {})
    sol = solve(pre, parse_config(doc))
    fwd = score_withheld(pre, sol, estimate="forward")
    sm = score_withheld(pre, sol, estimate="fused")
    assert fwd["n_epochs"] > 500
    return fwd["rms_m"], sm["rms_m"]


def test_attitude_follows_the_simulated_terrain(hills: tuple[Path, dict[str, np.ndarray]]
                                                ) -> None:
    d, m = hills
    pre = _load(d, "attitude")
    imu = pre.series["imu"]
    moving = m["v"] > 1.0
    # the loader's times are the simulated ones: the estimated residual offset is zero within
    # its quoted sigma (three turns only: the bootstrap alone would claim 4 ms for a 16 ms
    # miss; the quoted figure is the larger, curvature, one)
    est = pre.report["sync"]["time_offset_estimates"]["positions"]
    assert est["sigma_quoted_s"] >= est["sigma_s"]
    assert abs(pre.report["sync"]["residual_offset_s"]) < 2 * est["sigma_quoted_s"] < 0.05
    pitch_err = imu["pitch_deg"][moving] - np.degrees(m["theta"][moving])
    roll_err = imu["roll_deg"][moving] - np.degrees(m["phi"][moving])
    # the accelerometer bias of the simulation (0.03 / -0.02 m/s^2) is in the initial tilt
    assert np.sqrt(np.mean(pitch_err**2)) < 0.5
    assert np.sqrt(np.mean(roll_err**2)) < 0.5
    assert np.degrees(np.abs(m["theta"]).max()) > 5.0  # the ramp is there


def test_slope_modes_against_the_truth(hills: tuple[Path, dict[str, np.ndarray]]) -> None:
    d, _ = hills
    none_f, none_s = _forward_rms(_load(d, "none"))
    grade_f, _ = _forward_rms(_load(d, "gps_grade"))
    att_f, att_s = _forward_rms(_load(d, "attitude"))
    print(f"forward RMS: none {none_f:.3f}  gps_grade {grade_f:.3f}  attitude {att_f:.3f} m; "
          f"smoothed none {none_s:.3f}  attitude {att_s:.3f} m")
    # the gyro attitude held to grade + the body's pitch against the road (the x bias of the
    # simulation, 0.18 deg): measured 0.23 m against 3.2 / 1.46 m (held to the grade alone,
    # the bias stayed in f_x: 0.36 m)
    assert att_f < 0.1 * none_f
    assert att_f < 0.2 * grade_f
    assert att_s <= none_s


def test_a_short_rest_phase_is_enough(hills: tuple[Path, dict[str, np.ndarray]],
                                      tmp_path: Path) -> None:
    """The same drive with only 15 s at rest before it moves off: loads, notes it, still aids."""
    d, m = hills
    lines = (d / "imu.csv").read_text().splitlines()
    keep_from = int(25.0 * RATE_HZ) + 1  # the header, then drop the first 25 s
    (tmp_path / "imu.csv").write_text("\n".join([lines[0], *lines[keep_from:]]) + "\n")
    (tmp_path / "rover.pos").write_bytes((d / "rover.pos").read_bytes())
    pre = _load(tmp_path, "attitude")
    rest = pre.report["calibration"]["rest"]
    assert 12.0 < rest["duration_s"] < 16.0
    assert any("short rest phase" in n for n in pre.report["calibration"]["notes"])
    fwd, sm = _forward_rms(pre)
    assert fwd < 0.5 and sm < 0.1
