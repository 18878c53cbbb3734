"""Tests of fusion.simulate on small generated recordings (no shared data needed).

The checks read the written files back with numpy and compare them with the physics stated in
the field-data formats: antenna geometry, PPS timing on the true DAQ clock, eq. (1) inverted
with the true coefficients, the earth rate at rest, binary layout, seeds and leap seconds.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pymap3d
import pytest

from fusion.errors import ConfigError
from fusion.simulate import SimParams, SimResult, simulate_run
from fusion.simulate.__main__ import main as cli_main
from fusion.simulate.trajectory import Trajectory
from fusion.timing.timebase import GPS_EPOCH, SECONDS_PER_WEEK, week_sow_to_t_gps_s

G = 9.80665
OMEGA_E = 7.292115e-5
LSB_V = 20.0 / 65536.0

SMALL = SimParams(
    seed=11,
    duration_s=240.0,
    rest0_s=120.0,
    rest1_s=20.0,
    stops=1,
    stop_s=8.0,
    daq_lead_s=30.0,
    gps_lag_s=10.0,
    float_s=25.0,
    outages=((170.0, 180.0),),
    missing_pps=2,
    clock_ppm=-73.0,
    tilt_roll_deg=1.2,
    tilt_pitch_deg=-0.9,
    psi0_deg=-35.0,
)


# ------------------------------------------------------------------------------------------
# readers written here on purpose (independent of fusion.io)
# ------------------------------------------------------------------------------------------
def read_pos(path: Path) -> dict[str, np.ndarray]:
    rows = [ln.split() for ln in path.read_text().splitlines() if ln and not ln.startswith("%")]
    t = np.array(
        [
            (datetime.strptime(f"{r[0]} {r[1]}", "%Y/%m/%d %H:%M:%S.%f").replace(tzinfo=UTC)
             - GPS_EPOCH).total_seconds()
            for r in rows
        ]
    )
    num = np.array([[float(x) for x in r[2:]] for r in rows]).reshape(len(rows), 13)
    return {"t": t, "llh": num[:, :3], "q": num[:, 3].astype(int), "sd": num[:, 5:8]}


def read_daq(res: SimResult) -> np.ndarray:
    run = json.loads(res.run_json.read_text())
    path = res.out_dir / run["daq_file"]
    if run["daq_encoding"] == "text":
        return np.loadtxt(path, comments=("#", "%"))
    dtype = "<f4" if run["daq_encoding"] == "float32" else "<f8"
    return np.fromfile(path, dtype=dtype).astype(np.float64).reshape(-1, 8)


def read_truth(res: SimResult) -> dict[str, np.ndarray]:
    tab = np.loadtxt(res.files["truth"], delimiter=",", skiprows=1)
    return {
        "t": week_sow_to_t_gps_s(tab[:, 0], tab[:, 1]),
        "ne": tab[:, 2:4],
        "v": tab[:, 4:6],
        "psi_deg": tab[:, 6],
    }


def daq_times(res: SimResult) -> np.ndarray:
    """True sample times from truth_extra (first sample, clock error), independent of truth.csv."""
    extra = json.loads(res.files["truth_extra"].read_text())
    run = json.loads(res.run_json.read_text())
    t0 = week_sow_to_t_gps_s(extra["daq_first_sample_gps_week"], extra["daq_first_sample_gps_sow"])
    rate = run["sample_rate_hz"] * (1.0 + extra["daq_clock_ppm"] * 1e-6)
    return float(t0) + np.arange(res.n_samples) / rate


def invert_eq1(u: np.ndarray, t_s: np.ndarray, temp: np.ndarray, acc: dict) -> np.ndarray:
    """Newton solve of the three coupled eq. (1) for f (g) given u (V), shape (n, 3)."""
    ax = ("x", "y", "z")
    others = [(1, 2), (0, 2), (0, 1)]
    k = [acc[a] for a in ax]
    f = np.column_stack([(u[:, i] - k[i]["k0_V"]) / k[i]["k1_V_per_g"] for i in range(3)])
    for _ in range(20):
        r = np.empty_like(f)
        jac = np.zeros((len(f), 3, 3))
        for i in range(3):
            c = k[i]
            o1, o2 = others[i]
            fi = f[:, i]
            r[:, i] = (
                c["k0_V"] + c["k01_V_per_s"] * t_s + c["k02_V_per_s2"] * t_s**2
                + c["k1_V_per_g"] * fi + c["k2_V_per_g2"] * fi**2 + c["k3_V_per_g3"] * fi**3
                + c["k_no_V_per_g"][0] * f[:, o1] + c["k_no_V_per_g"][1] * f[:, o2]
                + c["k_cc_V_per_g2"][0] * fi * f[:, o1] + c["k_cc_V_per_g2"][1] * fi * f[:, o2]
                + c["k41_V_per_degC"] * temp + c["k42_V_per_degC2"] * temp**2
                - u[:, i]
            )
            jac[:, i, i] = (
                c["k1_V_per_g"] + 2 * c["k2_V_per_g2"] * fi + 3 * c["k3_V_per_g3"] * fi**2
                + c["k_cc_V_per_g2"][0] * f[:, o1] + c["k_cc_V_per_g2"][1] * f[:, o2]
            )
            jac[:, i, o1] = c["k_no_V_per_g"][0] + c["k_cc_V_per_g2"][0] * fi
            jac[:, i, o2] = c["k_no_V_per_g"][1] + c["k_cc_V_per_g2"][1] * fi
        step = np.linalg.solve(jac, r[..., None])[..., 0]
        f = f - step
        if np.max(np.abs(step)) < 1e-13:
            break
    return f


def c_n_b(psi: np.ndarray, roll: float, pitch: float) -> np.ndarray:
    """C_n^b = R_x(roll) R_y(pitch) R_z(psi), written out element by element."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    c, s = np.cos(psi), np.sin(psi)
    m = np.empty((len(psi), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 0, 2] = cp * c, cp * s, -sp
    m[:, 1, 0] = sr * sp * c - cr * s
    m[:, 1, 1] = sr * sp * s + cr * c
    m[:, 1, 2] = sr * cp
    m[:, 2, 0] = cr * sp * c + sr * s
    m[:, 2, 1] = cr * sp * s - sr * c
    m[:, 2, 2] = cr * cp
    return m


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> SimResult:
    return simulate_run(tmp_path_factory.mktemp("sim_small"), SMALL)


# ------------------------------------------------------------------------------------------
def test_files_exist_with_the_shared_structure(small: SimResult) -> None:
    d = small.out_dir
    run = json.loads((d / "run.json").read_text())
    assert run["format"] == "field-run/1"
    assert run["daq_channels"] == [
        "acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "temperature", "time_reference"
    ]
    names = [run["daq_file"], run["calibration_file"]] + [
        run["gps_files"][kind][ant]
        for kind in ("carrier_phase", "pseudorange")
        for ant in ("antenna_1", "antenna_2")
    ]
    for name in names + ["truth.csv", "truth_extra.json"]:
        assert (d / name).is_file(), name
    assert datetime.fromisoformat(run["marker_utc"].replace("Z", "+00:00")).microsecond == 0
    assert run["base_llh"] == [SMALL.base_lat_deg, SMALL.base_lon_deg, SMALL.base_h_m]

    cal = json.loads((d / "calibration.json").read_text())
    assert cal["format"] == "imu-calibration/1"
    for axis in "xyz":
        assert set(cal["accelerometer"][axis]) >= {"k0_V", "k1_V_per_g", "k_no_V_per_g"}
        assert len(cal["accelerometer"][axis]["k_cc_V_per_g2"]) == 2
        assert set(cal["gyroscope"][axis]) >= {"k0_V", "k1_V_per_deg_s", "k41_V_per_degC"}

    volts = read_daq(small)
    assert volts.shape == (small.n_samples, 8)
    codes = volts / LSB_V  # 16-bit conversions (text keeps 5 decimals: <= 1e-5 V off)
    assert np.max(np.abs(codes - np.round(codes))) * LSB_V < 1.1e-5
    assert np.all(np.abs(volts) <= 10.0)

    header = (d / "truth.csv").read_text().splitlines()[0]
    assert header == "gps_week,gps_sow,north_m,east_m,v_north_m_s,v_east_m_s,heading_deg"
    truth = read_truth(small)
    assert len(truth["t"]) == small.n_samples
    extra = json.loads((d / "truth_extra.json").read_text())
    for key in (
        "daq_first_sample_gps_week", "daq_first_sample_gps_sow", "daq_clock_ppm",
        "gps_minus_utc_s", "marker_start_gps_sow", "sensor_truth", "params",
    ):
        assert key in extra
    np.testing.assert_allclose(truth["t"], daq_times(small), atol=2e-6)

    pos_lines = (d / "rover1_cp.pos").read_text().splitlines()
    assert "% pos mode  : Kinematic" in pos_lines
    assert any(ln.startswith("% ref pos") for ln in pos_lines)
    assert any(ln.startswith("%  GPST") and "ratio" in ln for ln in pos_lines)
    assert "% pos mode  : DGPS/DGNSS" in (d / "rover1_pr.pos").read_text().splitlines()


def test_truth_is_kinematically_consistent(small: SimResult) -> None:
    truth = read_truth(small)
    dt = np.diff(truth["t"])
    v_cd = (truth["ne"][2:] - truth["ne"][:-2]) / (dt[1:] + dt[:-1])[:, None]
    assert np.max(np.abs(v_cd - truth["v"][1:-1])) < 2e-3  # (5-decimal rounding / 0.08 s)
    speed = np.hypot(truth["v"][:, 0], truth["v"][:, 1])
    moving = speed > 0.5
    psi_v = np.degrees(np.arctan2(truth["v"][moving, 1], truth["v"][moving, 0]))
    dpsi = (psi_v - truth["psi_deg"][moving] + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(dpsi)) < 0.01  # no side slip
    tau = truth["t"] - truth["t"][0]
    rest = tau < SMALL.rest0_s
    assert np.all(speed[rest] == 0.0)
    np.testing.assert_allclose(truth["psi_deg"][rest], SMALL.psi0_deg % 360.0, atol=1e-5)
    assert speed.max() == pytest.approx(SMALL.speed_m_s, abs=1e-4)
    assert np.all(speed[tau > small.motion_end_t_gps_s - small.t0_gps_s + 0.01] == 0.0)
    # the stops: zero-speed stretches between the start and the end of the motion
    driving = (truth["t"] > small.motion_start_t_gps_s + 1.0) & (
        truth["t"] < small.motion_end_t_gps_s - 1.0)
    stopped = (speed == 0.0) & driving
    starts = np.flatnonzero(stopped[1:] & ~stopped[:-1])
    assert len(starts) == SMALL.stops


def test_trajectory_derivatives_and_circuit_geometry() -> None:
    p = SimParams(laps=2.0, stops=1, transition_m=3.0)
    traj = Trajectory.from_params(p)
    circuit = traj.circuit
    perimeter = 2 * p.l1_m + 2 * p.l2_m + 2 * math.pi * p.radius_m
    assert circuit.perimeter_m == pytest.approx(perimeter, rel=1e-12)
    assert np.max(np.abs(circuit.lap_ne_m)) < 1e-9  # the circuit closes
    dt = 1e-3
    tau = np.arange(p.rest0_s - 5.0, traj.profile.duration_s, dt)
    k = traj.evaluate(tau)
    v_num = np.gradient(k.p_ne_m, dt, axis=0)[2:-2]
    a_num = np.gradient(k.v_ne_m_s, dt, axis=0)[2:-2]
    w_num = np.gradient(k.psi_rad, dt)[2:-2]
    assert np.max(np.abs(v_num - k.v_ne_m_s[2:-2])) < 1e-5
    assert np.max(np.abs(a_num - k.a_ne_m_s2[2:-2])) < 1e-4
    assert np.max(np.abs(w_num - k.omega_z_rad_s[2:-2])) < 1e-5
    # on an arc at cruise speed: centripetal v^2 / R, yaw rate v / R
    cruise = np.abs(k.speed_m_s - p.speed_m_s) < 1e-9
    lateral = np.abs(-np.sin(k.psi_rad) * k.a_ne_m_s2[:, 0] + np.cos(k.psi_rad) * k.a_ne_m_s2[:, 1])
    assert np.max(lateral[cruise]) == pytest.approx(p.speed_m_s**2 / p.radius_m, rel=1e-9)
    assert np.max(k.omega_z_rad_s) == pytest.approx(p.speed_m_s / p.radius_m, rel=1e-9)
    # two laps: the heading turned by 4 pi and the vehicle is back at its start
    assert k.psi_rad[-1] - k.psi_rad[0] == pytest.approx(4 * math.pi, abs=1e-9)
    np.testing.assert_allclose(k.p_ne_m[-1], [p.start_north_m, p.start_east_m], atol=1e-6)


@pytest.mark.slow
def test_an_hour_at_25_hz(tmp_path: Path) -> None:
    """An hour of samples at 25 Hz with the DAQ clock's error (timed in
    scripts/bench_readers.py)."""
    res = simulate_run(tmp_path, SimParams(duration_s=3600.0, encoding="float32"))
    assert res.n_samples == pytest.approx(3600 * 25 * (1 + 42e-6), abs=2)


def test_pos_files_centre_equals_truth(small: SimResult) -> None:
    truth = read_truth(small)
    base = (SMALL.base_lat_deg, SMALL.base_lon_deg, SMALL.base_h_m)
    sols = {}
    for name in ("rover1_cp", "rover2_cp", "rover1_pr", "rover2_pr"):
        sol = read_pos(small.out_dir / f"{name}.pos")
        n, e, dn = pymap3d.geodetic2ned(*sol["llh"].T, *base)
        sol["ned"] = np.column_stack([n, e, dn])
        sols[name] = sol
    t = sols["rover1_cp"]["t"]
    assert np.all(t == np.round(t))
    np.testing.assert_array_equal(t, sols["rover2_pr"]["t"])
    tau = t - small.t0_gps_s
    assert tau[0] >= SMALL.daq_lead_s and tau[0] < SMALL.daq_lead_s + 1.0
    assert not np.any((tau >= 170.0) & (tau <= 180.0)), "outage epochs must be missing"
    assert np.any((tau > 160.0) & (tau < 170.0)) and np.any((tau > 180.0) & (tau < 190.0))

    true_ne = np.column_stack([np.interp(t, truth["t"], truth["ne"][:, i]) for i in (0, 1)])
    q = sols["rover1_cp"]["q"]
    fixed = q == 1
    assert np.all(q[tau < SMALL.daq_lead_s + SMALL.float_s - 1.0] == 2)
    assert np.all(fixed[tau >= SMALL.daq_lead_s + SMALL.float_s + 1.0])

    centre = 0.5 * (sols["rover1_cp"]["ned"] + sols["rover2_cp"]["ned"])
    err = np.hypot(*(centre[:, :2] - true_ne).T)
    rms_fixed = math.sqrt(np.mean(err[fixed] ** 2))
    assert 0.002 < rms_fixed < 0.012, rms_fixed  # 7 mm per axis per antenna, halved by 2
    assert 0.05 < np.median(err[~fixed]) < 0.5  # float: decimetres
    np.testing.assert_allclose(centre[fixed, 2], -SMALL.rover_up_m, atol=0.08)

    # baseline: 1.40 m along the heading (azimuth 0), antenna 2 ahead of antenna 1
    b = sols["rover2_cp"]["ned"][fixed] - sols["rover1_cp"]["ned"][fixed]
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), 1.40, atol=0.04)
    psi_true = np.radians(np.interp(t[fixed], truth["t"], np.unwrap(np.radians(
        truth["psi_deg"])) * 180.0 / np.pi))
    psi_b = np.arctan2(b[:, 1], b[:, 0])
    dpsi = np.degrees((psi_b - psi_true + np.pi) % (2 * np.pi) - np.pi)
    assert np.sqrt(np.mean(dpsi**2)) < 1.0

    pr_centre = 0.5 * (sols["rover1_pr"]["ned"] + sols["rover2_pr"]["ned"])
    pr_err = np.hypot(*(pr_centre[:, :2] - true_ne).T)
    assert 0.2 < math.sqrt(np.mean(pr_err**2)) < 2.0
    assert np.all(sols["rover1_pr"]["q"] == 4)
    # pseudorange errors are time-correlated: lag-1 autocorrelation well above zero
    e1 = sols["rover1_pr"]["ned"][:, 0] - true_ne[:, 0]
    e1 = e1 - e1.mean()
    assert np.corrcoef(e1[:-1], e1[1:])[0, 1] > 0.3


