"""The GPS updates of a configuration: schedule, outages, exact fix times, z and R.

One builder for ``fusion.pipeline.solve``, the sweep evaluator (``fusion.tuning.evaluate``) and the
augmented model's evaluation helpers (``fusion.evaluation.scores``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from fusion.config import FilterConfig
from fusion.gnss.track import (
    GpsTrack,
    velocity_backward_difference,
    velocity_central_difference,
    velocity_spline,
)
from fusion.nav.schedule import select_update_epochs
from fusion.timing.timebase import t_gps_s_to_week_sow, week_sow_to_t_gps_s

FloatArray = npt.NDArray[np.float64]

__all__ = ["Measurements", "build_measurements", "gps_velocity", "outage_windows"]


def gps_velocity(tr: GpsTrack, method: str) -> FloatArray:
    """(n, 2) GPS velocity: eq. (6) backward differences, a spline derivative, or the track's
    own velocity (the solution's columns or central differences)."""
    p = tr.p_ned_m[:, :2]
    if method == "backward":
        return velocity_backward_difference(tr.t_gps_s, p)
    if method == "spline":
        return velocity_spline(tr.t_gps_s, p)
    if tr.v_ned_m_s is not None:
        return tr.v_ned_m_s[:, :2]
    return velocity_central_difference(tr.t_gps_s, p)


def outage_windows(t0_gps_s: float, cfg: FilterConfig) -> list[tuple[float, float]]:
    """The configured outages (seconds of week) as t_gps_s windows of the recording's week."""
    week0, _ = t_gps_s_to_week_sow(t0_gps_s)
    out = []
    for a, b in cfg.outages_gps_sow:
        ta = float(week_sow_to_t_gps_s(week0, a))
        tb = float(week_sow_to_t_gps_s(week0, b))
        if tb < t0_gps_s:  # the run crossed into the next week
            ta, tb = ta + 604800.0, tb + 604800.0
        out.append((ta, tb))
    return out


@dataclass(frozen=True)
class Measurements:
    """The GPS updates of one schedule/observation set (rows without any observation dropped)."""

    k_ep: npt.NDArray[np.int64]  # epoch index in the track
    idx: npt.NDArray[np.int64]  # IMU sample of each update (the first at or after the fix)
    shift: FloatArray  # t[idx] - t_fix (s)
    z: FloatArray  # (m, 5) [north, east, v_north, v_east, psi], NaN where unobserved
    sd_pos: FloatArray | None  # reported horizontal sd (max of north/east) when use_reported_sd
    sd_psi: FloatArray | None  # reported heading sd (NaN -> 0) when use_reported_sd
    outages: list[tuple[float, float]]  # the windows masked, as t_gps_s

    def R(self, cfg: FilterConfig) -> FloatArray:
        """R_k diagonal (m, 5): max(configured sigma, reported sd)^2; 1 where unobserved."""
        nz = cfg.noise
        m = self.idx.size
        R = np.full((m, 5), np.nan)
        if "position" in cfg.observations:
            R[:, 0:2] = (np.maximum(nz.r_position_m, np.nan_to_num(self.sd_pos)) ** 2)[..., None] \
                if self.sd_pos is not None else nz.r_position_m**2
        if "velocity" in cfg.observations:
            R[:, 2:4] = nz.r_velocity_m_s**2
        if "heading" in cfg.observations:
            sd_psi = self.sd_psi if self.sd_psi is not None else 0.0
            R[:, 4] = np.maximum(nz.r_heading_rad, sd_psi) ** 2
        return np.where(np.isfinite(self.z), R, 1.0)

    @property
    def dof(self) -> FloatArray:
        return np.sum(np.isfinite(self.z), axis=1).astype(np.float64)


def align_fixes(t_sample_gps_s: NDArray, t_fix_gps_s: NDArray
                ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
    """Map fix times to ``(meas_idx, meas_shift_s, inside)`` for ``run_lkf`` (the GPS-fix trap:
    a fix applied at the next sample as is lags by up to one sample; the filter shifts it by
    ``meas_shift_s``).

    Each fix goes to the first IMU sample at or after it (``meas_shift_s = t_sample - t_fix``,
    in [0, one sample interval)); ``inside`` marks the fixes within the sample span (apply
    ``meas_idx[inside]`` etc.). Both time arrays must be increasing.
    """
    t = np.asarray(t_sample_gps_s, dtype=np.float64)
    t_fix = np.asarray(t_fix_gps_s, dtype=np.float64)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0.0):
        raise ValueError("t_sample_gps_s must be 1-D, non-empty and increasing")
    if t_fix.ndim != 1 or np.any(np.diff(t_fix) < 0.0):
        raise ValueError("t_fix_gps_s must be 1-D and increasing")
    idx = np.searchsorted(t, t_fix, side="left").astype(np.int64)
    inside = (t_fix >= t[0]) & (idx < t.size)
    idx_c = np.minimum(idx, t.size - 1)
    shift = np.where(inside, t[idx_c] - t_fix, np.nan)
    return idx_c, shift, inside


def build_measurements(t_gps_s: FloatArray, tr: GpsTrack, cfg: FilterConfig, start_idx: int,
                       outages: list[tuple[float, float]]) -> Measurements:
    """Epochs after the filter start, outside the outages, thinned by the schedule; each fix is
    assigned to the first IMU sample at or after its exact GPS time (the filter shifts it)."""
    t = t_gps_s
    usable = np.isfinite(tr.p_ned_m[:, 0]) & (tr.t_gps_s > t[start_idx]) & (tr.t_gps_s <= t[-1])
    for a, b in outages:
        usable &= ~((tr.t_gps_s >= a) & (tr.t_gps_s <= b))
    k_ep = np.flatnonzero(select_update_epochs(tr.t_gps_s, usable, cfg.update))
    idx, shift, _ = align_fixes(t, tr.t_gps_s[k_ep])  # all inside: usable is within t
    z = np.full((k_ep.size, 5), np.nan)
    if "position" in cfg.observations:
        z[:, 0:2] = tr.p_ned_m[k_ep, :2]
    if "velocity" in cfg.observations:
        z[:, 2:4] = gps_velocity(tr, cfg.velocity_method)[k_ep]
    if "heading" in cfg.observations:
        z[:, 4] = tr.psi_rad[k_ep]
    keep = np.any(np.isfinite(z), axis=1)
    sd_pos = sd_psi = None
    if cfg.use_reported_sd:
        sd_pos = np.maximum(tr.sd_n_m, tr.sd_e_m)[k_ep][keep]
        sd_psi = np.nan_to_num(tr.sd_psi_rad[k_ep], nan=0.0)[keep]
    return Measurements(k_ep=k_ep[keep], idx=idx[keep], shift=shift[keep], z=z[keep],
                        sd_pos=sd_pos, sd_psi=sd_psi, outages=list(outages))
