"""Augmented error-state filter (fusion.nav.models): model pieces in closed form, the RTS smoother
against filterpy, bias signs and lever arm on synthetic motion, and the issue's bars on the
shared sample and on simulated recordings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from fusion.errors import ConfigError
from fusion.evaluation.reference import reference as _reference
from fusion.evaluation.scores import filter_inputs, run_paper_lkf, score
from fusion.nav.kalman import van_loan_q
from fusion.nav.models import AugmentedSettings, run_augmented
from fusion.nav.models.augmented import _noise_model, discretise, error_dynamics
from fusion.nav.models.constraints import detect_standstill
from fusion.nav.models.rts import rts_smooth_total
from fusion.nav.strapdown import integrate
from fusion.pipeline import load_recording, load_truth, parse_config, preprocess
from fusion.simulate import SimParams, simulate_run

# ------------------------------------------------------------------------------ settings


def test_settings_round_trip_and_refusals():
    st = AugmentedSettings.from_dict({"bias_model": "random_walk", "lever_arm_b_m": [0.5, -0.2],
                                      "nhc": False, "acc_noise_m_s2_sqrt_hz": 0.004})
    assert st.bias_model == "random_walk" and st.lever_arm_b_m == (0.5, -0.2)
    assert AugmentedSettings.from_dict(st.to_dict()) == st
    assert AugmentedSettings.from_dict(None) == AugmentedSettings()
    for doc, key in (({"nhc_sigma": 0.1}, "nhc_sigma"), ({"bias_model": "white"}, "bias_model"),
                     ({"zupt": 1}, "zupt"), ({"acc_bias_tau_s": -3}, "acc_bias_tau_s"),
                     ({"lever_arm_b_m": [1.0]}, "lever_arm_b_m"),
                     ({"gyro_noise_rad_s_sqrt_hz": float("nan")}, "gyro_noise_rad_s_sqrt_hz")):
        with pytest.raises(ConfigError) as info:
            AugmentedSettings.from_dict(doc)
        assert info.value.key == key


# ------------------------------------------------------------------------------ model pieces


@pytest.mark.parametrize("scale", [False, True])
def test_discretisation_matches_van_loan(scale):
    st = AugmentedSettings(scale_factors=scale, acc_bias_tau_s=2.0, gyro_bias_tau_s=3.0)
    _, qc, beta = _noise_model(st)
    F = error_dynamics(0.7, 1.3, -2.1, 0.4, beta, st.n_states)
    for h in (0.04, 0.2):
        Phi, Q = discretise(F, qc, h)
        np.testing.assert_allclose(Phi, expm(F * h), rtol=0, atol=2e-4 * h**4 / 0.04**4 + 1e-9)
        Q_ref = van_loan_q(F, np.diag(qc), h)
        np.testing.assert_allclose(Q, Q_ref, rtol=0, atol=1e-3 * np.max(np.abs(Q_ref)) * h / 0.04)


def test_error_dynamics_signs():
    """Finite-difference check of F against the strapdown with corrected inputs."""
    from fusion.nav.strapdown import mechanise_step

    st = AugmentedSettings(scale_factors=True)
    _, _, beta = _noise_model(st)
    psi, fx, fy, w, h = 0.9, 1.2, -0.8, 0.3, 1e-4
    F = error_dynamics(psi, fx, fy, w, beta, 10)

    def step(err):
        # true state = estimate + err; true inputs = corrected inputs + input error
        nav = np.array([0.0, 0.0, 3.0, -1.0, psi]) + err[:5]
        db, ds_g, ds_a = err[5:8], err[8], err[9]
        mechanise_step(nav, fx + db[0] + ds_a * fx, fy + db[1], w + db[2] + ds_g * w, h)
        return nav

    base = step(np.zeros(10))
    for i in range(10):
        e = np.zeros(10)
        e[i] = 1e-6
        d = (step(e) - base - e[:5]) / h / 1e-6  # d(err)/dt of the nav part
        # sensor errors: error = true - estimate with f_meas = f_true + b, so the velocity
        # error picks up -C db; here the test injects the *input* error (+db) directly
        expect = F[:5, i] if i < 5 else -F[:5, i]
        np.testing.assert_allclose(d, expect, atol=2e-3)


def test_rts_matches_filterpy_on_a_linear_case():
    from filterpy.kalman import KalmanFilter, rts_smoother

    rng = np.random.default_rng(3)
    nx, n, start = 4, 60, 7
    Fm = np.eye(nx) + 0.1 * rng.normal(size=(nx, nx))
    Qm = np.diag(rng.uniform(0.01, 0.1, nx))
    Hm = rng.normal(size=(2, nx))
    kf = KalmanFilter(dim_x=nx, dim_z=2)
    kf.x = rng.normal(size=(nx, 1))
    kf.P = np.eye(nx)
    kf.F, kf.Q, kf.H, kf.R = Fm, Qm, Hm, 0.2 * np.eye(2)
    x_prior = np.empty((n, nx))
    x_post = np.empty((n, nx))
    P_prior = np.empty((n, nx, nx))
    P_post = np.empty((n, nx, nx))
    Phi = np.empty((n, nx, nx))
    for k in range(n):
        if k > start:
            kf.predict()
        x_prior[k], P_prior[k] = kf.x[:, 0], kf.P
        if k >= start and k % 3 != 0:  # gaps: some samples without a measurement
            kf.update(rng.normal(size=(2, 1)))
        x_post[k], P_post[k] = kf.x[:, 0], kf.P
        Phi[k] = Fm if k >= start else np.eye(nx)
    x_s, P_s_diag, _ = rts_smooth_total(x_post, x_prior, P_post, P_prior, Phi, start=start)
    xs_ref, Ps_ref, _, _ = rts_smoother(x_post[start:, :, None], P_post[start:],
                                        [Fm] * (n - start), [Qm] * (n - start))
    np.testing.assert_allclose(x_s[start:], xs_ref[:, :, 0], atol=1e-9)
    np.testing.assert_allclose(P_s_diag[start:], np.diagonal(Ps_ref, axis1=1, axis2=2),
                               atol=1e-9)
    np.testing.assert_allclose(x_s[:start], np.repeat(x_s[start:start + 1], start, 0))


# ------------------------------------------------------------------------------ synthetic motion


def _circle_run(bias, lever=(0.0, 0.0), duration_s=600.0, rate_hz=25.0):
    """Constant-speed circle: true inputs, measured = true + bias; GPS of the antenna."""
    n = int(duration_s * rate_hz)
    dt = np.full(n, 1.0 / rate_hz)
    v, w = 5.0, 0.2
    f_true = np.zeros((n, 2))
    f_true[:, 1] = v * w  # centripetal, body y (right turn for w > 0)
    w_true = np.full(n, w)
    nav0 = np.array([0.0, 0.0, v, 0.0, 0.0])
    truth = integrate(nav0, f_true, w_true, dt)
    k = np.arange(0, n, int(rate_hz))[1:]
    c, s = np.cos(truth[k, 4]), np.sin(truth[k, 4])
    z = np.full((k.size, 5), np.nan)
    z[:, 0] = truth[k, 0] + c * lever[0] - s * lever[1]
    z[:, 1] = truth[k, 1] + s * lever[0] + c * lever[1]
    R = np.full((k.size, 5), 1e-4)
    f_meas = f_true + np.asarray(bias[:2])
    w_meas = w_true + bias[2]
    args = (nav0, 0, f_meas, w_meas, dt, np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-6]), k,
            np.zeros(k.size), z, R)
    return args, truth


@pytest.mark.parametrize(("formulation", "duration_s"), [("ekf", 600.0), ("lkf", 100.0)])
def test_known_biases_are_recovered_with_their_sign(formulation, duration_s):
    bias = (0.02, -0.015, 4e-4)
    args, truth = _circle_run(bias, duration_s=duration_s)
    st = AugmentedSettings(formulation=formulation, bias_model="random_walk",
                           acc_bias_sigma_m_s2=0.05, acc_bias_tau_s=1e5,
                           gyro_bias_sigma_rad_s=1e-3, gyro_bias_tau_s=1e5, zupt=False,
                           )
    res = run_augmented(*args, st, smoother=True)
    np.testing.assert_allclose(res.bias[-1], bias, rtol=0.1)
    np.testing.assert_allclose(res.bias_smoothed[1000], bias, rtol=0.1)
    np.testing.assert_allclose(res.bias_smoothed[1000], res.bias_smoothed[-1], rtol=0.02)
    err = np.hypot(*(res.nav_smoothed[:, :2] - truth[:, :2]).T)
    assert np.sqrt(np.mean(err**2)) < 0.01
    # the constant circle is a constraint-satisfying motion: NHC was applied throughout
    assert res.n_nhc > 0.9 * truth.shape[0] / 5
    assert res.separation is not None and np.all(np.isfinite(res.separation))


def test_lkf_breaks_down_where_the_free_ins_drifts_far():
    """600 s of a 4e-4 rad/s gyro bias turn the free INS by 14 deg: the open-loop (LKF)
    linearisation fails, the closed-loop (EKF) one does not."""
    bias = (0.02, -0.015, 4e-4)
    args, _ = _circle_run(bias)
    common = dict(bias_model="random_walk", acc_bias_sigma_m_s2=0.05, acc_bias_tau_s=1e5,
                  gyro_bias_sigma_rad_s=1e-3, gyro_bias_tau_s=1e5, zupt=False,
                  )
    ekf = run_augmented(*args, AugmentedSettings(formulation="ekf", **common))
    lkf = run_augmented(*args, AugmentedSettings(formulation="lkf", **common))
    assert abs(ekf.bias[-1, 1] - bias[1]) < 0.002
    assert abs(lkf.bias[-1, 1] - bias[1]) > 0.01
    assert np.allclose(ekf.nav, ekf.ref) and not np.allclose(lkf.nav, lkf.ref)


def test_lever_arm_is_modelled():
    lever = (1.2, -0.4)
    args, truth = _circle_run((0.0, 0.0, 0.0), lever=lever)
    common = dict(zupt=False)
    with_l = run_augmented(*args, AugmentedSettings(lever_arm_b_m=lever, **common))
    without = run_augmented(*args, AugmentedSettings(**common))
    e_with = np.hypot(*(with_l.nav[:, :2] - truth[:, :2]).T)
    e_without = np.hypot(*(without.nav[:, :2] - truth[:, :2]).T)
    assert np.sqrt(np.mean(e_with[100:] ** 2)) < 0.01
    assert np.sqrt(np.mean(e_without[100:] ** 2)) > 0.5


# ------------------------------------------------------------------------------ shared sample


@pytest.fixture(scope="module")
def sample(sample_run_dir):
    return preprocess(load_recording(sample_run_dir)), load_truth(sample_run_dir / "truth.csv")


def _run(pre, truth, cfg_doc, outages=None, settings=None):
    cfg = parse_config(cfg_doc)
    inp = filter_inputs(pre, cfg, outages)
    res = run_augmented(*inp.augmented_args(), settings or AugmentedSettings(), smoother=True)
    fwd = score(pre, truth, res.nav, res.P_diag, inp.start_idx, outages)
    smo = score(pre, truth, res.nav_smoothed, res.P_smoothed_diag, inp.start_idx, outages)
    lkf = score(pre, truth, run_paper_lkf(inp, cfg), None, inp.start_idx, outages)
    return res, fwd, smo, lkf


@pytest.mark.parametrize("settings", [{}, {"scale_factors": True},
                                      {"bias_model": "random_walk"}, {"formulation": "lkf"}],
                         ids=["default", "scale-factors", "random-walk", "lkf"])
def test_sample_carrier_phase_4s_bars(sample, settings):
    pre, truth = sample
    res, fwd, smo, lkf = _run(pre, truth, {"update": {"every_s": 4}},
                              settings=AugmentedSettings.from_dict(settings))
    assert smo["horizontal_rms_m"] <= 0.03, smo
    assert smo["heading_rms_deg"] <= 0.1, smo
    assert fwd["horizontal_rms_m"] < lkf["horizontal_rms_m"], (fwd, lkf)
    # covariance honest: about 95 % of the errors inside 2 sigma (forward and smoothed)
    assert 0.9 <= smo["within_2sigma_position"] <= 0.995, smo
    assert 0.85 <= fwd["within_2sigma_position"] <= 0.995, fwd
    assert res.n_zupt > 100 and res.n_nhc > 1000 and res.n_yaw_rate == res.n_zupt
    assert np.nanmean(res.nis) < 2 * 2.0  # 2 dof


def test_sample_pseudorange_1s_bar(sample):
    pre, truth = sample
    _, _, smo, lkf = _run(pre, truth, {"update": {"every_s": 1}, "gps_solution": "pseudorange"})
    assert smo["horizontal_rms_m"] <= 0.6, smo
    assert smo["horizontal_rms_m"] < lkf["horizontal_rms_m"]


@pytest.mark.parametrize(("offset_s", "duration_s"), [(100.0, 30.0), (200.0, 45.0)])
def test_sample_outage_bar(sample, offset_s, duration_s):
    pre, truth = sample
    a = float(pre.t_gps_s[pre.imu.rest.end_idx]) + offset_s
    outages = [(a, a + duration_s)]
    _, fwd, smo, lkf = _run(pre, truth, {"update": {"every_s": 4}}, outages)
    assert smo["outages"][0]["max_error_m"] <= 0.5, smo
    assert fwd["outages"][0]["max_error_m"] < lkf["outages"][0]["max_error_m"]


def test_sample_standstill_detection(sample):
    pre, truth = sample
    _, ref, _ = _reference(pre, truth)
    f_b = pre.imu.f_b_m_s2[:, :2]
    dt = np.gradient(pre.t_gps_s)
    still = detect_standstill(f_b, pre.imu.omega_z_nav_rad_s, dt)
    speed = np.hypot(ref[:, 2], ref[:, 3])
    ok = np.isfinite(speed)
    # nearly every sample called standing is standing; most standing samples are found
    assert np.mean(speed[still & ok] < 0.05) > 0.99
    assert np.mean(still[(speed < 1e-3) & ok]) > 0.8


# ------------------------------------------------------------------------------ simulator


@pytest.mark.parametrize(("seed", "outage"), [(11, None), (23, (250.0, 290.0))])
def test_simulated_recordings(tmp_path, seed, outage):
    outages = (outage,) if outage else ()
    params = dataclasses.replace(SimParams(), duration_s=480.0, rest0_s=150.0, rest1_s=20.0,
                                 seed=seed, outages=outages)
    simulate_run(tmp_path / "run", params)
    pre = preprocess(load_recording(tmp_path / "run"))
    truth = load_truth(tmp_path / "run" / "truth.csv")
    t0 = float(pre.t_gps_s[0])
    outs = [(t0 + a, t0 + b) for a, b in outages]
    _, fwd, smo, lkf = _run(pre, truth, {"update": {"every_s": 4}}, outs)
    assert smo["horizontal_rms_m"] <= 0.03, smo
    assert smo["heading_rms_deg"] <= 0.1, smo
    assert fwd["horizontal_rms_m"] < lkf["horizontal_rms_m"]
    assert smo["within_2sigma_position"] >= 0.9
    for o in smo["outages"]:
        assert o["max_error_m"] <= 0.5