def test_antenna_azimuth_90_puts_antenna_2_right(tmp_path: Path) -> None:
    p = replace(SMALL, antenna_1_to_2_azimuth_in_body_deg=90.0, outages=(), missing_pps=0)
    res = simulate_run(tmp_path, p)
    truth = read_truth(res)
    base = (p.base_lat_deg, p.base_lon_deg, p.base_h_m)
    s1 = read_pos(tmp_path / "rover1_cp.pos")
    s2 = read_pos(tmp_path / "rover2_cp.pos")
    fixed = s1["q"] == 1
    n1, e1, _ = pymap3d.geodetic2ned(*s1["llh"][fixed].T, *base)
    n2, e2, _ = pymap3d.geodetic2ned(*s2["llh"][fixed].T, *base)
    psi = np.radians(np.interp(s1["t"][fixed], truth["t"], np.degrees(np.unwrap(np.radians(
        truth["psi_deg"])))))
    az = np.arctan2(e2 - e1, n2 - n1)
    d = np.degrees((az - psi - np.pi / 2 + np.pi) % (2 * np.pi) - np.pi)
    assert np.sqrt(np.mean(d**2)) < 1.0


def _rising_edges(u: np.ndarray, threshold: float = 2.5) -> np.ndarray:
    high = u > threshold
    return np.flatnonzero(high[1:] & ~high[:-1]) + 1


