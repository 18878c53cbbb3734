"""What a car gives for free: standstill detection from the IMU (for ZUPTs).

``detect_standstill`` runs a centred moving-window test on the levelled horizontal specific
force and the yaw rate: the vehicle is taken as standing where, over ``window_s``, the standard
deviations of f_x, f_y and omega_z are below their thresholds AND their means are small. The
mean test matters: a smooth braking manoeuvre has little variance but a clear mean, and a
simulated vehicle cruising straight at constant speed has neither (no engine vibration), which
is why the filter also gates each ZUPT on its own speed estimate (``zupt_max_speed_m_s``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["detect_standstill", "window_mean"]


def window_mean(x: NDArray, w: int) -> NDArray[np.float64]:
    """Centred moving mean over ``w`` samples (shrinking at the ends), same length as x."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    c = np.concatenate([[0.0], np.cumsum(x)])
    half = w // 2
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) - half + w, 0, n)
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def detect_standstill(f_b_m_s2: NDArray, omega_z_rad_s: NDArray, dt_s: NDArray,
                      window_s: float = 1.0, acc_std_m_s2: float = 0.03,
                      gyro_std_rad_s: float = 0.005, acc_mean_m_s2: float = 0.05,
                      gyro_mean_rad_s: float = 0.005) -> NDArray[np.bool_]:
    """(n,) bool: the IMU says the vehicle stands still at this sample (windowed test)."""
    f_b = np.asarray(f_b_m_s2, dtype=np.float64)
    w_z = np.asarray(omega_z_rad_s, dtype=np.float64)
    dt = np.asarray(dt_s, dtype=np.float64)
    n = w_z.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    step = float(np.median(dt[: max(n - 1, 1)]))
    w = max(3, int(round(window_s / step)))
    still = np.ones(n, dtype=bool)
    for x, sd_max, mean_max in ((f_b[:, 0], acc_std_m_s2, acc_mean_m_s2),
                                (f_b[:, 1], acc_std_m_s2, acc_mean_m_s2),
                                (w_z, gyro_std_rad_s, gyro_mean_rad_s)):
        m = window_mean(x, w)
        var = np.maximum(window_mean(x * x, w) - m * m, 0.0)
        still &= (var < sd_max**2) & (np.abs(m) < mean_max)
    still &= np.isfinite(w_z) & np.all(np.isfinite(f_b), axis=1)
    return still
