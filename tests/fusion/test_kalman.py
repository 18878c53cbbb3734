"""The 5-state LKF of section V: van Loan Q, numba core vs the filterpy oracle, behaviour."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from field_data import field_data_path
from filterpy.common import van_loan_discretization
from scipy.integrate import cumulative_trapezoid

from fusion.nav.kalman import (
    PAPER_P0_DIAG,
    PAPER_QC_DIAG,
    PAPER_R_DIAG,
    LkfResult,
    discrete_q,
    error_dynamics,
    run_lkf,
    run_lkf_filterpy,
    van_loan_q,
    wrap_pi,
)
from fusion.nav.measurements import align_fixes
from fusion.nav.strapdown import integrate

RATE_HZ = 25.0
T0_S = 0.013  # IMU sample times are offset from the integer GPS seconds


# ---------------------------------------------------------------------------------------------
# synthetic drive (also used by test_smoother.py)
# ---------------------------------------------------------------------------------------------


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * u))


def _speed(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Speed (m/s) and its derivative: rest 0-5 s, up to 7 m/s by 12 s, down to 4 m/s 90-96 s."""
    v = 7.0 * _smoothstep((t - 5.0) / 7.0) - 3.0 * _smoothstep((t - 90.0) / 6.0)
    in1 = (t > 5.0) & (t < 12.0)
    in2 = (t > 90.0) & (t < 96.0)
    dv = np.where(in1, 7.0 * np.pi / 14.0 * np.sin(np.pi * (t - 5.0) / 7.0), 0.0)
    dv -= np.where(in2, 3.0 * np.pi / 12.0 * np.sin(np.pi * (t - 90.0) / 6.0), 0.0)
    return v, dv


def _yaw_rate(t: np.ndarray) -> np.ndarray:
    """A full circle at 0.35 rad/s (30-50 s), then a slower left turn (70-85 s)."""
    w = 0.35 * (_smoothstep((t - 30.0) / 2.0) - _smoothstep((t - 48.0) / 2.0))
    w -= 0.15 * (_smoothstep((t - 70.0) / 2.0) - _smoothstep((t - 83.0) / 2.0))
    return w


@dataclass
class Drive:
    t_s: np.ndarray  # (n,) sample times
    truth: np.ndarray  # (n, 5) true nav at the samples
    f_b_m_s2: np.ndarray
    omega_z_rad_s: np.ndarray
    dt_s: np.ndarray
    start: int
    meas_idx: np.ndarray
    meas_shift_s: np.ndarray
    meas_z: np.ndarray
    meas_R_diag: np.ndarray  # noqa: N815 (the name run_lkf uses)
    truth_fix: np.ndarray  # (m, 5) true nav at the fix times


