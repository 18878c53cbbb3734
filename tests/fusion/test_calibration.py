"""Eq. (1) inversion, gyro model and turn-on biases from the detected rest phase."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fusion.errors import ProcessingError
from fusion.io.calibration import parse_calibration
from fusion.sensors.calibration import (
    EARTH_RATE_RAD_S,
    accel_model_V,
    accel_volts_to_g,
    calibrate_imu,
    detect_rest_phase,
    gyro_volts_to_deg_s,
)

CAL_DOC = {
    "format": "imu-calibration/1",
    "g_m_s2": 9.80665,
    "accelerometer": {
        ax: {
            "k0_V": 0.01 * (i + 1), "k01_V_per_s": -5e-6, "k02_V_per_s2": 1e-9,
            "k1_V_per_g": 2.05 + 0.01 * i, "k2_V_per_g2": -0.003, "k3_V_per_g3": 0.001,
            "k_no_V_per_g": [0.007, -0.005], "k_cc_V_per_g2": [-0.0005, 0.001],
            "k41_V_per_degC": -3e-4, "k42_V_per_degC2": 3e-6,
        }
        for i, ax in enumerate("xyz")
    },
    "gyroscope": {
        ax: {"k0_V": 2.5, "k1_V_per_deg_s": 0.02, "k41_V_per_degC": 1e-4} for ax in "xyz"
    },
    "temperature": {"offset_V": 0.0, "scale_degC_per_V": 100.0},
}


@pytest.fixture()
def cal():
    return parse_calibration(CAL_DOC, "calibration.json")


def test_eq1_inversion_recovers_specific_force(cal):
    rng = np.random.default_rng(3)
    n = 5000
    f = rng.uniform(-2.0, 2.0, size=(n, 3))
    t = np.linspace(0.0, 3600.0, n)
    T = 20.0 + 10.0 * rng.random(n)
    u = accel_model_V(f, t, T, cal)
    f_back = accel_volts_to_g(u, t, T, cal)
    np.testing.assert_allclose(f_back, f, atol=1e-11)


def test_eq1_inversion_uses_the_coupling_terms(cal):
    """A per-axis linear inversion that ignores the couplings is measurably wrong."""
    f = np.array([[0.5, -0.3, -1.0]])
    t = np.zeros(1)
    T = np.full(1, 25.0)
    u = accel_model_V(f, t, T, cal)
    c = cal.accelerometer["x"]
    naive = (u[0, 0] - c.k0_V - c.k41_V_per_degC * 25 - c.k42_V_per_degC2 * 625) / c.k1_V_per_g
    assert abs(naive - 0.5) > 5e-4
    assert abs(accel_volts_to_g(u, t, T, cal)[0, 0] - 0.5) < 1e-12


def test_gyro_model_inverse(cal):
    w = np.array([-30.0, 0.0, 12.5])
    T = np.array([20.0, 25.0, 30.0])
    c = cal.gyroscope["z"]
    u = c.k0_V + c.k1_V_per_deg_s * w + c.k41_V_per_degC * T
    np.testing.assert_allclose(gyro_volts_to_deg_s(u, T, c), w, atol=1e-12)


def _synthetic_run(cal, rest_s=150.0, rate=25.0, drive_s=60.0, seed=0, bias_gz_deg_s=0.05,
                   k0_shift_V=(0.02, -0.015, 0.01), lat_deg=48.0):
    rng = np.random.default_rng(seed)
    n_rest = int(rest_s * rate)
    n = n_rest + int(drive_s * rate)
    t = np.arange(n) / rate
    f = np.zeros((n, 3))
    f[:, 2] = -1.0
    w_z = np.zeros(n)
    drive = np.arange(n) >= n_rest
    tau = t[drive] - rest_s
    f[drive, 0] = 0.1 * np.sin(0.3 * tau)
    f[drive, 1] = 0.2 * np.sin(0.5 * tau)
    w_z[drive] = 15.0 * np.sin(0.5 * tau)
    T = 25.0 + 0.001 * t
    k0_true = np.array([cal.accelerometer[a].k0_V for a in "xyz"]) + np.array(k0_shift_V)
    u_acc = accel_model_V(f, t, T, cal, k0_true) + rng.normal(0, 3e-4, (n, 3))
    earth_z = -np.degrees(EARTH_RATE_RAD_S * np.sin(np.radians(lat_deg)))
    c = cal.gyroscope["z"]
    u_gz = (c.k0_V + c.k1_V_per_deg_s * (w_z + earth_z + bias_gz_deg_s) + c.k41_V_per_degC * T
            + rng.normal(0, 3e-4, n))
    volts = {
        "acc_x": u_acc[:, 0], "acc_y": u_acc[:, 1], "acc_z": u_acc[:, 2], "gyro_z": u_gz,
        "temperature": T / 100.0,
    }
    return volts, t, f, w_z, n_rest


def test_rest_phase_detected_and_biases_estimated(cal):
    volts, t, f, w_z, n_rest = _synthetic_run(cal)
    imu = calibrate_imu(volts, t, cal, 25.0, 48.0)
    # detected end within 2 s before the true start of motion
    assert n_rest - 2 * 25 <= imu.rest.end_idx <= n_rest
    acc = imu.report["accelerometer"]
    for i, ax in enumerate("xyz"):
        true_shift = (0.02, -0.015, 0.01)[i]
        est = acc[ax]["k0_turn_on_V"] - cal.accelerometer[ax].k0_V
        assert est == pytest.approx(true_shift, abs=2e-5)
    gz = imu.report["gyroscope"]["z"]
    assert gz["bias_vs_file_deg_s"] == pytest.approx(0.05, abs=2e-3)
    # navigation turn rate: bias and earth rate removed exactly once
    w_nav_deg_s = np.degrees(imu.omega_z_nav_rad_s)
    assert abs(np.mean(w_nav_deg_s[: imu.rest.end_idx])) < 1e-3
    drive = slice(n_rest, None)
    assert np.sqrt(np.mean((w_nav_deg_s[drive] - w_z[drive]) ** 2)) < 0.05
    np.testing.assert_allclose(imu.f_b_g[drive, :2], f[drive, :2], atol=2e-3)


def test_no_rest_phase_is_refused(cal):
    volts, t, *_ = _synthetic_run(cal, rest_s=10.0, drive_s=120.0)
    with pytest.raises(ProcessingError, match="no rest phase"):
        calibrate_imu(volts, t, cal, 25.0, 48.0)


def test_rest_detection_on_a_quiet_recording_needs_length():
    f = np.zeros((200, 3))
    f[:, 2] = -1
    with pytest.raises(ProcessingError, match="at least"):
        detect_rest_phase(f, np.zeros(200), 25.0)


def test_sample_turn_on_biases(sample_run_dir):
    """On the shared sample: rest phase ~180 s, z accelerometer and gyro z biases vs truth."""
    from fusion.io.calibration import read_calibration

    cal = read_calibration(sample_run_dir / "calibration.json")
    d = np.loadtxt(sample_run_dir / "daq.txt", comments="#")
    extra = json.loads((sample_run_dir / "truth_extra.json").read_text())
    rate = 25.0 * (1 + extra["daq_clock_ppm"] * 1e-6)
    t = np.arange(d.shape[0]) / rate
    names = ["acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "temperature"]
    volts = {nm: d[:, i] for i, nm in enumerate(names)}
    imu = calibrate_imu(volts, t, cal, rate, 48.1316)
    assert 170.0 <= imu.rest.duration_s <= 180.5
    truth = extra["sensor_truth"]
    # z: the tilt enters only to second order, so k0 is observable at rest
    k0_z = imu.report["accelerometer"]["z"]["k0_turn_on_V"]
    assert k0_z == pytest.approx(truth["accelerometer"]["z"]["k0_V"], abs=1.5e-3)
    # gyro z: turn-on k0 plus the mean drift of the simulated bias process
    gz = truth["gyroscope"]["z"]
    true_bias_vs_file = (gz["k0_V"] - cal.gyroscope["z"].k0_V) / cal.gyroscope["z"].k1_V_per_deg_s \
        + gz["bias_deg_s_mean"]
    assert imu.report["gyroscope"]["z"]["bias_vs_file_deg_s"] == pytest.approx(
        true_bias_vs_file, abs=5e-3)
