"""IMU-to-GPS time offset from the yaw rate: gyro z against the GPS course rate.

A timestamped IMU put on GPS time by its logger's time tags (``fusion.formats.imu_log``) is
still off by whatever latency the tags do not see. While the vehicle drives, the turn rate
about the body's down axis equals the rate of the course over ground (no side slip, level
road), so the lag that maximises the correlation between the gyro z rate and the GPS course
rate is the residual time offset.

Conventions
    ``offset_s`` is what has to be ADDED to the IMU sample times to put them on GPS time: the
    gyro sample stamped ``t`` was taken at GPS time ``t + offset_s``. The correlation at lag
    ``tau`` compares the gyro at stamp ``t_ref - tau`` with the GPS course rate at ``t_ref``.
Matched filtering
    The course rate at epoch k is the central difference of the unwrapped course,
    ``(chi[k+1] - chi[k-1]) / (t[k+1] - t[k-1])``: the mean turn rate over that window. The gyro
    is filtered the same way: its integral (the gyro heading) is differenced over the same
    window, so both series carry the same low-pass and the peak is not biased by filtering.
Walking speed
    ``min_speed_m_s`` of the course rate is 2 m/s by default (driving); the IMU-log format
    retries at 0.5 m/s when too few epochs are faster. A walker's (or a hand-held IMU's) yaw
    leads the path's course, so there the lag is reported but not taken as the clock offset
    (``fusion.formats.imu_log.preprocess``).
Uncertainty
    ``sigma_s`` is a block bootstrap over segments of the drive (seeded, reproducible);
    ``sigma_curvature_s`` is the least-squares figure from the sharpness of the peak and the
    residual scatter, inflated for the residuals' correlation time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.errors import ProcessingError

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

__all__ = [
    "CourseRate",
    "TimeOffsetEstimate",
    "course_rate_from_positions",
    "course_rate_from_velocity",
    "estimate_time_offset",
    "parabolic_peak",
]


@dataclass(frozen=True)
class CourseRate:
    """GPS course rate at the interior epochs (central difference over ``t_lo_s..t_hi_s``)."""

    t_gps_s: FloatArray  # epoch time
    t_lo_s: FloatArray  # window start (previous epoch)
    t_hi_s: FloatArray  # window end (next epoch)
    rate_rad_s: FloatArray  # mean course rate over the window
    speed_m_s: FloatArray  # horizontal speed at the epoch
    valid: BoolArray  # speed above the threshold at all three epochs, no gap
    source: str = "velocity"


def _course_rate(
    t_gps_s: FloatArray, v_n_m_s: FloatArray, v_e_m_s: FloatArray, min_speed_m_s: float,
    source: str, max_gap_s: float,
) -> CourseRate:
    t = np.asarray(t_gps_s, np.float64)
    vn = np.asarray(v_n_m_s, np.float64)
    ve = np.asarray(v_e_m_s, np.float64)
    if t.size < 3:
        raise ProcessingError(f"{t.size} GPS epochs: too few for a course rate")
    speed = np.hypot(vn, ve)
    ok = np.isfinite(speed) & (speed > min_speed_m_s)
    chi = np.unwrap(np.where(ok, np.arctan2(ve, vn), 0.0))
    # unwrap across invalid epochs is harmless: every window used has three valid epochs
    dchi = chi[2:] - chi[:-2]
    dchi = (dchi + np.pi) % (2.0 * np.pi) - np.pi
    span = t[2:] - t[:-2]
    valid = ok[2:] & ok[1:-1] & ok[:-2] & (span > 0) & (span <= 2.0 * max_gap_s)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(span > 0, dchi / span, np.nan)
    return CourseRate(
        t_gps_s=t[1:-1], t_lo_s=t[:-2], t_hi_s=t[2:], rate_rad_s=rate,
        speed_m_s=speed[1:-1], valid=valid, source=source,
    )


def course_rate_from_velocity(
    t_gps_s: FloatArray, v_n_m_s: FloatArray, v_e_m_s: FloatArray, *,
    min_speed_m_s: float = 2.0, max_gap_s: float = 1.0,
) -> CourseRate:
    """Course rate from the solution's velocity columns (course = atan2(v_e, v_n))."""
    return _course_rate(t_gps_s, v_n_m_s, v_e_m_s, min_speed_m_s, "velocity", max_gap_s)