def simulate_drive(seed: int = 0, duration_s: float = 120.0, fix_every_s: float = 1.0,
                   accel_noise: float = 0.05, gyro_noise: float = 0.002,
                   accel_bias: tuple[float, float] = (0.03, -0.02), gyro_bias: float = 0.002,
                   sd_pos: float = 0.02, sd_vel: float = 0.03, sd_psi: float = 0.01,
                   psi0: float = 0.3, drop_heading_every: int = 3) -> Drive:
    """Truth (circle + straights) on a 1 ms grid, a 25 Hz IMU with bias/noise, GPS fixes.

    The IMU sample k holds the motion over [t_k, t_k+1] (values at mid-interval) plus noise and
    bias. GPS fixes at whole seconds (every ``fix_every_s``), each applied at the first IMU sample
    at or after it with the shift ``t_sample - t_fix``; every ``drop_heading_every``-th fix has no
    heading.
    """
    rng = np.random.default_rng(seed)
    t_f = np.arange(0.0, duration_s + 1.0, 1e-3)
    v_f, _ = _speed(t_f)
    psi_f = psi0 + cumulative_trapezoid(_yaw_rate(t_f), t_f, initial=0.0)
    vn_f, ve_f = v_f * np.cos(psi_f), v_f * np.sin(psi_f)
    pn_f = 100.0 + cumulative_trapezoid(vn_f, t_f, initial=0.0)
    pe_f = -50.0 + cumulative_trapezoid(ve_f, t_f, initial=0.0)
    cols = (pn_f, pe_f, vn_f, ve_f, psi_f)

    def at(t: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, t_f, c) for c in cols])

    n = int(duration_s * RATE_HZ)
    t = T0_S + np.arange(n) / RATE_HZ
    dt = np.diff(t, append=t[-1] + 1.0 / RATE_HZ)
    t_mid = t + 0.5 * dt
    v_mid, dv_mid = _speed(t_mid)
    w_mid = _yaw_rate(t_mid)
    f_b = np.column_stack([dv_mid, v_mid * w_mid])  # x fwd: dv/dt, y right: centripetal v*w
    f_b += np.asarray(accel_bias) + accel_noise * rng.standard_normal((n, 2))
    omega = w_mid + gyro_bias + gyro_noise * rng.standard_normal(n)

    t_fix = np.arange(np.ceil(t[0] + 1.0), t[-1], fix_every_s)
    idx = np.searchsorted(t, t_fix, side="left").astype(np.int64)
    shift = t[idx] - t_fix
    truth_fix = at(t_fix)
    sd = np.array([sd_pos, sd_pos, sd_vel, sd_vel, sd_psi])
    z = truth_fix + sd * rng.standard_normal(truth_fix.shape)
    if drop_heading_every:
        z[::drop_heading_every, 4] = np.nan
    R = np.tile(sd**2, (len(idx), 1))
    start = int(np.searchsorted(t, 4.0))  # still at rest
    return Drive(t, at(t), f_b, omega, dt, start, idx, shift, z, R, truth_fix)


def run(drive: Drive, qc: np.ndarray, *, fn=run_lkf, P0: np.ndarray | None = None,
        **kw) -> LkfResult:
    P0 = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-3]) if P0 is None else P0
    return fn(drive.truth[drive.start], drive.start, drive.f_b_m_s2, drive.omega_z_rad_s,
              drive.dt_s, P0, qc, drive.meas_idx, drive.meas_shift_s, drive.meas_z,
              drive.meas_R_diag, **kw)


#: Qc matched to the default drive: white IMU noise per sample -> random walk densities
QC_DRIVE = np.array([1e-6, 1e-6, 0.05**2 / RATE_HZ + 1e-4, 0.05**2 / RATE_HZ + 1e-4,
                     0.002**2 / RATE_HZ + 1e-6])


def _assert_same(a: LkfResult, b: LkfResult, tol: float = 1e-9) -> None:
    names = ["nav", "ref", "P_diag", "innov", "S_diag"]
    if a.P_prior is not None:
        names += ["nav_prior", "P_prior", "P_post", "Phi"]
    for name in names:
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
        np.testing.assert_allclose(x, y, rtol=0.0, atol=tol, equal_nan=True, err_msg=name)
    np.testing.assert_allclose(a.nis, b.nis, rtol=tol, atol=tol, equal_nan=True)
    np.testing.assert_array_equal(a.meas_applied, b.meas_applied)


def _assert_rel(a: LkfResult, b: LkfResult, rtol: float = 1e-10) -> None:
    """Relative agreement: each column within ``rtol`` of its largest magnitude."""
    names = ["nav", "ref", "P_diag", "innov", "S_diag", "nis"]
    if a.P_prior is not None and b.P_prior is not None:
        names += ["nav_prior", "P_prior", "P_post", "Phi"]
    for name in names:
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
        scale = np.max(np.abs(np.nan_to_num(y)), axis=0, keepdims=True)
        err = np.max(np.nan_to_num(np.abs(x - y)) / np.where(scale > 0, scale, 1.0))
        assert err <= rtol, f"{name}: relative difference {err:.2e}"


