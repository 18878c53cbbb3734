"""Evaluation helpers: the pipeline's filter inputs for a recording, and scores against truth.

``filter_inputs`` builds exactly what ``fusion.pipeline.solve`` gives the paper's LKF (alignment,
IMU inputs, the scheduled GPS measurements with their time shift and R, P0), so the augmented
filter and the LKF can be compared on the same recording. ``score`` computes the figures of the
issue: horizontal / heading RMS while driving after the rest phase, the maximum error inside
outage windows, and the fraction of errors within 2 sigma.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fusion.config import FilterConfig
from fusion.io.truth import Truth
from fusion.kalman import run_lkf
from fusion.measurements import build_measurements, outage_windows
from fusion.pipeline import (
    Preprocessed,
    _initial_state,
    _reference,
    initial_covariance,
    lkf_qc,
)

__all__ = ["FilterInputs", "filter_inputs", "lkf_qc", "run_paper_lkf", "score"]


@dataclass(frozen=True)
class FilterInputs:
    nav0: NDArray[np.float64]
    start: int
    f_b_m_s2: NDArray[np.float64]
    omega_z_rad_s: NDArray[np.float64]
    dt_s: NDArray[np.float64]
    P0_nav_diag: NDArray[np.float64]
    meas_idx: NDArray[np.int64]
    meas_shift_s: NDArray[np.float64]
    meas_z: NDArray[np.float64]
    meas_R_diag: NDArray[np.float64]  # noqa: N815 (as in fusion.kalman)
    t_gps_s: NDArray[np.float64]
    outages_t_gps_s: list[tuple[float, float]]

    def args(self) -> tuple:
        """Positional arguments of ``run_augmented`` / ``run_lkf`` (without qc)."""
        return (self.nav0, self.start, self.f_b_m_s2, self.omega_z_rad_s, self.dt_s,
                self.P0_nav_diag, self.meas_idx, self.meas_shift_s, self.meas_z,
                self.meas_R_diag)


def filter_inputs(pre: Preprocessed, cfg: FilterConfig,
                  extra_outages_t_gps_s: list[tuple[float, float]] | None = None
                  ) -> FilterInputs:
    """The inputs ``fusion.pipeline.solve`` prepares (same alignment, schedule, R, P0)."""
    tr = pre.tracks[cfg.gps_solution]
    t = pre.t_gps_s
    n = t.size
    align = _initial_state(pre, tr)
    dt = np.empty(n)
    dt[:-1] = np.diff(t)
    dt[-1] = dt[-2]
    outages = outage_windows(float(t[0]), cfg) + list(extra_outages_t_gps_s or [])
    i0 = align.start_idx
    meas = build_measurements(t, tr, cfg, i0, outages)
    P0 = initial_covariance(cfg, align)
    return FilterInputs(
        nav0=align.nav0, start=i0, f_b_m_s2=np.ascontiguousarray(pre.imu.f_b_m_s2[:, :2]),
        omega_z_rad_s=np.ascontiguousarray(pre.imu.omega_z_nav_rad_s), dt_s=dt,
        P0_nav_diag=P0, meas_idx=meas.idx, meas_shift_s=meas.shift, meas_z=meas.z,
        meas_R_diag=meas.R(cfg), t_gps_s=t, outages_t_gps_s=outages)


def run_paper_lkf(inp: FilterInputs, cfg: FilterConfig) -> NDArray[np.float64]:
    """The paper's LKF on the same inputs: (n, 5) nav."""
    return run_lkf(inp.nav0, inp.start, inp.f_b_m_s2, inp.omega_z_rad_s, inp.dt_s,
                   inp.P0_nav_diag, lkf_qc(cfg), inp.meas_idx, inp.meas_shift_s, inp.meas_z,
                   inp.meas_R_diag, closed_loop=cfg.loop == "closed").nav


def score(pre: Preprocessed, truth: Truth, nav: NDArray, P_diag: NDArray | None,
          start: int, outages_t_gps_s: list[tuple[float, float]] | None = None
          ) -> dict[str, Any]:
    """Figures against truth while driving (reference speed > 1 m/s) from ``start`` on."""
    _, ref, ref_psi = _reference(pre, truth)
    t = pre.t_gps_s
    n = t.size
    mask = (np.hypot(ref[:, 2], ref[:, 3]) > 1.0) & (np.arange(n) >= start)
    e_n = nav[:, 0] - ref[:, 0]
    e_e = nav[:, 1] - ref[:, 1]
    e_h = np.hypot(e_n, e_e)
    e_psi = (nav[:, 4] - ref_psi + np.pi) % (2 * np.pi) - np.pi
    mask &= np.isfinite(e_h) & np.isfinite(e_psi)
    out: dict[str, Any] = {
        "horizontal_rms_m": float(np.sqrt(np.mean(e_h[mask] ** 2))),
        "horizontal_max_m": float(np.max(e_h[mask])),
        "heading_rms_deg": float(np.degrees(np.sqrt(np.mean(e_psi[mask] ** 2)))),
        "n_scored": int(np.count_nonzero(mask)),
    }
    if P_diag is not None:
        sd = np.sqrt(np.maximum(P_diag[:, :5], 0.0))
        within = np.concatenate([np.abs(e_n[mask]) <= 2 * sd[mask, 0],
                                 np.abs(e_e[mask]) <= 2 * sd[mask, 1]])
        out["within_2sigma_position"] = float(np.mean(within))
        out["within_2sigma_heading"] = float(np.mean(np.abs(e_psi[mask]) <= 2 * sd[mask, 4]))
    outs = []
    for a, b in outages_t_gps_s or []:
        w = (t >= a) & (t <= b) & np.isfinite(e_h)
        if np.any(w):
            outs.append({"start_t_gps_s": a, "end_t_gps_s": b,
                         "max_error_m": float(np.max(e_h[w]))})
    out["outages"] = outs
    return out
