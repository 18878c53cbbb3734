"""Eq. (1) inversion, gyro model and turn-on biases from the detected rest phase."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fusion.io.calibration import parse_calibration
from fusion.sensors.calibration import (
    EARTH_RATE_RAD_S,
    GnssMotion,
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


def _speed_m_s(f_x_g, drive, rate, v0_m_s):
    """The along-track speed of the synthetic drive (f_x integrated from v0)."""
    return np.where(drive, v0_m_s + np.cumsum(np.where(drive, f_x_g, 0.0)) * 9.80665 / rate, 0.0)


def _synthetic_run(cal, rest_s=150.0, rate=25.0, drive_s=60.0, seed=0, bias_gz_deg_s=0.05,
                   k0_shift_V=(0.02, -0.015, 0.01), lat_deg=48.0, v0_m_s=None, straight_s=0.0):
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
    if straight_s > 0.0:  # a straight at a gentle speed change first
        first = np.flatnonzero(drive)[tau < straight_s]
        w_z[first] = 0.0
        f[first, 0] *= 0.2
    if v0_m_s is not None:  # lateral specific force = speed x turn rate (a car, no side slip)
        f[:, 1] = _speed_m_s(f[:, 0], drive, rate, v0_m_s) * np.radians(w_z) / 9.80665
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


def test_brief_rest_is_not_an_error_and_levels_in_motion(cal):
    """10 s of rest (< 30 s): no rest phase, a reason, and no error; the x/y/z k0 level the
    platform in the first 10 s of GNSS-covered motion with the motion's own acceleration
    (along-track and centripetal, from the GNSS velocity) taken out."""
    volts, t, f, w_z, n_rest = _synthetic_run(cal, rest_s=10.0, drive_s=120.0, v0_m_s=8.0,
                                              straight_s=30.0)
    # the GNSS sees what the IMU senses: the along-track acceleration f_x integrated, and the
    # course turning at w_z (the lateral acceleration f_y = v w_z)
    drive = np.arange(t.size) >= n_rest
    speed = _speed_m_s(f[:, 0], drive, 25.0, 8.0)
    course = np.cumsum(np.radians(w_z)) / 25.0
    ep = np.arange(n_rest, t.size, 25)  # GNSS from the start of the motion
    v_ne = np.column_stack([speed * np.cos(course), speed * np.sin(course)])[ep]
    gnss = GnssMotion(t_s=t[ep], v_ne_m_s=v_ne)
    imu = calibrate_imu(volts, t, cal, 25.0, 48.0, gnss=gnss)
    assert not imu.rest.found and imu.rest.end_idx == 0
    rep = imu.report["rest"]
    assert rep["found"] is False and "no rest phase" in rep["reason"]
    assert "10 s of steady straight motion" in imu.report["levelling"]
    # within 3 mg (6 mV; the turn-on shifts are 5-10 mg): the GNSS accelerations are
    # central differences of 1 Hz velocities in 15 deg/s turns
    for i, ax in enumerate("xyz"):
        est = imu.report["accelerometer"][ax]["k0_turn_on_V"] - cal.accelerometer[ax].k0_V
        true_shift = (0.02, -0.015, 0.01)[i]
        assert est == pytest.approx(true_shift, abs=3e-3 * 2.05)
    # gyros keep the file's k0: the filter's bias states take the turn-on change
    assert imu.report["gyroscope"]["z"]["bias_vs_file_deg_s"] == 0.0


def test_a_quiet_imu_moving_by_gnss_is_not_at_rest():
    """A car cruising on a smooth highway: the IMU is as quiet as at rest, the GNSS says
    30 m/s. No rest phase (the IMU alone took 60 s of it for rest)."""
    rate = 100.0
    n = int(60 * rate)
    rng = np.random.default_rng(3)
    f = np.zeros((n, 3))
    f[:, 2] = -1.0
    f[:, :2] += rng.normal(0, 2e-3, (n, 2))
    w = rng.normal(0, 0.05, n)
    t = np.arange(n) / rate
    alone = detect_rest_phase(f, w, rate, min_rest_s=10.0)
    assert alone.found and alone.duration_s > 55.0
    ep = np.arange(0.05, 60.0, 0.1)
    gnss = GnssMotion(t_s=ep, v_ne_m_s=np.column_stack([np.full(ep.size, 30.0),
                                                         np.zeros(ep.size)]))
    rest = detect_rest_phase(f, w, rate, min_rest_s=10.0, gnss=gnss, t_s=t)
    assert not rest.found and rest.end_idx == 0
    assert "GNSS speed is 30.0 m/s" in rest.reason
    # GNSS at rest agrees with the IMU: the rest phase stands; the car leaving at 20 s ends it
    v = np.where(ep < 20.0, 0.02, 15.0)
    gnss = GnssMotion(t_s=ep, v_ne_m_s=np.column_stack([v, np.zeros(ep.size)]))
    rest = detect_rest_phase(f, w, rate, min_rest_s=10.0, gnss=gnss, t_s=t)
    assert rest.found and 18.0 <= rest.duration_s <= 20.0


def test_pseudorange_speed_noise_does_not_end_a_rest():
    rate = 25.0
    n = int(60 * rate)
    f = np.zeros((n, 3))
    f[:, 2] = -1.0
    t = np.arange(n) / rate
    rng = np.random.default_rng(1)
    ep = np.arange(0.0, 60.0, 1.0)
    p = rng.normal(0, 0.8, (ep.size, 2))  # pseudorange positions of a standing car
    gnss = GnssMotion.from_track(ep, p, None, np.full(ep.size, 0.8))
    assert gnss.speed_sd_m_s > 0.5
    rest = detect_rest_phase(f, np.zeros(n), rate, min_rest_s=10.0, gnss=gnss, t_s=t)
    assert rest.found and rest.duration_s > 55.0


def test_rest_detection_on_a_short_recording_says_why():
    f = np.zeros((200, 3))
    f[:, 2] = -1
    rest = detect_rest_phase(f, np.zeros(200), 25.0)
    assert not rest.found and "at least 30 s" in rest.reason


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