def course_rate_from_positions(
    t_gps_s: FloatArray, north_m: FloatArray, east_m: FloatArray, *,
    min_speed_m_s: float = 2.0, max_gap_s: float = 1.0,
) -> CourseRate:
    """Course rate from the positions: velocity by central differences, then as above.

    The central-difference velocity at epoch k is centred on t[k] (for equal steps), so the
    course it gives is not shifted in time.
    """
    t = np.asarray(t_gps_s, np.float64)
    n = np.asarray(north_m, np.float64)
    e = np.asarray(east_m, np.float64)
    vn = np.full(t.size, np.nan)
    ve = np.full(t.size, np.nan)
    span = t[2:] - t[:-2]
    with np.errstate(invalid="ignore", divide="ignore"):
        vn[1:-1] = (n[2:] - n[:-2]) / span
        ve[1:-1] = (e[2:] - e[:-2]) / span
    return _course_rate(t, vn, ve, min_speed_m_s, "positions", max_gap_s)


@dataclass(frozen=True)
class TimeOffsetEstimate:
    offset_s: float  # add to the IMU times (see module docstring)
    sigma_s: float  # block-bootstrap standard deviation
    sigma_curvature_s: float  # from the peak's curvature and the residual scatter
    peak_correlation: float
    gyro_scale: float  # least-squares gain course rate / gyro rate at the peak
    n_epochs: int
    lags_s: FloatArray
    correlation: FloatArray
    source: str
    bootstrap_offsets_s: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def sigma_quoted_s(self) -> float:
        """The larger of the two figures: the bootstrap is too small with few turns (three
        turns give three blocks that carry the peak), the curvature figure with correlated
        residuals that the AR(1) inflation underrates."""
        vals = [v for v in (self.sigma_s, self.sigma_curvature_s) if np.isfinite(v)]
        return float(max(vals)) if vals else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able; a figure that cannot be computed (a bootstrap with too few blocks) is
        None, never NaN."""
        d = self._dict()
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in d.items()}

    def _dict(self) -> dict[str, Any]:
        return {
            "offset_s": self.offset_s,
            "sigma_quoted_s": self.sigma_quoted_s,
            "sigma_s": self.sigma_s,
            "sigma_curvature_s": self.sigma_curvature_s,
            "peak_correlation": self.peak_correlation,
            "gyro_scale": self.gyro_scale,
            "n_epochs": self.n_epochs,
            "course_from": self.source,
            "search_range_s": float(np.max(np.abs(self.lags_s))) if self.lags_s.size else None,
            "convention": "add offset_s to the IMU sample times",
        }


def parabolic_peak(x: FloatArray, y: FloatArray) -> tuple[float, float, float]:
    """Sub-sample peak of y(x) on an even grid: (x_peak, y_peak, curvature d2y/dx2).

    A parabola through the maximum and its two neighbours; at the ends of the grid the grid
    point itself is returned with NaN curvature.
    """
    i = int(np.nanargmax(y))
    if i == 0 or i == y.size - 1:
        return float(x[i]), float(y[i]), float("nan")
    h = float(x[i + 1] - x[i])
    y0, y1, y2 = float(y[i - 1]), float(y[i]), float(y[i + 1])
    den = y0 - 2.0 * y1 + y2
    if den >= 0.0:
        return float(x[i]), y1, den / h**2
    d = 0.5 * (y0 - y2) / den
    return float(x[i] + d * h), y1 - 0.25 * (y0 - y2) * d, den / h**2


def _gyro_window_means(
    t_imu_s: FloatArray, heading_imu_rad: FloatArray, lo: FloatArray, hi: FloatArray, tau: float,
) -> FloatArray:
    a = np.interp(lo - tau, t_imu_s, heading_imu_rad)
    b = np.interp(hi - tau, t_imu_s, heading_imu_rad)
    return (b - a) / (hi - lo)


def _corr(x: FloatArray, y: FloatArray) -> float:
    xm = x - x.mean()
    ym = y - y.mean()
    den = np.sqrt(np.dot(xm, xm) * np.dot(ym, ym))
    return float(np.dot(xm, ym) / den) if den > 0 else float("nan")


def _peak(
    t_imu_s: FloatArray, heading: FloatArray, lo: FloatArray, hi: FloatArray, ref: FloatArray,
    lags: FloatArray,
) -> tuple[float, float, float, FloatArray]:
    c = np.array([
        _corr(_gyro_window_means(t_imu_s, heading, lo, hi, float(tau)), ref) for tau in lags
    ])
    x, y, curv = parabolic_peak(lags, c)
    return x, y, curv, c


def estimate_time_offset(
    t_imu_s: FloatArray,
    omega_z_rad_s: FloatArray,
    course: CourseRate,
    *,
    max_lag_s: float = 1.0,
    step_s: float = 0.01,
    segment_s: float = 30.0,
    n_bootstrap: int = 200,
    seed: int = 1,
    min_epochs: int = 40,
) -> TimeOffsetEstimate:
    """Lag of the gyro yaw rate behind the GPS course rate, with its uncertainty.

    ``omega_z_rad_s`` is the body rate about down (z down, so a right turn is positive, like
    the course rate from north toward east). Its constant bias does not matter (Pearson
    correlation). The IMU's irregular sample times are used as they are.
    """
    t_imu = np.asarray(t_imu_s, np.float64)
    w = np.asarray(omega_z_rad_s, np.float64)
    if t_imu.size < 2 or np.any(np.diff(t_imu) <= 0):
        raise ProcessingError("IMU sample times must increase strictly")
    # gyro heading: trapezoidal integral, interpolated at window ends (matched filter)
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t_imu))])
    inside = (course.t_lo_s - max_lag_s - step_s >= t_imu[0]) & (
        course.t_hi_s + max_lag_s + step_s <= t_imu[-1])
    use = course.valid & inside & np.isfinite(course.rate_rad_s)
    n_use = int(np.count_nonzero(use))
    if n_use < min_epochs:
        raise ProcessingError(
            f"only {n_use} GPS epochs while driving above the speed threshold overlap the IMU: "
            f"at least {min_epochs} are needed to estimate the time offset")
    lo, hi = course.t_lo_s[use], course.t_hi_s[use]
    ref = course.rate_rad_s[use]
    t_ep = course.t_gps_s[use]
    n_steps = int(round(max_lag_s / step_s))
    lags: FloatArray = np.arange(-n_steps, n_steps + 1, dtype=np.float64) * step_s
    tau, rho, curv, corr = _peak(t_imu, heading, lo, hi, ref, lags)

    # gain and residuals at the peak
    g = _gyro_window_means(t_imu, heading, lo, hi, tau)
    gm = g - g.mean()
    scale = float(np.dot(gm, ref - ref.mean()) / np.dot(gm, gm))
    resid = (ref - ref.mean()) - scale * gm
    # least squares: d(model)/d(tau) = -scale * dg/dt; sigma^2 = s^2 / sum((dmodel/dtau)^2),
    # inflated by the residuals' correlation (lag-1 autocorrelation, AR(1) factor)
    dg = (_gyro_window_means(t_imu, heading, lo, hi, tau - step_s)
          - _gyro_window_means(t_imu, heading, lo, hi, tau + step_s)) / (2 * step_s)
    s2 = float(np.var(resid))
    r1 = float(np.corrcoef(resid[:-1], resid[1:])[0, 1]) if resid.size > 3 else 0.0
    r1 = min(max(r1, 0.0), 0.95)
    infl = (1.0 + r1) / (1.0 - r1)
    den = float(np.dot(scale * dg, scale * dg))
    sigma_curv = float(np.sqrt(s2 * infl / den)) if den > 0 else float("nan")

    # block bootstrap over segments of the drive
    blocks = np.floor((t_ep - t_ep[0]) / segment_s).astype(np.int64)
    ids = np.unique(blocks)
    members = [np.flatnonzero(blocks == b) for b in ids]
    boot: list[float] = []
    if ids.size >= 3 and n_bootstrap > 0:
        rng = np.random.default_rng(seed)
        # refine around the global peak: the correlation is unimodal there
        fine: FloatArray = np.arange(-6, 7, dtype=np.float64) * step_s
        for _ in range(n_bootstrap):
            pick = np.concatenate([members[j] for j in rng.integers(0, ids.size, ids.size)])
            x, _, _, _ = _peak(t_imu, heading, lo[pick], hi[pick], ref[pick], tau + fine)
            boot.append(x)
    boot_arr = np.asarray(boot, np.float64)
    sigma_boot = float(np.std(boot_arr, ddof=1)) if boot_arr.size > 1 else float("nan")
    return TimeOffsetEstimate(
        offset_s=tau, sigma_s=sigma_boot, sigma_curvature_s=sigma_curv,
        peak_correlation=rho, gyro_scale=scale, n_epochs=n_use, lags_s=lags,
        correlation=corr, source=course.source, bootstrap_offsets_s=boot_arr,
    )
