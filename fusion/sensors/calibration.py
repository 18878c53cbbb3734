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

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fusion.errors import ProcessingError
from fusion.io.calibration import AccelCoeffs, Calibration, GyroCoeffs

FloatArray = npt.NDArray[np.float64]
AXES = ("x", "y", "z")
EARTH_RATE_RAD_S = 7.292115e-5
# the other two axes of each accelerometer, in x, y, z order (README section 3)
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
    start_idx: int
    end_idx: int  # exclusive: first sample of the motion
    duration_s: float


def _window_stats(x: FloatArray, w: int) -> tuple[FloatArray, FloatArray]:
    n_win = x.shape[0] // w
    blocks = x[: n_win * w].reshape(n_win, w, *x.shape[1:])
    return blocks.mean(axis=1), blocks.std(axis=1)


def detect_rest_phase(
    f_g: FloatArray,
    omega_z_deg_s: FloatArray,
    sample_rate_hz: float,
    *,
    min_rest_s: float = 30.0,
    window_s: float = 1.0,
) -> RestPhase:
    """Find the rest phase at the start of the run from the IMU itself.

    The recording is cut into 1-s windows. The rest level (median of the first windows) and the
    noise floor (the 20 % quantile of the window standard deviations) are learnt from the data;
    motion is the first window whose gyro z or horizontal accelerometer mean departs from the
    rest level, or whose spread exceeds the noise floor, by clear margins. The rest phase ends
    one window before that.
    """
    w = max(int(round(window_s * sample_rate_hz)), 4)
    sig = np.column_stack([f_g[:, 0] * 9.80665, f_g[:, 1] * 9.80665, omega_z_deg_s])
    means, stds = _window_stats(sig, w)
    n_win = means.shape[0]
    if n_win * window_s < min_rest_s:
        raise ProcessingError(
            f"the recording is {n_win * window_s:.0f} s long; at least {min_rest_s:.0f} s of "
            "rest are needed at the start to estimate the turn-on biases"
        )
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
    first = int(np.argmax(moving2)) if np.any(moving2) else n_win
    end_win = max(first - 1, 0)
    end_idx = end_win * w
    duration_s = end_idx / sample_rate_hz
    if duration_s < min_rest_s:
        raise ProcessingError(
            f"no rest phase at the start of the run: the vehicle moves after {duration_s:.1f} s, "
            f"but at least {min_rest_s:.0f} s at rest are needed to estimate the turn-on biases"
        )
    return RestPhase(start_idx=0, end_idx=end_idx, duration_s=duration_s)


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
) -> CalibratedImu:
    """Volts -> calibrated IMU with turn-on biases estimated from the detected rest phase.

    ``volts`` maps channel names (acc_x, acc_y, acc_z, gyro_x, gyro_y, gyro_z, temperature)
    to arrays; ``t_s`` is the time since the first sample (eq. (1)'s t).
    """
    T = temperature_degC(volts["temperature"], cal)
    u_acc = np.column_stack([volts["acc_x"], volts["acc_y"], volts["acc_z"]])
    g = cal.g_m_s2
    f_file = accel_volts_to_g(u_acc, t_s, T, cal)
    gz = cal.gyroscope["z"]
    w_z_file = gyro_volts_to_deg_s(volts["gyro_z"], T, gz)
    rest = detect_rest_phase(f_file, w_z_file, sample_rate_hz)
    sl = slice(rest.start_idx, rest.end_idx)

    # turn-on accelerometer biases: f = (0, 0, -1) g at rest (levelled, see module docstring)
    f_rest = np.zeros((rest.end_idx - rest.start_idx, 3))
    f_rest[:, 2] = -1.0
    u_pred0 = accel_model_V(f_rest, t_s[sl], T[sl], cal, k0_V=np.zeros(3))
    k0_acc = np.mean(u_acc[sl] - u_pred0, axis=0)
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
        rest_mean = float(np.mean(w_file[sl]))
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
            "rest_residual_std_mg": float(np.std(f_g[sl, i] - f_rest[:, i]) * 1000.0),
        }
    report: dict[str, object] = {
        "rest": {
            "start_idx": rest.start_idx,
            "end_idx": rest.end_idx,
            "duration_s": rest.duration_s,
        },
        "accelerometer": acc_report,
        "gyroscope": gyro_report,
        "temperature_degC": {
            "min": float(np.min(T)), "max": float(np.max(T)), "mean": float(np.mean(T)),
        },
        "notes": [
            "x/y turn-on k0 levels the platform: it holds bias and platform tilt together, "
            "which are not separable at rest",
            "gyro z rest mean holds bias and earth rate; the earth rate is removed once",
        ],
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