def test_pps_rising_edges_at_integer_gps_seconds(small: SimResult) -> None:
    volts = read_daq(small)
    u = volts[:, 7]
    t = daq_times(small)
    extra = json.loads(small.files["truth_extra"].read_text())
    marker_t = float(week_sow_to_t_gps_s(
        extra["daq_first_sample_gps_week"], extra["marker_start_gps_sow"]))
    k = _rising_edges(u)
    t_edge = t[k]
    is_marker = np.abs(t_edge - marker_t) < 0.05
    assert is_marker.sum() == 1
    pps_k = k[~is_marker]
    # the first sample above half level comes within one sample period (plus the analog rise
    # to half level, tau ln 2) after an integer GPS second
    tau = SMALL.timeref_tau_s
    frac = t[pps_k] - np.floor(t[pps_k])
    assert np.all(frac > 0.8 * tau * math.log(2.0))
    assert np.all(frac < 1.0 / small.sample_rate_true_hz + 1.2 * tau * math.log(2.0))
    # and the sample two before is before that second
    assert np.all(t[pps_k - 2] < np.floor(t[pps_k]))
    # the analog level at the first high sample gives the edge to sub-sample precision
    v = u[pps_k]
    ok = v < 4.8
    assert ok.sum() > 10
    t_on = t[pps_k[ok]] + tau * np.log(1.0 - v[ok] / SMALL.timeref_high_V)
    assert np.max(np.abs(t_on - np.round(t_on))) < 3e-4
    # at the nominal rate (clock error ignored) the edges would not line up
    t_nominal = t[0] + np.arange(len(t)) / SMALL.sample_rate_hz
    drift = (t_nominal - t)[pps_k[-1]]
    assert abs(drift) > 0.01  # -73 ppm over ~4 min: > 15 ms
    # count: every second of the DAQ span minus the missing ones
    seconds = np.floor(t[pps_k])
    expected = np.arange(math.floor(t[0]) + 1, math.floor(t[-1]) + 1)
    missing = set(expected) - set(seconds)
    want = {float(week_sow_to_t_gps_s(extra["daq_first_sample_gps_week"], s))
            for s in extra["pps_missing_gps_sow"]}
    assert missing == want and len(want) == SMALL.missing_pps
    # marker: high for 0.5 s from marker_utc + leap + delay
    run = json.loads(small.run_json.read_text())
    marker_utc = datetime.fromisoformat(run["marker_utc"].replace("Z", "+00:00"))
    t_marker_second = (marker_utc - GPS_EPOCH).total_seconds() + extra["gps_minus_utc_s"]
    assert marker_t - t_marker_second == pytest.approx(SMALL.marker_delay_s, abs=1e-6)
    width = np.sum((u > 2.5) & (t >= marker_t - 0.01) & (t < marker_t + 0.7)) / 25.0
    assert width == pytest.approx(0.5, abs=0.05)


