"""fusion.evaluation.withheld: errors at the reference epochs the filter did not use."""

from __future__ import annotations

import numpy as np

from fusion.evaluation.withheld import withheld_errors
from fusion.gnss.track import GpsTrack


def _track(t: np.ndarray, q: np.ndarray, speed_m_s: float = 5.0) -> GpsTrack:
    n = t.size
    p = np.column_stack([speed_m_s * t, np.zeros(n), np.zeros(n)])
    v = np.column_stack([np.full(n, speed_m_s), np.zeros(n), np.zeros(n)])
    nan = np.full(n, np.nan)
    return GpsTrack(t_gps_s=t, p_ned_m=p, psi_rad=np.zeros(n), ant1_ned_m=p, ant2_ned_m=None,
                    baseline_length_m=None, baseline_error_m=None, q=q, sd_n_m=nan,
                    sd_e_m=nan, sd_psi_rad=nan, fixed=q == 1, v_ned_m_s=v)


def test_only_unused_fixed_epochs_after_the_start_count() -> None:
    t = np.arange(0.0, 100.0, 0.25)
    q = np.ones(t.size, np.int64)
    q[200:220] = 2  # float epochs: not scored
    tr = _track(t, q)
    t_imu = np.arange(0.0, 100.0, 0.01)
    north = 5.0 * t_imu + 0.3  # 0.3 m ahead along track
    east = np.full(t_imu.size, 0.4)  # 0.4 m to the side: 0.5 m off everywhere
    used = t[::16]  # every 4 s
    r = withheld_errors(tr, used, t_imu, north, east, 10.0)
    expected = int(np.sum((t > 10.0) & (q == 1) & ~np.isin(t, used)))
    assert r["n_epochs"] == expected
    assert abs(r["rms_m"] - 0.5) < 1e-9 and abs(r["max_m"] - 0.5) < 1e-9
    assert 1.5 < r["mean_time_since_update_s"] < 2.5  # epochs spread over the 4 s gaps


def test_standing_or_nothing_withheld_gives_no_figures() -> None:
    t = np.arange(0.0, 20.0, 1.0)
    tr = _track(t, np.ones(t.size, np.int64), speed_m_s=0.0)
    t_imu = np.arange(0.0, 20.0, 0.1)
    r = withheld_errors(tr, np.zeros(0), t_imu, np.zeros(t_imu.size), np.zeros(t_imu.size), 0.0)
    assert r["n_epochs"] == 0 and r["rms_m"] is None


def test_no_reference_epoch_used_withholds_every_epoch() -> None:
    """Pseudorange aiding scored against the carrier phase: no reference epoch was used, so
    every moving fixed epoch is withheld; the time since the last update comes from the
    aiding's own updates."""
    t = np.arange(0.0, 60.0, 1.0)
    tr = _track(t, np.ones(t.size, np.int64))
    t_imu = np.arange(0.0, 60.0, 0.04)
    north = 5.0 * t_imu
    east = np.full(t_imu.size, 0.2)
    r = withheld_errors(tr, np.zeros(0), t_imu, north, east, 5.0)
    assert r["n_epochs"] == int(np.sum(t > 5.0)) and r["n_reference_epochs_used"] == 0
    assert abs(r["rms_m"] - 0.2) < 1e-9
    assert r["mean_time_since_update_s"] is None  # no update times given
    r = withheld_errors(tr, np.zeros(0), t_imu, north, east, 5.0,
                        update_t_gps_s=t[::4] + 0.5)
    assert r["n_updates"] == 15 and r["n_epochs"] == int(np.sum(t > 5.0))
    assert 1.0 < r["mean_time_since_update_s"] < 3.0
