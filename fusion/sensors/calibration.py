"""Inertial sensor calibration: volts -> specific force, angular rate, temperature.

* Accelerometers: the three coupled equations of eq. (1) (dead zone and hysteresis omitted, as
  the formats README says), solved for the specific force by a vectorised Newton iteration.
* Gyroscopes: ``u = k0 + k1 w + k41 T + k42 T^2`` with ``w`` in deg/s (eq. (21)'s scaling
  generalised with the temperature terms).
* Temperature: ``T = (u - offset) * scale``.
* Turn-on biases: ``k0`` changes at every power-on (paper, eq. (1) notes), so it is estimated
  from the rest phase at the start of the run, which is detected from the data.

At rest the x/y accelerometers also see the platform tilt: a constant tilt of the sensor
platform is indistinguishable from a bias at rest (and, for a tilt fixed in the body frame,
during the drive as well). For the 2-D mechanisation the x/y turn-on ``k0`` is therefore
estimated so that the rest-phase horizontal specific force is zero, which removes bias and
tilt-induced gravity leakage together ("levelling"). The z axis is referred to -1 g. The gyro z
rest mean holds the turn-on bias plus the earth rate projected on the body z axis; the bias
report separates the two, while the navigation rate keeps the earth rate removed exactly once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fusion.gnss.track import to_local_ned
from fusion.io.calibration import AccelCoeffs, Calibration, GyroCoeffs
from fusion.io.pos import PosSolution

FloatArray = npt.NDArray[np.float64]
AXES = ("x", "y", "z")
EARTH_RATE_RAD_S = 7.292115e-5
# the other two axes of each accelerometer, in x, y, z order (docs/formats.md, calibration.json)
_OTHERS = {0: (1, 2), 1: (0, 2), 2: (0, 1)}


def temperature_degC(u_V: FloatArray, cal: Calibration) -> FloatArray:
    tc = cal.temperature
    return (np.asarray(u_V, dtype=np.float64) - tc.offset_V) * tc.scale_degC_per_V


def _accel_terms_without_force(c: AccelCoeffs, k0_V: float, t_s: FloatArray, T_degC: FloatArray):
    return k0_V + c.k01_V_per_s * t_s + c.k02_V_per_s2 * t_s**2 + c.k41_V_per_degC * T_degC + (
        c.k42_V_per_degC2 * T_degC**2
    )


def accel_model_V(
    f_g: FloatArray, t_s: FloatArray, T_degC: FloatArray, cal: Calibration,
    k0_V: FloatArray | None = None,
) -> FloatArray:
    """Forward eq. (1): specific force (n,3) in g -> accelerometer output (n,3) in V."""
    f_g = np.asarray(f_g, dtype=np.float64)
    out = np.empty_like(f_g)
    for i, ax in enumerate(AXES):
        c = cal.accelerometer[ax]
        k0 = c.k0_V if k0_V is None else float(k0_V[i])
        o1, o2 = _OTHERS[i]
        fi, fo1, fo2 = f_g[:, i], f_g[:, o1], f_g[:, o2]
        out[:, i] = (
            _accel_terms_without_force(c, k0, t_s, T_degC)
            + c.k1_V_per_g * fi + c.k2_V_per_g2 * fi**2 + c.k3_V_per_g3 * fi**3
            + c.k_no_V_per_g[0] * fo1 + c.k_no_V_per_g[1] * fo2
            + c.k_cc_V_per_g2[0] * fi * fo1 + c.k_cc_V_per_g2[1] * fi * fo2
        )
    return out


def accel_volts_to_g(
    u_V: FloatArray,
    t_s: FloatArray,
    T_degC: FloatArray,
    cal: Calibration,
    k0_V: FloatArray | None = None,
    *,
    max_iter: int = 12,
    tol_g: float = 1e-12,
) -> FloatArray:
    """Invert eq. (1) for all three axes at once: volts (n,3) -> specific force (n,3) in g.

    Newton's method on the three coupled equations, vectorised over samples; the Jacobian is
    dominated by k1 on the diagonal, so it converges in 3-4 iterations from the linear guess.
    """
    u_V = np.asarray(u_V, dtype=np.float64)
    n = u_V.shape[0]
    t_s = np.broadcast_to(np.asarray(t_s, dtype=np.float64), (n,))
    T_degC = np.broadcast_to(np.asarray(T_degC, dtype=np.float64), (n,))
    coeffs = [cal.accelerometer[a] for a in AXES]
    k0 = np.array([c.k0_V for c in coeffs]) if k0_V is None else np.asarray(k0_V, np.float64)
    rest = np.stack(
        [_accel_terms_without_force(c, k0[i], t_s, T_degC) for i, c in enumerate(coeffs)], axis=1
    )
    k1 = np.array([c.k1_V_per_g for c in coeffs])
    f = (u_V - rest) / k1  # linear first guess
    J = np.zeros((n, 3, 3))
    for _ in range(max_iter):
        resid = accel_model_V(f, t_s, T_degC, cal, k0) - u_V
        for i, c in enumerate(coeffs):
            o1, o2 = _OTHERS[i]
            fi, fo1, fo2 = f[:, i], f[:, o1], f[:, o2]
            J[:, i, i] = (
                c.k1_V_per_g + 2 * c.k2_V_per_g2 * fi + 3 * c.k3_V_per_g3 * fi**2
                + c.k_cc_V_per_g2[0] * fo1 + c.k_cc_V_per_g2[1] * fo2
            )
            J[:, i, o1] = c.k_no_V_per_g[0] + c.k_cc_V_per_g2[0] * fi
            J[:, i, o2] = c.k_no_V_per_g[1] + c.k_cc_V_per_g2[1] * fi
        step = np.linalg.solve(J, resid[:, :, None])[:, :, 0]
        f -= step
        if float(np.max(np.abs(step), initial=0.0)) < tol_g:
            break
    return f


def gyro_volts_to_deg_s(
    u_V: FloatArray, T_degC: FloatArray, c: GyroCoeffs, k0_V: float | None = None
) -> FloatArray:
    k0 = c.k0_V if k0_V is None else k0_V
    T = np.asarray(T_degC, dtype=np.float64)
    return (np.asarray(u_V, np.float64) - k0 - c.k41_V_per_degC * T - c.k42_V_per_degC2 * T**2) / (
        c.k1_V_per_deg_s
    )


@dataclass(frozen=True)
class RestPhase:
    """The rest phase at the start of the run (``found`` False: none; then start = end = 0)."""

    start_idx: int
    end_idx: int  # exclusive: first sample of the motion
    duration_s: float
    found: bool = True
    reason: str = ""  # why there is none (or what cut it short)
    gnss_checked: bool = False  # GNSS speeds covered the candidate and agreed (or cut it)


@dataclass(frozen=True)
class GnssMotion:
    """GNSS horizontal motion at its epochs, on the IMU's time base (``t_s``).

    ``v_ne_m_s`` (m, 2) north/east velocity; from it the speed, and the along-track and lateral
    (to the right) acceleration in a level body frame whose x axis is the course: the part of
    the specific force that is motion, not gravity.
    """

    t_s: FloatArray
    v_ne_m_s: FloatArray
    speed_sd_m_s: float = 0.0  # typical one-sigma noise of the speed

    @classmethod
    def from_track(cls, t_s: FloatArray, p_ne_m: FloatArray,
                   v_ne_m_s: FloatArray | None = None,
                   sd_horizontal_m: FloatArray | None = None) -> GnssMotion:
        """From a track's epochs: its velocity where finite, else central differences of the
        positions (epochs with a NaN position dropped); ``sd_horizontal_m`` (per epoch, per
        axis) gives the speed noise of the differences."""
        t = np.asarray(t_s, np.float64)
        p = np.asarray(p_ne_m, np.float64)[:, :2]
        ok = np.isfinite(t) & np.all(np.isfinite(p), axis=1)
        t, p = t[ok], p[ok]
        speed_sd = 0.0
        if sd_horizontal_m is not None and t.size >= 3:
            sd = np.asarray(sd_horizontal_m, np.float64)[ok]
            step = float(np.median(np.diff(t)))
            if np.any(np.isfinite(sd)) and step > 0:
                speed_sd = float(np.nanmedian(sd)) / (math.sqrt(2.0) * step)
        if t.size >= 2:
            v = np.column_stack([np.gradient(p[:, 0], t), np.gradient(p[:, 1], t)])
        else:
            v = np.full((t.size, 2), np.nan)
        if v_ne_m_s is not None:
            vs = np.asarray(v_ne_m_s, np.float64)[ok, :2]
            good = np.all(np.isfinite(vs), axis=1)
            v[good] = vs[good]
        return cls(t_s=t, v_ne_m_s=v, speed_sd_m_s=speed_sd)

    def shifted(self, t0_s: float) -> GnssMotion:
        """The same epochs on a time base that starts at ``t0_s`` (t - t0_s)."""
        return GnssMotion(self.t_s - t0_s, self.v_ne_m_s, self.speed_sd_m_s)

    @property
    def speed_m_s(self) -> FloatArray:
        return np.hypot(self.v_ne_m_s[:, 0], self.v_ne_m_s[:, 1])

    def level_body_acceleration_m_s2(self) -> FloatArray:
        """(m, 2) along-track and lateral acceleration (the lateral one is speed x course
        rate, the centripetal part), NaN where the course is undefined (speed < 0.5 m/s)."""
        v = self.v_ne_m_s
        if self.t_s.size < 3:
            return np.full((self.t_s.size, 2), np.nan)
        a = np.column_stack([np.gradient(v[:, 0], self.t_s), np.gradient(v[:, 1], self.t_s)])
        sp = self.speed_m_s
        with np.errstate(invalid="ignore", divide="ignore"):
            c, s = v[:, 0] / sp, v[:, 1] / sp
        out = np.column_stack([c * a[:, 0] + s * a[:, 1], -s * a[:, 0] + c * a[:, 1]])
        out[sp < 0.5] = np.nan
        return out


def gnss_motion_of_solution(sol: PosSolution, base_llh: Sequence[float]) -> GnssMotion:
    """The GNSS motion of one antenna's RTKLIB solution (its velocity columns where present,
    else central differences of its positions), on the GPS time base."""
    p = to_local_ned(sol.lat_deg, sol.lon_deg, sol.h_m, base_llh)
    v = None
    if sol.v_n_m_s is not None and sol.v_e_m_s is not None:
        v = np.column_stack([sol.v_n_m_s, sol.v_e_m_s])
    sd = None
    if sol.sd_n_m is not None and sol.sd_e_m is not None:
        sd = np.sqrt(0.5 * (np.asarray(sol.sd_n_m) ** 2 + np.asarray(sol.sd_e_m) ** 2))
    return GnssMotion.from_track(sol.t_gps_s, p[:, :2], v, sd)


def _window_stats(x: FloatArray, w: int) -> tuple[FloatArray, FloatArray]:
    n_win = x.shape[0] // w
    blocks = x[: n_win * w].reshape(n_win, w, *x.shape[1:])
    return blocks.mean(axis=1), blocks.std(axis=1)


#: GNSS speed above which a window is moving whatever the IMU says (m/s); two consecutive
#: windows are needed, as for the IMU test, so that a single noisy epoch does not end a rest
GNSS_REST_MAX_SPEED_M_S = 0.5


def _gnss_window_speed(gnss: GnssMotion, t0_s: float, window_s: float, n_win: int
                       ) -> FloatArray:
    """Per IMU window: the largest GNSS speed of the epochs inside it, or interpolated at its
    centre between epochs at most 2 s apart (GNSS below 1 Hz); NaN where the GNSS does not
    cover the window."""
    sp, t = gnss.speed_m_s, gnss.t_s
    ok = np.isfinite(sp) & np.isfinite(t)
    sp, t = sp[ok], t[ok]
    out = np.full(n_win, np.nan)
    if t.size == 0:
        return out
    k = np.floor((t - t0_s) / window_s).astype(np.int64)
    inside = (k >= 0) & (k < n_win)
    if np.any(inside):
        vmax = np.full(n_win, -np.inf)
        np.maximum.at(vmax, k[inside], sp[inside])
        out = np.where(np.isfinite(vmax), vmax, np.nan)
    centre = t0_s + (np.arange(n_win) + 0.5) * window_s
    j = np.clip(np.searchsorted(t, centre), 1, max(t.size - 1, 1))
    if t.size >= 2:
        gap_s = t[j] - t[j - 1]
        between = (centre >= t[j - 1]) & (centre <= t[j]) & (gap_s <= 2.0)
        fill = np.isnan(out) & between
        out[fill] = np.interp(centre[fill], t, sp)
    return out


def detect_rest_phase(
    f_g: FloatArray,
    omega_z_deg_s: FloatArray,
    sample_rate_hz: float,
    *,
    min_rest_s: float = 30.0,
    window_s: float = 1.0,
    gnss: GnssMotion | None = None,
    t_s: FloatArray | None = None,
    max_gnss_speed_m_s: float = GNSS_REST_MAX_SPEED_M_S,
) -> RestPhase:
    """Find the rest phase at the start of the run from the IMU, where the GNSS agrees.

    The recording is cut into 1-s windows. The rest level (median of the first windows) and the
    noise floor (the 20 % quantile of the window standard deviations) are learnt from the data;
    motion is the first window whose gyro z or horizontal accelerometer mean departs from the
    rest level, or whose spread exceeds the noise floor, by clear margins. A quiet IMU is not
    enough: a car cruising on a smooth highway looks like one standing. With ``gnss`` (epochs on
    the time base ``t_s`` of the samples, whose first sample starts window 0) a window is also
    moving when the GNSS speed inside it exceeds ``max_gnss_speed_m_s`` (two consecutive
    windows, as for the IMU); windows without GNSS epochs are judged by the IMU alone. The rest
    phase ends one window before the first moving one.

    Shorter than ``min_rest_s`` (or none at all) is not an error: the result has ``found``
    False, ``start_idx == end_idx == 0`` and the ``reason``; the caller aligns in motion and
    leaves the turn-on biases to the filter.
    """
    w = max(int(round(window_s * sample_rate_hz)), 4)
    sig = np.column_stack([f_g[:, 0] * 9.80665, f_g[:, 1] * 9.80665, omega_z_deg_s])
    means, stds = _window_stats(sig, w)
    n_win = means.shape[0]
    gnss_ok = gnss is not None and gnss.t_s.size > 0
    if n_win * window_s < min_rest_s:
        return RestPhase(0, 0, 0.0, found=False, reason=(
            f"the recording is {n_win * window_s:.0f} s long; at least {min_rest_s:.0f} s of "
            "rest are needed at the start to estimate the turn-on biases"))
    head = max(int(min_rest_s / window_s / 2), 3)
    level = np.median(means[:head], axis=0)
    floor = np.quantile(stds, 0.2, axis=0)
    floor = np.maximum(floor, [1e-3, 1e-3, 2e-3])
    # margins: 4x the noise floor in spread, and a mean step of 0.03 m/s^2 / 0.3 deg/s (or 6x
    # the floor, whichever is larger)
    spread_bad = np.any(stds > 4.0 * floor + np.array([0.01, 0.01, 0.02]), axis=1)
    mean_bad = np.any(
        np.abs(means - level) > np.maximum(6.0 * floor, [0.03, 0.03, 0.3]), axis=1
    )
    moving = spread_bad | mean_bad
    # a single noisy window is not motion: require two consecutive windows
    moving2 = moving[:-1] & moving[1:]
    first_imu = int(np.argmax(moving2)) if np.any(moving2) else n_win
    first = first_imu
    gnss_cut = False
    gnss_note = ""
    if gnss_ok:
        assert gnss is not None
        t0 = float(t_s[0]) if t_s is not None else 0.0
        vmax = _gnss_window_speed(gnss, t0, window_s, n_win)
        # noisy GNSS (pseudorange) must not end a rest: 3 sigma of its speed at least
        max_gnss_speed_m_s = max(max_gnss_speed_m_s, 3.0 * gnss.speed_sd_m_s)
        g2 = np.nan_to_num(vmax, nan=0.0) > max_gnss_speed_m_s
        gm2 = g2[:-1] & g2[1:]
        first_gnss = int(np.argmax(gm2)) if np.any(gm2) else n_win
        if first_gnss < first_imu:
            first = first_gnss
            gnss_cut = True
            gnss_note = (f"the GNSS speed is {vmax[first_gnss]:.1f} m/s at "
                         f"{first_gnss * window_s:.0f} s (above {max_gnss_speed_m_s:.1f} m/s) "
                         "while the IMU looked quiet until "
                         f"{first_imu * window_s:.0f} s: the IMU alone would have taken the "
                         "motion for rest")
    end_win = max(first - 1, 0)
    end_idx = end_win * w
    duration_s = end_idx / sample_rate_hz
    if duration_s < min_rest_s:
        why = (f"no rest phase at the start: the platform moves after {duration_s:.1f} s "
               f"(at least {min_rest_s:.0f} s at rest are needed to estimate the turn-on biases)")
        if gnss_cut:
            why += "; " + gnss_note
        return RestPhase(0, 0, 0.0, found=False, reason=why, gnss_checked=gnss_ok)
    return RestPhase(start_idx=0, end_idx=end_idx, duration_s=duration_s,
                     reason=gnss_note, gnss_checked=gnss_ok)


#: in-motion levelling: samples on straights at a steady speed only, where the GNSS
#: accelerations (differences of its velocities) are small and therefore accurate
TILT_MAX_TURN_RATE_RAD_S = 0.02  # about 1 deg/s
TILT_MAX_ACCEL_M_S2 = 0.3
TILT_MARGIN_S = 1.5  # and as quiet this long either side


def motion_tilt_window(t_s: FloatArray, gnss: GnssMotion | None, window_s: float = 10.0,
                       min_speed_m_s: float = 1.0, omega_z_rad_s: FloatArray | None = None,
                       ) -> tuple[npt.NDArray[np.int64], FloatArray] | None:
    """Without a rest phase: the first ``window_s`` of samples covered by GNSS motion (speed
    above ``min_speed_m_s``, so that the course is defined) on straights at a steady speed
    (gyro z within ``TILT_MAX_TURN_RATE_RAD_S`` when given, GNSS accelerations within
    ``TILT_MAX_ACCEL_M_S2``), and the specific force a level body would sense there, in m/s^2:
    (along-track acceleration, speed x course rate, -g).

    Returns (sample indices, reference (m, 3)). The mean of the measured specific force minus
    the reference is gravity's tilt plus the accelerometer biases, as the rest mean is at
    rest; None when the GNSS does not cover enough of such motion.
    """
    if gnss is None or gnss.t_s.size < 3:
        return None
    t = np.asarray(t_s, np.float64)
    a = gnss.level_body_acceleration_m_s2()
    ok = np.isfinite(a[:, 0]) & (gnss.speed_m_s > min_speed_m_s)
    ok[[0, -1]] = False  # one-sided differences at the ends
    if np.count_nonzero(ok) < 3:
        return None
    # from the second epoch of the motion on: the first one's difference reaches into the
    # time before it
    t_first = float(gnss.t_s[ok][1])
    t_last = float(gnss.t_s[ok][-1])
    i0 = int(np.searchsorted(t, t_first))
    i1 = int(np.searchsorted(t, t_last))
    idx = np.arange(i0, i1)
    tt = t[idx]
    ax = np.interp(tt, gnss.t_s[ok], a[ok, 0])
    ay = np.interp(tt, gnss.t_s[ok], a[ok, 1])
    # epochs next to a gap or a slow one do not count: nearest good epoch within 1.5 s
    j = np.clip(np.searchsorted(gnss.t_s[ok], tt), 1, np.count_nonzero(ok) - 1)
    t_ok = gnss.t_s[ok]
    near = np.minimum(np.abs(t_ok[j] - tt), np.abs(t_ok[j - 1] - tt)) <= 1.5
    quiet = near & (np.abs(ax) < TILT_MAX_ACCEL_M_S2) & (np.abs(ay) < TILT_MAX_ACCEL_M_S2)
    rate_hz = (t.size - 1) / (t[-1] - t[0]) if t.size > 1 else 1.0
    if omega_z_rad_s is not None:  # the 1-s mean: a vibrating car's gyro noise averaged
        w1 = max(int(round(rate_hz)), 1)
        wz = np.convolve(np.asarray(omega_z_rad_s, np.float64), np.ones(w1) / w1, mode="same")
        quiet &= np.abs(wz[idx]) < TILT_MAX_TURN_RATE_RAD_S
    # quiet for TILT_MARGIN_S either side: the GNSS differences span the epochs around
    m = int(round(TILT_MARGIN_S * rate_hz))
    if m > 0 and quiet.size > 2 * m:
        c = np.concatenate([[0], np.cumsum(~quiet)])
        k = np.arange(quiet.size)
        lo, hi = np.maximum(k - m, 0), np.minimum(k + m + 1, quiet.size)
        quiet = (c[hi] - c[lo]) == 0
    n_need = int(round(window_s * rate_hz))
    sel = np.flatnonzero(quiet)[:n_need]
    if sel.size < max(10, n_need // 2):
        return None
    ref = np.column_stack([ax[sel], ay[sel], np.full(sel.size, -9.80665)])
    return idx[sel].astype(np.int64), ref


def level_note(t_s: FloatArray, idx: npt.NDArray[np.int64]) -> str:
    """What the in-motion levelling used (``motion_tilt_window``'s samples)."""
    rate = (t_s.size - 1) / (t_s[-1] - t_s[0]) if t_s.size > 1 else 1.0
    return (f"{idx.size / rate:.0f} s of steady straight motion between "
            f"{float(t_s[idx[0]] - t_s[0]):.0f} and {float(t_s[idx[-1]] - t_s[0]):.0f} s (no "
            "rest phase; the along-track and centripetal acceleration from GNSS removed)")


def rest_report(rest: RestPhase) -> dict[str, object]:
    """The preprocessing report's ``rest``: whether a rest phase was found, and why not."""
    return {"found": rest.found, "start_idx": rest.start_idx, "end_idx": rest.end_idx,
            "duration_s": rest.duration_s, "gnss_checked": rest.gnss_checked,
            "reason": rest.reason or None}


def no_rest_note(rest: RestPhase) -> str:
    return (f"{rest.reason}: the filter aligns in motion (GNSS position, velocity and course) "
            "and the turn-on biases are left to its bias states with the sensor class's prior; "
            "the paper's LKF has none, so with it they stay unestimated")


@dataclass(frozen=True)
class CalibratedImu:
    """Calibrated IMU channels at every DAQ sample."""

    f_b_g: FloatArray  # (n,3) specific force in g with the turn-on biases (levelled x/y)
    f_b_m_s2: FloatArray  # (n,3)
    omega_b_deg_s: FloatArray  # (n,3) body rates incl. earth rate (x/y NaN if not recorded)
    omega_z_nav_rad_s: FloatArray  # (n,) gyro z minus the rest mean: turn rate w.r.t. NED
    temperature_degC: FloatArray  # noqa: N815 (unit suffix)
    rest: RestPhase
    report: dict[str, object]


def calibrate_imu(
    volts: dict[str, FloatArray],
    t_s: FloatArray,
    cal: Calibration,
    sample_rate_hz: float,
    lat_deg: float,
    *,
    gnss: GnssMotion | None = None,
) -> CalibratedImu:
    """Volts -> calibrated IMU with turn-on biases estimated from the detected rest phase.

    ``volts`` maps channel names (acc_x, acc_y, acc_z, gyro_x, gyro_y, gyro_z, temperature)
    to arrays; ``t_s`` is the time since the first sample (eq. (1)'s t); ``gnss`` the GNSS
    motion on that time base (the rest phase must agree with it, ``detect_rest_phase``).

    Without a rest phase (the run starts in motion, or rests too briefly) the gyro ``k0`` stay
    the calibration file's (an earlier power-on: the filter's bias states take the turn-on
    change, with the sensor class's prior), and the x/y/z accelerometer ``k0`` level the
    platform over the first 10 s of GNSS-covered motion with the along-track and the
    centripetal acceleration taken out (``motion_tilt_window``); without GNSS there either,
    the file's ``k0``.
    """
    T = temperature_degC(volts["temperature"], cal)
    u_acc = np.column_stack([volts["acc_x"], volts["acc_y"], volts["acc_z"]])
    g = cal.g_m_s2
    f_file = accel_volts_to_g(u_acc, t_s, T, cal)
    gz = cal.gyroscope["z"]
    w_z_file = gyro_volts_to_deg_s(volts["gyro_z"], T, gz)
    rest = detect_rest_phase(f_file, w_z_file, sample_rate_hz, gnss=gnss, t_s=t_s)
    sl = slice(rest.start_idx, rest.end_idx)
    level_src = "rest phase"
    lvl: slice | npt.NDArray[np.int64]
    if rest.found:
        # turn-on accelerometer biases: f = (0, 0, -1) g at rest (levelled, module docstring)
        f_rest = np.zeros((rest.end_idx - rest.start_idx, 3))
        f_rest[:, 2] = -1.0
        lvl = sl
    else:
        win = motion_tilt_window(t_s, gnss, omega_z_rad_s=np.radians(w_z_file))
        if win is None:
            lvl, f_rest = np.zeros(0, np.int64), np.zeros((0, 3))
            level_src = ("calibration file k0 (no rest phase, and no GNSS-covered steady "
                         "straight motion to level on)")
        else:
            lvl_idx, f_ref = win
            lvl = lvl_idx
            f_rest = f_ref / cal.g_m_s2
            level_src = level_note(t_s, lvl_idx)
    if f_rest.shape[0]:
        u_pred0 = accel_model_V(f_rest, t_s[lvl], T[lvl], cal, k0_V=np.zeros(3))
        k0_acc = np.mean(u_acc[lvl] - u_pred0, axis=0)
    else:
        k0_acc = np.array([cal.accelerometer[a].k0_V for a in AXES])
    f_g = accel_volts_to_g(u_acc, t_s, T, cal, k0_acc)

    # gyros: rest mean = turn-on bias + earth rate on the body axis (level: z = -Omega sin lat)
    earth_body_deg_s = {
        "x": np.degrees(EARTH_RATE_RAD_S * np.cos(np.radians(lat_deg))),
        "y": 0.0,
        "z": -np.degrees(EARTH_RATE_RAD_S * np.sin(np.radians(lat_deg))),
    }
    n = u_acc.shape[0]
    omega = np.full((n, 3), np.nan)
    gyro_report: dict[str, object] = {}
    for i, ax in enumerate(AXES):
        name = f"gyro_{ax}"
        if name not in volts or ax not in cal.gyroscope:
            continue
        c = cal.gyroscope[ax]
        w_file = gyro_volts_to_deg_s(volts[name], T, c)
        # no rest phase: the file's k0 (bias 0 against it; the filter estimates the change)
        rest_mean = float(np.mean(w_file[sl])) if rest.found else earth_body_deg_s[ax]
        bias_deg_s = rest_mean - earth_body_deg_s[ax]
        k0_turn_on = c.k0_V + bias_deg_s * c.k1_V_per_deg_s
        omega[:, i] = gyro_volts_to_deg_s(volts[name], T, c, k0_turn_on)
        gyro_report[ax] = {
            "k0_file_V": c.k0_V,
            "k0_turn_on_V": k0_turn_on,
            "bias_vs_file_deg_s": bias_deg_s,
            "rest_mean_deg_s": rest_mean,
            "earth_rate_on_axis_deg_s": earth_body_deg_s[ax],
        }
    # turn rate w.r.t. the (earth-fixed) NED frame: the earth rate is removed exactly once,
    # by subtracting the rest mean (which already holds it)
    omega_z_nav_rad_s = np.radians(omega[:, 2] - earth_body_deg_s["z"])

    acc_report = {}
    for i, ax in enumerate(AXES):
        ca = cal.accelerometer[ax]
        acc_report[ax] = {
            "k0_file_V": ca.k0_V,
            "k0_turn_on_V": float(k0_acc[i]),
            "bias_vs_file_mg": float((k0_acc[i] - ca.k0_V) / ca.k1_V_per_g * 1000.0),
            "rest_residual_std_mg": float(np.std(f_g[lvl, i] - f_rest[:, i]) * 1000.0)
            if f_rest.shape[0] else None,
        }
    report: dict[str, object] = {
        "rest": rest_report(rest),
        "levelling": level_src,
        "accelerometer": acc_report,
        "gyroscope": gyro_report,
        "temperature_degC": {
            "min": float(np.min(T)), "max": float(np.max(T)), "mean": float(np.mean(T)),
        },
        "notes": [
            "x/y turn-on k0 levels the platform: it holds bias and platform tilt together, "
            "which are not separable at rest",
            "gyro z rest mean holds bias and earth rate; the earth rate is removed once",
        ] + ([] if rest.found else [no_rest_note(rest)]),
    }
    return CalibratedImu(
        f_b_g=f_g,
        f_b_m_s2=f_g * g,
        omega_b_deg_s=omega,
        omega_z_nav_rad_s=omega_z_nav_rad_s,
        temperature_degC=T,
        rest=rest,
        report=report,
    )