def test_marker_can_swallow_the_next_pps(tmp_path: Path) -> None:
    p = replace(SMALL, marker_swallows_pps=True, missing_pps=0, outages=())
    res = simulate_run(tmp_path, p)
    u = read_daq(res)[:, 7]
    t = daq_times(res)
    k = _rising_edges(u)
    falls = np.flatnonzero((u[:-1] > 2.5) & (u[1:] <= 2.5)) + 1
    widths = t[falls[: len(k)]] - t[k] if falls[0] > k[0] else t[falls[1:len(k) + 1]] - t[k]
    long_pulse = np.flatnonzero(widths > 0.3)
    assert len(long_pulse) == 1
    i = long_pulse[0]
    covered = math.floor(t[k[i]]) + 1.0  # the integer second inside the marker pulse
    assert t[k[i]] < covered < t[falls[falls > k[i]][0]]
    assert len(res.swallowed_pps_t_gps_s) == 1 and res.swallowed_pps_t_gps_s[0] == covered
    # no separate rising edge at that second
    assert not np.any(np.abs(t[k] - covered) < 0.05)


def test_eq1_with_true_coefficients_recovers_specific_force(small: SimResult) -> None:
    volts = read_daq(small)
    extra = json.loads(small.files["truth_extra"].read_text())
    acc = extra["sensor_truth"]["accelerometer"]
    tcal = extra["sensor_truth"]["temperature"]
    t = daq_times(small)
    tau = t - t[0]
    temp = (volts[:, 6] - tcal["offset_V"]) * tcal["scale_degC_per_V"]
    f_g = invert_eq1(volts[:, :3], tau, temp, acc)
    # against the simulator's in-memory truth (f + bias): residual is the white noise
    resid = f_g - (small.truth.f_b_m_s2 / G + small.truth.acc_bias_g)
    noise = SMALL.acc_noise_g
    for i in range(3):
        assert abs(resid[:, i].mean()) < 4 * noise / math.sqrt(len(resid)) + 2e-5
        assert resid[:, i].std() == pytest.approx(math.hypot(noise, 1.5e-4 / 2.05), rel=0.1)

    # against physics derived from truth.csv alone: at rest, gravity through the tilt
    roll, pitch = math.radians(SMALL.tilt_roll_deg), math.radians(SMALL.tilt_pitch_deg)
    rest = tau < SMALL.rest0_s - 1.0
    expect = np.array(
        [math.sin(pitch), -math.sin(roll) * math.cos(pitch), -math.cos(roll) * math.cos(pitch)]
    )
    np.testing.assert_allclose(f_g[rest].mean(axis=0), expect, atol=6e-4)

    # while driving: C_b^n f_b + g_n = d v_n / dt (centripetal part included), smoothed 1 s
    truth = read_truth(small)
    psi = np.unwrap(np.radians(truth["psi_deg"]))
    f_n = np.einsum("kji,kj->ki", c_n_b(psi, roll, pitch), f_g * G)
    a_from_f = f_n[:, :2]
    a_from_v = np.gradient(truth["v"], t, axis=0)
    w = np.ones(25) / 25.0
    sm_f = np.column_stack([np.convolve(a_from_f[:, i], w, "valid") for i in (0, 1)])
    sm_v = np.column_stack([np.convolve(a_from_v[:, i], w, "valid") for i in (0, 1)])
    moving = np.convolve(np.hypot(*truth["v"].T), w, "valid") > 1.0
    d = sm_f[moving] - sm_v[moving]
    assert np.max(np.abs(sm_v[moving])) > 2.0  # tight turns are in there
    assert np.sqrt(np.mean(d**2)) < 0.005
    np.testing.assert_allclose(f_n[rest, 2].mean(), -G, atol=0.005)


