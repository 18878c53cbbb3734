"""The batched LKF (fusion.nav.lkf_batch): every configuration's column is run_lkf of that
configuration, bit for bit, whatever else runs in the batch."""

from __future__ import annotations

import numpy as np
import pytest
from test_kalman import QC_DRIVE, simulate_drive

from fusion.nav.kalman import run_lkf
from fusion.nav.lkf_batch import BLOCK, run_lkf_batch


def _settings(C: int, m: int, R0: np.ndarray, seed: int = 0):
    rng = np.random.default_rng(seed)
    P0 = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-3]) * np.exp(rng.uniform(-2, 2, (C, 5)))
    qc = QC_DRIVE * np.exp(rng.uniform(-3, 3, (C, 5)))
    R = R0[None] * np.exp(rng.uniform(-2, 2, (C, 1, 5)))
    return P0, qc, R


@pytest.mark.parametrize("closed_loop", [True, False])
@pytest.mark.parametrize("C", [1, BLOCK + 3])
def test_each_column_is_run_lkf_of_its_configuration(closed_loop: bool, C: int) -> None:
    d = simulate_drive(seed=4, fix_every_s=1.0, duration_s=60.0)
    d.meas_z[5] = np.nan  # a row that observes nothing
    P0, qc, R = _settings(C, d.meas_idx.size, d.meas_R_diag)
    shared = (d.truth[d.start], d.start, d.f_b_m_s2, d.omega_z_rad_s, d.dt_s)
    meas = (d.meas_idx, d.meas_shift_s, d.meas_z)
    b = run_lkf_batch(*shared, P0, qc, *meas, R, closed_loop=closed_loop)
    assert b.n_configs == C and b.nav.shape == (5, C, d.t_s.size)
    for c in range(C):
        a = run_lkf(*shared, P0[c], qc[c], *meas, R[c], closed_loop=closed_loop)
        np.testing.assert_array_equal(b.nav_of(c), a.nav)
        np.testing.assert_array_equal(b.P_ne[:, c].T, a.P_diag[:, :2])
        np.testing.assert_array_equal(b.innov[..., c], a.innov)
        np.testing.assert_array_equal(b.S_diag[..., c], a.S_diag)
        np.testing.assert_array_equal(b.nis[:, c], a.nis)
        np.testing.assert_array_equal(b.meas_applied, a.meas_applied)
    # the outputs reused by a second batch of other settings hold only the second's values
    P1, q1, R1 = _settings(C, d.meas_idx.size, d.meas_R_diag, seed=1)
    again = run_lkf_batch(*shared, P1, q1, *meas, R1, closed_loop=closed_loop, out=b)
    assert again is b
    np.testing.assert_array_equal(again.nav_of(C - 1), run_lkf(
        *shared, P1[-1], q1[-1], *meas, R1[-1], closed_loop=closed_loop).nav)


def test_bad_settings_name_the_configuration() -> None:
    d = simulate_drive(seed=4, duration_s=10.0)
    P0, qc, R = _settings(3, d.meas_idx.size, d.meas_R_diag)
    args = (d.truth[0], 0, d.f_b_m_s2, d.omega_z_rad_s, d.dt_s)
    meas = (d.meas_idx, d.meas_shift_s, d.meas_z)
    R[2, 4, 1] = 0.0
    with pytest.raises(ValueError, match="configuration 2: measurement 4, component ds_e_m"):
        run_lkf_batch(*args, P0, qc, *meas, R)
    P0[1, 3] = -1.0
    with pytest.raises(ValueError, match="configuration 1: P0_diag"):
        run_lkf_batch(*args, P0, qc, *meas, R)


def test_the_p95_selection_is_numpys_percentile_to_the_bit() -> None:
    """The sweep's p95 (a radix selection over the scored errors of every configuration) is
    np.percentile of each column's finite values, ties, NaN and infinities included."""
    from fusion.tuning.batch import _p95_columns

    rng = np.random.default_rng(7)
    for trial in range(60):
        ns, n_cols = int(rng.integers(1, 2000)), int(rng.integers(1, 5))
        e = np.abs(rng.standard_normal((ns, n_cols + 1))) * 10 ** rng.uniform(-3, 3, (ns, 1))
        if trial % 3 == 0:
            e[rng.random(e.shape) < 0.2] = np.nan
        if trial % 4 == 0:
            e = np.round(e, 1)
        if trial % 7 == 0:
            e[:, 0] = np.inf
        out = np.empty(n_cols)
        _p95_columns(np.ascontiguousarray(e.T), n_cols, out)  # one row per configuration
        for c in range(n_cols):
            x = e[:, c][np.isfinite(e[:, c])]
            if x.size:
                assert out[c] == np.percentile(x, 95)
            else:
                assert np.isnan(out[c])
