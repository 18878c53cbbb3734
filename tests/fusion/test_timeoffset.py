"""Time offset from the yaw rate: synthetic closed cases and the real drive (skipped if absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusion.errors import ProcessingError
from fusion.timing.timeoffset import (
    course_rate_from_positions,
    course_rate_from_velocity,
    estimate_time_offset,
    parabolic_peak,
)


def _synthetic_drive(delay_s: float, seed: int = 3, gyro_noise_rad_s: float = 0.01):
    """A car at 8 m/s with a smooth random yaw rate; IMU at irregular 8-11 ms steps whose
    stamps are late by ``delay_s`` (stamp = true time + delay), GPS 4 Hz velocity."""
    rng = np.random.default_rng(seed)
    T = 300.0
    # yaw rate: sum of random sinusoids 0.02..0.5 Hz, amplitude ~0.2 rad/s
    freqs = rng.uniform(0.02, 0.5, 12)
    amps = rng.uniform(0.02, 0.08, 12)
    phases = rng.uniform(0, 2 * np.pi, 12)

    def rate(t: np.ndarray) -> np.ndarray:
        return np.sum(amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * t + phases[:, None]),
                      axis=0)

    def heading(t: np.ndarray) -> np.ndarray:
        return np.sum(amps[:, None] / (2 * np.pi * freqs[:, None]) * (
            np.cos(phases[:, None]) - np.cos(2 * np.pi * freqs[:, None] * t + phases[:, None])),
            axis=0)

    t_true = np.cumsum(rng.integers(8, 12, 40000) * 1e-3)
    t_true = t_true[t_true < T]
    w = rate(t_true) + rng.normal(0.0, gyro_noise_rad_s, t_true.size) + 0.003  # + a bias
    t_stamp = t_true + delay_s
    t_gps = np.arange(1.0, T - 1.0, 0.25)
    psi = heading(t_gps)
    v = 8.0
    return t_stamp, w, t_gps, v * np.cos(psi), v * np.sin(psi)


@pytest.mark.parametrize("delay_s", [0.0, 0.0834, -0.2567])
def test_known_delay_is_recovered_within_5_ms(delay_s: float) -> None:
    t_imu, w, t_gps, vn, ve = _synthetic_drive(delay_s)
    est = estimate_time_offset(t_imu, w, course_rate_from_velocity(t_gps, vn, ve))
    # the IMU stamps are late by delay_s: the offset to add is -delay_s
    assert est.offset_s == pytest.approx(-delay_s, abs=0.005)
    assert est.peak_correlation > 0.95
    assert 0.0 < est.sigma_s < 0.01
    assert est.gyro_scale == pytest.approx(1.0, abs=0.02)


def test_course_from_positions_gives_the_same_offset() -> None:
    t_imu, w, t_gps, vn, ve = _synthetic_drive(0.05)
    # integrate the velocity exactly enough: fine-grid cumulative sum, sampled at 4 Hz
    fine = np.arange(t_gps[0], t_gps[-1] + 1e-9, 0.001)
    vnf, vef = np.interp(fine, t_gps, vn), np.interp(fine, t_gps, ve)
    n = np.interp(t_gps, fine, np.cumsum(vnf) * 0.001)
    e = np.interp(t_gps, fine, np.cumsum(vef) * 0.001)
    est = estimate_time_offset(t_imu, w, course_rate_from_positions(t_gps, n, e))
    assert est.offset_s == pytest.approx(-0.05, abs=0.01)


def test_slow_epochs_are_not_used() -> None:
    t_imu, w, t_gps, vn, ve = _synthetic_drive(0.0)
    cr = course_rate_from_velocity(t_gps, vn * 0.2, ve * 0.2, min_speed_m_s=2.0)  # 1.6 m/s
    assert not np.any(cr.valid)
    with pytest.raises(ProcessingError, match="time offset"):
        estimate_time_offset(t_imu, w, cr)


def test_parabolic_peak_of_a_parabola_is_exact() -> None:
    x = np.arange(-10, 11) * 0.01
    y = 1.0 - 3.0 * (x - 0.0237) ** 2
    xp, yp, curv = parabolic_peak(x, y)
    assert xp == pytest.approx(0.0237, abs=1e-12)
    assert yp == pytest.approx(1.0, abs=1e-12)
    assert curv == pytest.approx(-6.0, rel=1e-9)


def test_real_drive_offsets(real_drive_dir: Path) -> None:
    """drive_0708: after the tag mapping and the 0.125 s logger delay, the gyro still leads
    the position-derived course by 0.13 s; the velocity columns lag the positions by as much."""
    from fusion.formats.imu_log import load_imu_log_recording

    pre = load_imu_log_recording(
        real_drive_dir / "imu_1934.csv", real_drive_dir / "gnss_1934_sf.pos",
        columns={"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6},
        mounting_rpy_deg=[(180, 0, 180), (0, -6.79, 5.35)],
        tag=real_drive_dir / "imu_1934.csv.tag", logger_delay_s=0.125)
    est = pre.report["sync"]["time_offset_estimates"]
    ep, ev = est["positions"], est["velocity"]
    # band: the "about another 0.13 s" against the RTK positions
    assert -0.16 < ep["offset_s"] < -0.10
    assert ep["sigma_s"] < 0.05 and ep["sigma_curvature_s"] < 0.05
    assert ep["peak_correlation"] > 0.98
    assert -0.03 < ev["offset_s"] < 0.04
    assert ev["sigma_s"] < 0.05
    assert 0.10 < est["velocity_lag_behind_positions_s"] < 0.17
    # applied by default: the estimate against the positions
    assert pre.report["sync"]["residual_offset_s"] == pytest.approx(ep["offset_s"])