def test_gyro_at_rest_sees_earth_rate_plus_bias(tmp_path: Path) -> None:
    p = replace(SMALL, gyro_noise_deg_s=0.01, rest0_s=200.0, duration_s=260.0, missing_pps=0,
                outages=(), base_lat_deg=-33.9, psi0_deg=70.0)
    res = simulate_run(tmp_path, p)
    volts = read_daq(res)
    extra = json.loads(res.files["truth_extra"].read_text())
    gyro = extra["sensor_truth"]["gyroscope"]
    tcal = extra["sensor_truth"]["temperature"]
    temp = (volts[:, 6] - tcal["offset_V"]) * tcal["scale_degC_per_V"]
    t = daq_times(res)
    rest = (t - t[0]) < p.rest0_s
    lat = math.radians(p.base_lat_deg)
    omega_n = OMEGA_E * np.array([math.cos(lat), 0.0, -math.sin(lat)])
    cnb = c_n_b(np.array([math.radians(p.psi0_deg)]), math.radians(p.tilt_roll_deg),
                math.radians(p.tilt_pitch_deg))[0]
    earth_b_deg_s = np.degrees(cnb @ omega_n)
    n = rest.sum()
    for i, axis in enumerate("xyz"):
        g = gyro[axis]
        w = (volts[rest, 3 + i] - g["k0_V"] - g["k41_V_per_degC"] * temp[rest]
             - g["k42_V_per_degC2"] * temp[rest] ** 2) / g["k1_V_per_deg_s"]
        want = earth_b_deg_s[i] + g["bias_deg_s_rest0_mean"]
        tol = 4 * math.hypot(0.01, 0.3 * LSB_V / 0.02) / math.sqrt(n) + 2e-5
        assert w.mean() == pytest.approx(want, abs=tol), axis
    # south of the equator the vertical earth rate points up: body z (down) sees +Omega sin|lat|
    assert earth_b_deg_s[2] > 0.002