# ---------------------------------------------------------------------------------------------
# van Loan Q
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dt_s", [0.04, 0.2, 1.0])
def test_closed_form_q_equals_general_van_loan(dt_s: float) -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        f_n, f_e = rng.normal(0.0, 3.0, 2)
        qc = rng.uniform(0.01, 4.0, 5)
        Q = discrete_q(f_n, f_e, qc, dt_s)
        F = error_dynamics(f_n, f_e)
        Q_expm = van_loan_q(F, np.diag(qc), dt_s)
        _, Q_fp = van_loan_discretization(F, np.diag(np.sqrt(qc)), dt_s)
        scale = np.abs(Q_expm).max()
        np.testing.assert_allclose(Q, Q_expm, rtol=0.0, atol=1e-12 * scale)
        np.testing.assert_allclose(Q, Q_fp, rtol=0.0, atol=1e-12 * scale)
        np.testing.assert_array_equal(Q, Q.T)
        assert np.linalg.eigvalsh(Q).min() > 0.0


def test_f_uses_full_specific_force_derivative() -> None:
    # d(C_b^n(psi) f^b)/dpsi by finite differences equals F[2:4, 4] (eq. 16)
    psi, f_b = 0.7, np.array([0.4, 2.1])

    def rot(p: float) -> np.ndarray:
        return np.array([[np.cos(p), -np.sin(p)], [np.sin(p), np.cos(p)]]) @ f_b

    f_n, f_e = rot(psi)
    h = 1e-6
    d = (rot(psi + h) - rot(psi - h)) / (2 * h)
    np.testing.assert_allclose(error_dynamics(f_n, f_e)[2:4, 4], d, atol=1e-8)


# ---------------------------------------------------------------------------------------------
# numba core == filterpy oracle
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fix_every_s", [1.0, 4.0])
@pytest.mark.parametrize("closed_loop", [True, False])
def test_numba_equals_filterpy_on_synthetic_drive(fix_every_s: float, closed_loop: bool) -> None:
    drive = simulate_drive(seed=5, fix_every_s=fix_every_s)
    kw = {"closed_loop": closed_loop, "store_smoother": True}
    a = run(drive, QC_DRIVE, **kw)
    b = run(drive, QC_DRIVE, fn=run_lkf_filterpy, **kw)
    np.testing.assert_array_equal(a.meas_applied, drive.meas_idx >= drive.start)
    _assert_same(a, b)
    _assert_rel(a, b)


def test_numba_equals_filterpy_with_paper_defaults() -> None:
    drive = simulate_drive(seed=6, fix_every_s=1.0)
    drive.meas_R_diag[:] = PAPER_R_DIAG
    a = run(drive, PAPER_QC_DIAG, P0=PAPER_P0_DIAG)
    b = run(drive, PAPER_QC_DIAG, P0=PAPER_P0_DIAG, fn=run_lkf_filterpy)
    _assert_same(a, b)
    _assert_rel(a, b)
    # position-only (CUPT, eq. 19) at 4 s in open loop
    drive = simulate_drive(seed=7, fix_every_s=4.0)
    drive.meas_z[:, 2:] = np.nan
    drive.meas_R_diag[:] = PAPER_R_DIAG
    a = run(drive, PAPER_QC_DIAG, P0=PAPER_P0_DIAG, closed_loop=False)
    b = run(drive, PAPER_QC_DIAG, P0=PAPER_P0_DIAG, fn=run_lkf_filterpy, closed_loop=False)
    _assert_same(a, b)
    _assert_rel(a, b)
    assert np.isnan(a.innov[:, 2:]).all()
    assert np.isfinite(a.innov[a.meas_applied, :2]).all()


def test_preallocated_outputs_are_overwritten_not_mixed() -> None:
    """``out=``: the arrays of an earlier run are reused and every element rewritten (a run with
    another schedule and loop in between leaves no trace); shapes that do not fit get fresh
    arrays."""
    drive = simulate_drive(seed=8, fix_every_s=1.0)
    fresh = run(drive, QC_DRIVE, store_smoother=True)
    other = simulate_drive(seed=9, fix_every_s=1.0)
    other.meas_z[::2] = np.nan  # unapplied rows: NaN innovations, applied False
    buf = run(other, QC_DRIVE * 10, closed_loop=False, store_smoother=True)
    again = run(drive, QC_DRIVE, store_smoother=True, out=buf)
    assert again is buf
    for name in ("nav", "ref", "P_diag", "innov", "S_diag", "nis", "meas_applied", "nav_prior",
                 "P_prior", "P_post", "Phi"):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name), err_msg=name)
    assert again.closed_loop and again.start == fresh.start
    short = simulate_drive(seed=8, duration_s=30.0)
    r = run(short, QC_DRIVE, out=again)
    assert r is not again and r.nav.shape[0] == short.t_s.size
    np.testing.assert_array_equal(r.nav, run(short, QC_DRIVE).nav)


