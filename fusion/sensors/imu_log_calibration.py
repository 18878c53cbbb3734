"""Turn-on biases and rest phase of an IMU log already in physical units (the counterpart of
``fusion.sensors.calibration`` for a DAQ in volts)."""

import dataclasses
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.sensors.calibration import (
    EARTH_RATE_RAD_S,
    CalibratedImu,
    GnssMotion,
    detect_rest_phase,
    gnss_motion_of_solution,
    level_note,
    motion_tilt_window,
    no_rest_note,
    rest_report,
)

__all__ = ["calibrate_imu_log", "gnss_motion_of_solution"]

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665


# --------------------------------------------------------------------------- calibration


def calibrate_imu_log(
    f_b_m_s2: FloatArray, omega_b_rad_s: FloatArray, t_gps_s: FloatArray, lat_deg: float,
    *, min_rest_s: float = 5.0, gnss: GnssMotion | None = None,
) -> CalibratedImu:
    """Rest phase, turn-on biases and levelling of a body-frame IMU (as fusion.sensors.calibration).

    The rest phase must last ``min_rest_s`` (5 s: a handheld walk rests briefly; a note says
    when it is under 30 s that the biases are less certain).
    Gyros: the rest mean holds bias + earth rate on the axis; the earth rate on a level body
    is (Omega cos lat, 0, -Omega sin lat) with the heading taken as north (it is unknown at rest
    with one antenna; the horizontal part is <= 0.004 deg/s). ``omega_z_nav`` = gyro z minus its
    rest mean: the earth rate is removed exactly once. Accelerometers: the rest mean minus
    (0, 0, -1) g is removed (x/y: bias and tilt together, not separable at rest).

    ``gnss``: the GNSS motion on the GPS time base; a rest phase is only where it agrees
    (``detect_rest_phase``). Without one (the log starts in motion, or rests too briefly) it
    is not an error: the gyro biases are left at zero for the filter's bias states, and the
    levelling uses the first 10 s of GNSS-covered motion with the along-track and the
    centripetal acceleration removed (``motion_tilt_window``; ``rest_specific_force_body_g``
    then holds that gravity estimate, the initial tilt of the attitude filter).
    """
    f_g_raw = np.asarray(f_b_m_s2, np.float64) / G_M_S2
    w_deg = np.degrees(np.asarray(omega_b_rad_s, np.float64))
    t = np.asarray(t_gps_s, np.float64)
    rate_hz = float((t.size - 1) / (t[-1] - t[0])) if t.size > 1 else 1.0
    rest = detect_rest_phase(f_g_raw, w_deg[:, 2], rate_hz, min_rest_s=min_rest_s, gnss=gnss,
                             t_s=t)
    sl = slice(rest.start_idx, rest.end_idx)
    duration_s = float(t[rest.end_idx] - t[rest.start_idx]) if rest.found else 0.0
    rest = dataclasses.replace(rest, duration_s=duration_s)
    level_src = "rest phase"
    if rest.found:
        f_rest_mean = f_g_raw[sl].mean(axis=0)
    else:
        win = motion_tilt_window(t, gnss, omega_z_rad_s=np.radians(w_deg[:, 2]))
        if win is None:
            f_rest_mean = np.array([0.0, 0.0, -1.0])
            level_src = ("none (no rest phase, and no GNSS-covered steady straight motion to "
                         "level on): taken as level")
        else:
            lvl, f_ref = win
            f_rest_mean = (f_g_raw[lvl] - f_ref / G_M_S2).mean(axis=0) + np.array([0, 0, -1.0])
            level_src = level_note(t, lvl)
    f_bias = f_rest_mean - np.array([0.0, 0.0, -1.0])
    f_g = f_g_raw - f_bias
    lat = math.radians(lat_deg)
    earth_deg_s = np.degrees(EARTH_RATE_RAD_S) * np.array([math.cos(lat), 0.0, -math.sin(lat)])
    # no rest phase: gyro biases unknown here (zero; the filter's bias states estimate them)
    w_rest_mean = w_deg[sl].mean(axis=0) if rest.found else earth_deg_s
    w_bias = w_rest_mean - earth_deg_s
    omega = w_deg - w_bias
    omega_z_nav_rad_s = np.radians(w_deg[:, 2] - w_rest_mean[2])
    roll_deg = math.degrees(math.atan2(-f_rest_mean[1], -f_rest_mean[2]))
    pitch_deg = math.degrees(math.atan2(f_rest_mean[0], math.hypot(f_rest_mean[1],
                                                                   f_rest_mean[2])))
    report: dict[str, Any] = {
        "rest": rest_report(rest),
        "levelling": level_src,
        "rest_specific_force_body_g": [float(v) for v in f_rest_mean],
        "rest_specific_force_norm_g": float(np.linalg.norm(f_rest_mean)),
        "rest_tilt_deg": {"roll": roll_deg, "pitch": pitch_deg},
        "accelerometer": {
            ax: {"bias_mg": float(f_bias[i] * 1000.0),
                 "rest_residual_std_mg": float(np.std(f_g[sl, i]) * 1000.0)
                 if rest.found else None}
            for i, ax in enumerate("xyz")
        },
        "gyroscope": {
            ax: {"rest_mean_deg_s": float(w_rest_mean[i]), "bias_deg_s": float(w_bias[i]),
                 "earth_rate_on_axis_deg_s": float(earth_deg_s[i]),
                 "rest_residual_std_deg_s": float(np.std(w_deg[sl, i]))
                 if rest.found else None}
            for i, ax in enumerate("xyz")
        },
        "notes": [
            "x/y specific force levelled at rest: the rest mean holds bias and the tilt of "
            "where the vehicle stood (rest_tilt_deg), which are not separable at rest",
            "gyro z rest mean holds bias and earth rate; the earth rate is removed once",
            "no temperature channel: temperature_degC is NaN",
        ],
    }
    if not rest.found:
        report["notes"].append(no_rest_note(rest))  # type: ignore[attr-defined]
    elif duration_s < 30.0:
        report["notes"].append(  # type: ignore[attr-defined]
            f"short rest phase ({duration_s:.0f} s, at least {min_rest_s:.0f} s needed): the "
            "turn-on biases are less certain than after the paper's two minutes; the "
            "augmented model's bias states take up the rest")
    return CalibratedImu(
        f_b_g=f_g, f_b_m_s2=f_g * G_M_S2, omega_b_deg_s=omega,
        omega_z_nav_rad_s=omega_z_nav_rad_s, temperature_degC=np.full(t.size, np.nan),
        rest=rest, report=report,
    )