def test_float32_binary_layout(tmp_path: Path) -> None:
    p = replace(SMALL, encoding="float32")
    res = simulate_run(tmp_path, p)
    path = tmp_path / "daq.bin"
    run = json.loads(res.run_json.read_text())
    assert run["daq_file"] == "daq.bin" and run["daq_encoding"] == "float32"
    size = path.stat().st_size
    assert size % (8 * 4) == 0 and size // 32 == res.n_samples
    back = np.fromfile(path, dtype="<f4").reshape(-1, 8)
    np.testing.assert_allclose(back, res.truth.volts, atol=1e-6)
    res64 = simulate_run(tmp_path / "f64", replace(p, encoding="float64"))
    back64 = np.fromfile(res64.files["daq"], dtype="<f8").reshape(-1, 8)
    np.testing.assert_array_equal(back64, res.truth.volts)  # same seed: same data


def test_seeds_change_the_data_and_repeat_exactly(tmp_path: Path) -> None:
    p = replace(SMALL, duration_s=180.0, rest0_s=120.0, rest1_s=5.0, stops=0, outages=(),
                missing_pps=0)
    a = simulate_run(tmp_path / "a", p)
    b = simulate_run(tmp_path / "b", replace(p, seed=p.seed + 1))
    a2 = simulate_run(tmp_path / "a2", p)
    assert a2.sensor_truth == a.sensor_truth
    assert not np.allclose(a.truth.volts[:, :7], b.truth.volts[:, :7])
    assert a.calibration_file != b.calibration_file
    assert (tmp_path / "a" / "rover1_cp.pos").read_text() != (
        tmp_path / "b" / "rover1_cp.pos").read_text()
    for name in ("daq.txt", "rover1_cp.pos", "rover2_pr.pos", "calibration.json", "truth.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "a2" / name).read_bytes(), name


def test_calibration_file_k0_is_from_an_earlier_power_on(small: SimResult) -> None:
    cal = json.loads(small.files["calibration"].read_text())
    truth = small.sensor_truth
    dk0 = [cal["accelerometer"][a]["k0_V"] - truth["accelerometer"][a]["k0_V"] for a in "xyz"]
    assert max(abs(x) for x in dk0) > 0.003  # tens of mV typical
    for a in "xyz":
        rel = cal["accelerometer"][a]["k1_V_per_g"] / truth["accelerometer"][a]["k1_V_per_g"]
        assert rel != 1.0 and abs(rel - 1.0) < 3e-3
        assert cal["gyroscope"][a]["k0_V"] != truth["gyroscope"][a]["k0_V"]


def test_leap_seconds_after_2017(tmp_path: Path) -> None:
    start = datetime(2021, 3, 9, 14, 2, 11, 250000, tzinfo=UTC)
    p = replace(SMALL, start_utc=start, duration_s=180.0, rest1_s=5.0, stops=0, outages=(),
                missing_pps=0)
    res = simulate_run(tmp_path, p)
    extra = json.loads(res.files["truth_extra"].read_text())
    assert extra["gps_minus_utc_s"] == 18 and res.gps_minus_utc_s == 18
    t0 = week_sow_to_t_gps_s(extra["daq_first_sample_gps_week"], extra["daq_first_sample_gps_sow"])
    assert float(t0) == pytest.approx((start - GPS_EPOCH).total_seconds() + 18, abs=1e-6)
    assert extra["daq_first_sample_gps_week"] == int(float(t0) // SECONDS_PER_WEEK)
    run = json.loads(res.run_json.read_text())
    assert run["marker_utc"] == "2021-03-09T14:02:46Z"  # floor(start + 35 s)
    old = simulate_run(tmp_path / "old", replace(p, start_utc=datetime(1998, 5, 14, 10)))
    assert old.gps_minus_utc_s == 12


def test_bad_settings_raise_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as exc:
        simulate_run(tmp_path, replace(SMALL, rest0_s=60.0))
    assert exc.value.key == "rest0_s"
    with pytest.raises(ConfigError) as exc:
        simulate_run(tmp_path, replace(SMALL, duration_s=150.0))
    assert exc.value.key == "duration_s"
    with pytest.raises(ConfigError) as exc:
        simulate_run(tmp_path, replace(SMALL, encoding="int16"))
    assert exc.value.key == "encoding"
    with pytest.raises(ConfigError) as exc:  # 2016-12-31T23:59:60 is inside the run
        simulate_run(tmp_path, replace(SMALL, start_utc=datetime(2016, 12, 31, 23, 58, tzinfo=UTC)))
    assert exc.value.key == "start_utc"


def test_cli_writes_a_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    rc = cli_main([str(out), "--seed", "3", "--minutes", "3.5", "--encoding", "float64",
                   "--outage", "150", "160", "--azimuth-deg", "90", "--clock-ppm", "55",
                   "--date", "2019-07-01T08:00:00Z", "--lat", "47.0", "--lon", "8.5"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["gps_minus_utc_s"] == 18 and summary["duration_s"] == 210.0
    run = json.loads((out / "run.json").read_text())
    assert run["daq_encoding"] == "float64" and run["antenna_1_to_2_azimuth_in_body_deg"] == 90.0
    assert (out / "daq.bin").stat().st_size == summary["n_samples"] * 64
    extra = json.loads((out / "truth_extra.json").read_text())
    assert extra["daq_clock_ppm"] == 55.0
    t = read_pos(out / "rover1_cp.pos")["t"]
    t0 = float(week_sow_to_t_gps_s(extra["daq_first_sample_gps_week"],
                                   extra["daq_first_sample_gps_sow"]))
    assert not np.any((t - t0 >= 150.0) & (t - t0 <= 160.0))
    assert cli_main([str(tmp_path / "bad"), "--rest0", "30"]) == 2


def test_carrier_phase_is_float_again_after_an_outage(tmp_path: Path) -> None:
    p = replace(SMALL, refloat_s=10.0, missing_pps=0)
    res = simulate_run(tmp_path, p)
    sol = read_pos(tmp_path / "rover2_cp.pos")
    tau = sol["t"] - res.t0_gps_s
    after = (tau > 180.0) & (tau <= 190.0)
    assert after.sum() == 10 and np.all(sol["q"][after] == 2)
    assert np.all(sol["q"][(tau > 191.0)] == 1)
    np.testing.assert_allclose(sol["sd"][after, 0], p.float_sd_m)