# ---------------------------------------------------------------------------------------------
# behaviour
# ---------------------------------------------------------------------------------------------


def _pos_err(res: LkfResult, drive: Drive) -> np.ndarray:
    s = slice(drive.start, None)
    return np.hypot(*(res.nav[s, :2] - drive.truth[s, :2]).T)


def test_exact_imu_and_exact_fixes_keep_the_error_tiny() -> None:
    drive = simulate_drive(seed=1, accel_noise=0.0, gyro_noise=0.0, accel_bias=(0.0, 0.0),
                           gyro_bias=0.0)
    drive.meas_z[:] = drive.truth_fix
    drive.meas_R_diag[:] = np.array([1e-3, 1e-3, 1e-3, 1e-3, 1e-4]) ** 2
    qc = np.array([1e-8, 1e-8, 1e-6, 1e-6, 1e-8])
    res = run(drive, qc, P0=np.full(5, 1e-6))
    s = slice(drive.start, None)
    assert _pos_err(res, drive).max() < 2e-3
    assert np.abs(res.nav[s, 2:4] - drive.truth[s, 2:4]).max() < 2e-3
    assert np.abs(res.nav[s, 4] - drive.truth[s, 4]).max() < 2e-4
    # the shift matters: the same fixes applied as if taken at the sample are far worse
    drive.meas_shift_s[:] = 0.0
    res0 = run(drive, qc, P0=np.full(5, 1e-6))
    assert _pos_err(res0, drive).max() > 20 * _pos_err(res, drive).max()


def test_nis_mean_near_measurement_dimension_when_consistent() -> None:
    drive = simulate_drive(seed=11, accel_bias=(0.0, 0.0), gyro_bias=0.0, drop_heading_every=0,
                           duration_s=240.0)
    # white IMU noise held over dt -> velocity / heading random walk of density sigma^2 dt
    qc = np.array([1e-8, 1e-8, 0.05**2 / RATE_HZ, 0.05**2 / RATE_HZ, 0.002**2 / RATE_HZ])
    res = run(drive, qc)
    nis = res.nis[res.meas_applied]
    assert nis.size > 200
    assert 4.3 < nis.mean() < 5.7, nis.mean()
    # and an inconsistent (too small) R is flagged by the NIS
    drive.meas_R_diag /= 25.0
    assert np.nanmean(run(drive, qc).nis) > 15.0


