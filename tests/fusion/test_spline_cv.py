"""The spline velocity's smoothing choice (fusion.gnss.track._cv_lambda).

The Reinsch-form cross-validation must choose the lambda that the reference choice through
scipy's ``make_smoothing_spline`` fits (``cv="bspline"``) chooses: on the simulated sample and
on the real drive the velocities of the two agree to 1e-9 m/s (measured: bit-identical).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import make_smoothing_spline

from fusion.gnss import track as gps
from fusion.io.pos import read_pos


def _velocities(pos: Path) -> tuple[np.ndarray, np.ndarray]:
    s = read_pos(pos)
    base = (float(s.lat_deg[0]), float(s.lon_deg[0]), float(s.h_m[0]))
    p = gps.to_local_ned(s.lat_deg, s.lon_deg, s.h_m, base)
    sd = np.hypot(s.sd_n_m, s.sd_e_m)
    new = gps.velocity_spline(s.t_gps_s, p, sd_m=sd)
    old = gps.velocity_spline(s.t_gps_s, p, sd_m=sd, cv="bspline")
    return new, old


def _assert_same(new: np.ndarray, old: np.ndarray) -> None:
    assert np.array_equal(np.isnan(new), np.isnan(old))
    ok = np.isfinite(new)
    assert ok.sum() > 500
    rms = float(np.sqrt(np.mean((new[ok] - old[ok]) ** 2)))
    assert rms < 1e-9


@pytest.mark.parametrize("name", ["rover1_cp.pos", "rover2_pr.pos"])
def test_sample_cv_matches_the_scipy_reference(sample_dir: Path, name: str) -> None:
    _assert_same(*_velocities(sample_dir / name))


def test_drive_cv_matches_the_scipy_reference(real_dir: Path) -> None:
    _assert_same(*_velocities(real_dir / "gnss_1934_sf.pos"))


def test_reinsch_fit_is_scipys_smoothing_spline() -> None:
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.uniform(0.2, 1.8, 200))
    y = np.sin(x / 9.0) + rng.normal(0.0, 0.05, x.size)
    w = rng.uniform(0.3, 3.0, x.size)
    t = np.sort(rng.uniform(x[0], x[-1], 80))
    for lam in (1e-4, 1e-1, 1e2, 1e3):
        g, gam = gps._reinsch_fit(x, y, w, lam)
        ref = make_smoothing_spline(x, y, w=w, lam=lam)
        np.testing.assert_allclose(g, ref(x), atol=1e-9)
        np.testing.assert_allclose(gps._natural_cubic_eval(x, g, gam, t), ref(t), atol=1e-9)
        np.testing.assert_allclose(gam, ref.derivative(2)(x), atol=1e-7)


def test_cv_picks_a_heavier_smoothing_for_noisier_data() -> None:
    rng = np.random.default_rng(3)
    x = np.arange(240.0)
    clean = 20.0 * np.sin(x / 30.0)
    quiet = clean + rng.normal(0.0, 0.001, x.size)
    noisy = clean + rng.normal(0.0, 0.5, x.size)
    lam_lo, lam_hi = gps._cv_lambda(x, quiet, None), gps._cv_lambda(x, noisy, None)
    assert lam_lo is not None and lam_hi is not None
    assert lam_hi >= 100.0 * lam_lo
    assert lam_lo == gps._cv_lambda_bspline(x, quiet, None)
    assert lam_hi == gps._cv_lambda_bspline(x, noisy, None)
