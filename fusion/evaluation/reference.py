"""The reference trajectory at every IMU sample: the truth when given, else a cubic spline
through the fixed carrier-phase epochs (kind ``none`` without either)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fusion.io.truth import Truth
from fusion.results import Preprocessed

FloatArray = npt.NDArray[np.float64]

__all__ = ["reference"]


def reference(pre: Preprocessed, truth: Truth | None) -> tuple[str, FloatArray, FloatArray]:
    """Reference at every IMU sample: (kind, (n,4) north/east/v_n/v_e, (n,) psi)."""
    t = pre.t_gps_s
    if truth is not None:
        cols = [truth.north_m, truth.east_m, truth.v_north_m_s, truth.v_east_m_s]
        ref = np.column_stack([np.interp(t, truth.t_gps_s, c, left=np.nan, right=np.nan)
                               for c in cols])
        psi_t = np.unwrap(np.radians(truth.heading_deg))
        psi = np.interp(t, truth.t_gps_s, psi_t, left=np.nan, right=np.nan)
        return "truth", ref, psi
    if "carrier_phase" not in pre.tracks:
        return "none", np.full((t.size, 4), np.nan), np.full(t.size, np.nan)
    from scipy.interpolate import CubicSpline

    tr = pre.tracks["carrier_phase"]
    ref = np.full((t.size, 4), np.nan)
    psi = np.full(t.size, np.nan)
    good = np.isfinite(tr.p_ned_m[:, 0]) & (tr.q == 1)
    tt = tr.t_gps_s[good]
    if tt.size >= 4:
        # cubic spline per gap-free segment of fixed epochs (linear interpolation of 1 s
        # epochs cuts tight turns by decimetres)
        gaps = np.flatnonzero(np.diff(tt) > 1.5 * np.median(np.diff(tt))) + 1
        pn, pe = tr.p_ned_m[good, 0], tr.p_ned_m[good, 1]
        ps = np.unwrap(tr.psi_rad[good])
        for seg in np.split(np.arange(tt.size), gaps):
            if seg.size < 4:
                continue
            lo, hi = tt[seg[0]], tt[seg[-1]]
            m = (t >= lo) & (t <= hi)
            for j, y in enumerate((pn, pe)):
                cs = CubicSpline(tt[seg], y[seg])
                ref[m, j] = cs(t[m])
                ref[m, j + 2] = cs(t[m], 1)
            if np.all(np.isfinite(ps[seg])):
                psi[m] = CubicSpline(tt[seg], ps[seg])(t[m])
    return "carrier_phase", ref, psi