def test_open_and_closed_loop_both_track() -> None:
    drive = simulate_drive(seed=2)
    ins = integrate(drive.truth[drive.start], drive.f_b_m_s2, drive.omega_z_rad_s, drive.dt_s,
                    start=drive.start)
    s = slice(drive.start, None)
    ins_err = np.hypot(*(ins[s, :2] - drive.truth[s, :2]).T)
    closed = run(drive, QC_DRIVE, closed_loop=True)
    opened = run(drive, QC_DRIVE, closed_loop=False)
    # open loop: the reference is the pure INS, the error state carries the correction
    np.testing.assert_allclose(opened.ref, ins, atol=1e-9)
    assert ins_err.max() > 20.0
    for res in (closed, opened):
        err = _pos_err(res, drive)
        # unmodelled IMU biases: a few cm, against 210 m for the INS alone
        assert np.sqrt(np.mean(err**2)) < 0.08
        assert err.max() < 0.25
        psi_err = np.abs(res.nav[s, 4] - drive.truth[s, 4])
        assert psi_err[len(psi_err) // 4 :].max() < 0.05
    # the closed-loop reference is corrected and stays close to the fused solution
    assert np.abs(closed.ref - closed.nav).max() < 1e-12
    # P shrinks from the updates and stays positive
    assert np.all(closed.P_diag[s] > 0.0)


def test_rows_before_start_and_unapplied_measurements() -> None:
    drive = simulate_drive(seed=3, duration_s=20.0)
    drive.meas_z[1] = np.nan  # observes nothing
    res = run(drive, QC_DRIVE, store_smoother=True)
    np.testing.assert_array_equal(res.nav[: drive.start],
                                  np.tile(drive.truth[drive.start], (drive.start, 1)))
    np.testing.assert_array_equal(res.P_diag[: drive.start], np.tile(res.P_diag[0], (drive.start,
                                                                                     1)))
    assert not res.meas_applied[1] and np.isnan(res.nis[1]) and np.isnan(res.innov[1]).all()
    later = drive.meas_idx >= drive.start
    later[1] = False
    np.testing.assert_array_equal(res.meas_applied, later)
    # a measurement before start is ignored
    late = simulate_drive(seed=3, duration_s=20.0)
    r2 = run_lkf(late.truth[60], 60, late.f_b_m_s2, late.omega_z_rad_s, late.dt_s,
                 np.full(5, 1e-4), QC_DRIVE, late.meas_idx, late.meas_shift_s, late.meas_z,
                 late.meas_R_diag)
    assert not r2.meas_applied[late.meas_idx < 60].any()
    assert r2.meas_applied[late.meas_idx >= 60].all()


def test_heading_innovation_is_wrapped() -> None:
    n = 3
    nav0 = np.array([0.0, 0.0, 0.0, 0.0, np.pi - 0.001])
    z = np.full((1, 5), np.nan)
    z[0, 4] = -np.pi + 0.001  # = pi + 0.001: 0.002 rad ahead, not 2 pi behind
    args = (nav0, 0, np.zeros((n, 2)), np.zeros(n), np.full(n, 0.04), np.full(5, 1e-4),
            np.full(5, 1e-6), np.array([1]), np.array([0.0]), z, np.full((1, 5), 1e-4))
    for fn in (run_lkf, run_lkf_filterpy):
        res = fn(*args)
        assert res.innov[0, 4] == pytest.approx(0.002, abs=1e-9)
        assert 0.0 < res.nav[1, 4] - nav0[4] < 0.002


def test_bad_inputs_name_the_problem() -> None:
    drive = simulate_drive(seed=3, duration_s=10.0)
    with pytest.raises(ValueError, match="sorted"):
        idx = drive.meas_idx.copy()[::-1]
        run_lkf(drive.truth[0], 0, drive.f_b_m_s2, drive.omega_z_rad_s, drive.dt_s,
                np.ones(5), QC_DRIVE, idx, drive.meas_shift_s, drive.meas_z, drive.meas_R_diag)
    R = drive.meas_R_diag.copy()
    R[2, 1] = 0.0
    with pytest.raises(ValueError, match="measurement 2, component ds_e_m"):
        run_lkf(drive.truth[0], 0, drive.f_b_m_s2, drive.omega_z_rad_s, drive.dt_s,
                np.ones(5), QC_DRIVE, drive.meas_idx, drive.meas_shift_s, drive.meas_z, R)
    f_b = drive.f_b_m_s2.copy()
    f_b[17, 0] = np.nan
    with pytest.raises(ValueError, match="f_b_m_s2 is not finite at sample 17"):
        run_lkf(drive.truth[0], 0, f_b, drive.omega_z_rad_s, drive.dt_s, np.ones(5), QC_DRIVE,
                drive.meas_idx, drive.meas_shift_s, drive.meas_z, drive.meas_R_diag)


# ---------------------------------------------------------------------------------------------
# the shared simulated sample (skipped when FIELD_DATA_DIR holds none)
# ---------------------------------------------------------------------------------------------



def sample_drive(fix_every_s: float = 1.0, seed: int = 0, accel_noise: float = 0.05,
                 gyro_noise: float = 0.002, accel_bias: tuple[float, float] = (0.03, -0.02),
                 gyro_bias: float = 0.002, sd_pos: float = 0.02, sd_vel: float = 0.03,
                 sd_psi: float = 0.01) -> Drive:
    """The shared sample's truth (every DAQ sample, GPS time) as a Drive.

    IMU: the body specific force and yaw rate that reproduce the truth's velocity and heading
    steps, plus bias and white noise; fixes at whole GPS seconds, interpolated from the truth,
    plus noise. The filter starts 170 s into the 3-minute rest.
    """
    path = field_data_path("samples", "theresienwiese-1998", "truth.csv")
    a = np.genfromtxt(path, delimiter=",", names=True)
    t = a["gps_week"] * 604800.0 + a["gps_sow"]
    truth = np.column_stack([a["north_m"], a["east_m"], a["v_north_m_s"], a["v_east_m_s"],
                             np.unwrap(np.deg2rad(a["heading_deg"]))])
    n = len(t)
    dt = np.diff(t, append=t[-1] + 0.04)
    omega = np.zeros(n)
    omega[:-1] = np.diff(truth[:, 4]) / dt[:-1]
    a_n = np.zeros((n, 2))
    a_n[:-1] = np.diff(truth[:, 2:4], axis=0) / dt[:-1, None]
    psi_mid = truth[:, 4] + 0.5 * omega * dt
    c, s = np.cos(psi_mid), np.sin(psi_mid)
    f_b = np.column_stack([c * a_n[:, 0] + s * a_n[:, 1], -s * a_n[:, 0] + c * a_n[:, 1]])
    rng = np.random.default_rng(seed)
    f_b += np.asarray(accel_bias) + accel_noise * rng.standard_normal((n, 2))
    omega = omega + gyro_bias + gyro_noise * rng.standard_normal(n)
    t_fix = np.arange(np.ceil(t[0]) + 1.0, t[-1], fix_every_s)
    idx = np.searchsorted(t, t_fix, side="left").astype(np.int64)
    truth_fix = np.column_stack([np.interp(t_fix, t, col) for col in truth.T])
    sd = np.array([sd_pos, sd_pos, sd_vel, sd_vel, sd_psi])
    z = truth_fix + sd * rng.standard_normal(truth_fix.shape)
    start = int(np.searchsorted(t, t[0] + 170.0))
    return Drive(t, truth, f_b, omega, dt, start, idx, t[idx] - t_fix, z,
                 np.tile(sd**2, (len(idx), 1)), truth_fix)


@pytest.mark.parametrize(("fix_every_s", "rms_max_m", "psi_rms_max"),
                         [(1.0, 0.08, 0.03), (4.0, 0.4, 0.06)])
def test_lkf_on_the_shared_sample(fix_every_s: float, rms_max_m: float,
                                  psi_rms_max: float) -> None:
    drive = sample_drive(fix_every_s=fix_every_s, seed=21)
    s = slice(drive.start, None)
    ins = integrate(drive.truth[drive.start], drive.f_b_m_s2, drive.omega_z_rad_s, drive.dt_s,
                    start=drive.start)
    assert np.hypot(*(ins[s, :2] - drive.truth[s, :2]).T).max() > 100.0
    res = run(drive, QC_DRIVE)
    err = _pos_err(res, drive)
    assert np.sqrt(np.mean(err**2)) < rms_max_m
    psi_err = np.abs(wrap_pi(res.nav[s, 4] - drive.truth[s, 4]))
    assert np.sqrt(np.mean(psi_err**2)) < psi_rms_max


def test_align_fixes_puts_each_fix_at_the_next_sample() -> None:
    t = 1000.013 + np.arange(100) * 0.04
    t_fix = np.array([999.0, 1000.013, 1001.0, 1002.0, 1003.97, 1005.0])
    idx, shift, inside = align_fixes(t, t_fix)
    np.testing.assert_array_equal(inside, [False, True, True, True, True, False])
    np.testing.assert_array_equal(idx[inside], [0, 25, 50, 99])
    np.testing.assert_allclose(shift[inside], [0.0, 0.013, 0.013, 0.003], atol=1e-9)
    assert np.all(t[idx[inside]] - shift[inside] == pytest.approx(t_fix[inside]))
