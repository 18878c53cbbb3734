"""Check of the mounting rotation from the drive itself: a residual yaw shows in f_y on straights.

Driving straight, the lateral specific force of a level car is zero whatever it does along
the road. A mounting rotation that is off by a yaw angle ``delta`` mixes the longitudinal
acceleration into the lateral axis: ``f_y = sin(delta) a_x`` (and a pitch error mixes
gravity into f_x, which the rest levelling and the slope compensation take out). So on
straight stretches with clear speed changes the slope of f_y against f_x estimates the
residual yaw. A residual of a few degrees costs the non-holonomic constraint and the heading:
the report gives the angle by which the mounting's yaw looks too large.

On drive_0708 (yaw of the misalignment rotation changed by +3 / -3 deg on purpose) the check
reports +1.8 / -2.7 deg against -0.2 +- 0.4 deg with the given mounting: the sign is right and
about three quarters of the error show (the roll levelling of ``fusion.sensors.attitude`` takes part
of a lateral leak for roll). It is a pointer to a wrong mounting, not a calibration.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.nav.models.constraints import window_mean

__all__ = ["residual_yaw"]

FloatArray = npt.NDArray[np.float64]


def residual_yaw(f_b_m_s2: FloatArray, omega_z_rad_s: FloatArray, speed_m_s: FloatArray,
                 t_s: FloatArray, *, min_speed_m_s: float = 3.0,
                 max_turn_rad_s: float = math.radians(1.0), min_acc_m_s2: float = 0.3,
                 window_s: float = 1.0) -> dict[str, Any]:
    """Residual mounting yaw (deg) from straight stretches with speed changes (module doc).

    ``f_b_m_s2``: body specific force (n,2+), levelled; ``speed_m_s``: GPS speed at the IMU
    times. Window means over ``window_s`` suppress vibration. Returns the angle, its standard
    error, the samples used, and whether it is significant (above 1 deg and 3 sigma).
    """
    t = np.asarray(t_s, np.float64)
    n = t.size
    if n < 10:
        return {"n_samples": 0, "residual_yaw_deg": None}
    step = float(np.median(np.diff(t)))
    w = max(3, int(round(window_s / step)))
    fx = window_mean(np.asarray(f_b_m_s2, np.float64)[:, 0], w)
    fy = window_mean(np.asarray(f_b_m_s2, np.float64)[:, 1], w)
    wz = window_mean(np.asarray(omega_z_rad_s, np.float64), w)
    v = np.nan_to_num(np.asarray(speed_m_s, np.float64))
    sel = (v > min_speed_m_s) & (np.abs(wz) < max_turn_rad_s) & (np.abs(fx) > min_acc_m_s2)
    sel &= np.isfinite(fx) & np.isfinite(fy)
    # decimate to one sample per window: neighbouring window means are not independent
    idx = np.flatnonzero(sel)[::w]
    if idx.size < 20:
        return {"n_samples": int(idx.size), "residual_yaw_deg": None,
                "note": "too few straight stretches with speed changes to check the mounting"}
    x, y = fx[idx], fy[idx]
    a = np.column_stack([x, np.ones(idx.size)])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ coef
    s2 = float(resid @ resid) / max(idx.size - 2, 1)
    cov = s2 * np.linalg.inv(a.T @ a)
    slope, slope_sd = float(coef[0]), float(math.sqrt(max(cov[0, 0], 0.0)))
    yaw = math.degrees(math.atan(slope))  # f_y = sin(delta) a_x for a yaw too large by delta
    yaw_sd = math.degrees(slope_sd)
    significant = abs(yaw) > 1.0 and abs(yaw) > 3.0 * yaw_sd
    out: dict[str, Any] = {
        "n_samples": int(idx.size), "residual_yaw_deg": yaw, "residual_yaw_sd_deg": yaw_sd,
        "lateral_vs_longitudinal_slope": slope, "significant": bool(significant),
        "convention": "the mounting's yaw looks too large by residual_yaw_deg (subtract it); "
                      "about 3/4 of the error shows",
    }
    if significant:
        out["note"] = (f"on straight stretches the lateral specific force follows the "
                       f"longitudinal one (slope {slope:.3f}): the mounting looks off by "
                       f"{yaw:+.1f} +- {yaw_sd:.1f} deg in yaw (or more); check "
                       f"mounting_rpy_deg")
    return out
