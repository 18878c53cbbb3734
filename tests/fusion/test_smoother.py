"""RTS smoother: indexing against filterpy on a linear case, and gains on the synthetic drive."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter, rts_smoother

from fusion.nav.kalman import LkfResult
from fusion.nav.smoother import rts_smooth

_spec = importlib.util.spec_from_file_location(
    "_kalman_drive", Path(__file__).with_name("test_kalman.py"))
assert _spec is not None and _spec.loader is not None
_drive = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = _drive  # dataclasses look their module up
_spec.loader.exec_module(_drive)
simulate_drive = _drive.simulate_drive
run = _drive.run
QC_DRIVE = _drive.QC_DRIVE
sample_drive = _drive.sample_drive


def _linear_run(n: int, seed: int) -> tuple[LkfResult, np.ndarray, np.ndarray, np.ndarray,
                                               np.ndarray]:
    """A time-varying linear 5-state KF run with filterpy; returns the result and its arrays."""
    rng = np.random.default_rng(seed)
    kf = KalmanFilter(dim_x=5, dim_z=5)
    kf.x = rng.normal(size=(5, 1))
    kf.P = np.diag(rng.uniform(0.5, 2.0, 5))
    xs_post, Ps_post, xs_prior, Ps_prior = [], [], [], []
    Fs, Qs = np.empty((n, 5, 5)), np.empty((n, 5, 5))
    x_true = rng.normal(size=5)
    for k in range(n):
        xs_prior.append(kf.x[:, 0].copy())
        Ps_prior.append(kf.P.copy())
        obs = np.flatnonzero(rng.random(5) < 0.5) if k % 3 == 0 else np.array([], int)
        if obs.size:
            H = np.eye(5)[obs]
            R = np.diag(rng.uniform(0.1, 1.0, obs.size))
            z = H @ x_true + rng.multivariate_normal(np.zeros(obs.size), R)
            kf.update(z.reshape(-1, 1), R=R, H=H)
        xs_post.append(kf.x[:, 0].copy())
        Ps_post.append(kf.P.copy())
        F = np.eye(5) + 0.05 * rng.normal(size=(5, 5))
        A = rng.normal(size=(5, 5))
        Q = 0.01 * (A @ A.T + np.eye(5))
        Fs[k], Qs[k] = F, Q
        kf.predict(F=F, Q=Q)
        x_true = F @ x_true + rng.multivariate_normal(np.zeros(5), Q)
    Fs[-1] = np.eye(5)
    x_post, P_post = np.array(xs_post), np.array(Ps_post)
    res = LkfResult(
        nav=x_post, ref=x_post.copy(), P_diag=np.diagonal(P_post, axis1=1, axis2=2).copy(),
        innov=np.empty((0, 5)), S_diag=np.empty((0, 5)), nis=np.empty(0),
        meas_applied=np.empty(0, bool), start=0, closed_loop=False,
        nav_prior=np.array(xs_prior), P_prior=np.array(Ps_prior), P_post=P_post, Phi=Fs)
    return res, x_post, P_post, Fs, Qs


def test_matches_filterpy_rts_on_a_linear_case() -> None:
    res, x_post, P_post, Fs, Qs = _linear_run(400, seed=4)
    # filterpy.kalman.rts_smoother: Fs[k], Qs[k] take k to k+1 (our Phi[k] convention)
    x_fp, P_fp, _, _ = rts_smoother(x_post, P_post, Fs, Qs)
    sm = rts_smooth(res)
    np.testing.assert_allclose(sm.nav, x_fp, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(sm.P_diag, np.diagonal(P_fp, axis1=1, axis2=2), rtol=0.0,
                               atol=1e-9)
    # the last sample is the filtered one; earlier ones are changed
    np.testing.assert_array_equal(sm.nav[-1], x_post[-1])
    assert np.abs(sm.nav[:-1] - x_post[:-1]).max() > 1e-3


def test_start_offset_matches_filterpy_on_the_span() -> None:
    res, x_post, P_post, Fs, Qs = _linear_run(200, seed=8)
    start = 37
    res.start = start
    x_fp, P_fp, _, _ = rts_smoother(x_post[start:], P_post[start:], Fs[start:], Qs[start:])
    sm = rts_smooth(res)
    np.testing.assert_allclose(sm.nav[start:], x_fp, rtol=0.0, atol=1e-9)
    np.testing.assert_array_equal(sm.nav[:start], np.tile(sm.nav[start], (start, 1)))
    np.testing.assert_array_equal(sm.P_diag[:start], np.tile(sm.P_diag[start], (start, 1)))


@pytest.mark.parametrize("closed_loop", [True, False])
def test_smoothing_reduces_the_error_on_the_synthetic_drive(closed_loop: bool) -> None:
    drive = simulate_drive(seed=9, fix_every_s=4.0)
    res = run(drive, QC_DRIVE, closed_loop=closed_loop, store_smoother=True)
    sm = rts_smooth(res)
    s = slice(drive.start, None)
    err_f = np.hypot(*(res.nav[s, :2] - drive.truth[s, :2]).T)
    err_s = np.hypot(*(sm.nav[s, :2] - drive.truth[s, :2]).T)
    rms_f, rms_s = np.sqrt(np.mean(err_f**2)), np.sqrt(np.mean(err_s**2))
    assert rms_s < 0.3 * rms_f, (rms_f, rms_s)
    psi_f = np.sqrt(np.mean((res.nav[s, 4] - drive.truth[s, 4]) ** 2))
    psi_s = np.sqrt(np.mean((sm.nav[s, 4] - drive.truth[s, 4]) ** 2))
    assert psi_s < psi_f
    # the smoothed covariance never exceeds the filtered one
    assert np.all(sm.P_diag[s] <= res.P_diag[s] * (1.0 + 1e-9))
    assert np.all(sm.P_diag[s] > 0.0)


def test_closed_and_open_loop_smooth_to_the_same_trajectory() -> None:
    drive = simulate_drive(seed=10, fix_every_s=1.0)
    sm_c = rts_smooth(run(drive, QC_DRIVE, closed_loop=True, store_smoother=True))
    sm_o = rts_smooth(run(drive, QC_DRIVE, closed_loop=False, store_smoother=True))
    s = slice(drive.start, None)
    # only the linearisation point differs
    assert np.abs(sm_c.nav[s, :2] - sm_o.nav[s, :2]).max() < 0.02
    assert np.abs(sm_c.nav[s, 4] - sm_o.nav[s, 4]).max() < 5e-3


def test_needs_stored_arrays() -> None:
    drive = simulate_drive(seed=1, duration_s=10.0)
    with pytest.raises(ValueError, match="store_smoother=True"):
        rts_smooth(run(drive, QC_DRIVE))


@pytest.mark.parametrize("fix_every_s", [1.0, 4.0])
def test_smoothing_on_the_shared_sample(fix_every_s: float) -> None:
    drive = sample_drive(fix_every_s=fix_every_s, seed=21)  # skips when the sample is absent
    res = run(drive, QC_DRIVE, store_smoother=True)
    sm = rts_smooth(res)
    s = slice(drive.start, None)
    for k in (0, 4):
        e_f = res.nav[s, k] - drive.truth[s, k]
        e_s = sm.nav[s, k] - drive.truth[s, k]
        assert np.sqrt(np.mean(e_s**2)) < 0.5 * np.sqrt(np.mean(e_f**2))
    err_s = np.hypot(*(sm.nav[s, :2] - drive.truth[s, :2]).T)
    assert np.sqrt(np.mean(err_s**2)) < 0.05
