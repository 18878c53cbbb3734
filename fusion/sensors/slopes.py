"""Slopes: keep gravity out of the horizontal specific force that eq. (3) integrates.

The 2-D mechanisation takes the body x/y specific force as the horizontal acceleration. On a
grade the x accelerometer also senses ``g sin(pitch)`` (0.17 m/s^2 per degree), on a cross
slope the y accelerometer ``g sin(roll)``. Two compensations (``pitch_compensation`` of an
IMU-log recording):

``"gps_grade"`` (``compensate_grade``)
    ``f_x -= g sin(grade)`` with the road grade from the GPS heights of epochs ``every_s``
    apart. It sees only the mean slope between those epochs: a ramp entered within a few
    seconds, or the car pitching on its suspension, stays in f_x.
``"attitude"`` (``compensate_attitude``)
    Roll and pitch from all three gyros (``fusion.sensors.attitude``), held to the same grade
    plus the IMU's pitch against the road (``pitch_offset_deg`` in the report: an undeclared
    mounting pitch and the x accelerometer bias) and to the accelerometer's gravity direction
    with a time constant ``tau_s``; the raw specific force
    is rotated into the levelled heading frame. Needs the x/y gyros (an IMU-log always has
    them). On drive_0708 (a parking-garage ramp of 9 deg at the start, a hill later) it halves
    the forward error of the 4 s-aided filter against ``gps_grade`` (docs/real-data.md).

Both use only GPS epochs ``every_s`` apart, so they carry no more GPS information than updates
every ``every_s``; both are central in the grade (they look ``every_s`` ahead).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.errors import ConfigError
from fusion.gnss.track import GpsTrack
from fusion.sensors.attitude import (
    RollPitch,
    estimate_pitch_offset,
    estimate_roll_pitch,
    level_specific_force,
)
from fusion.sensors.calibration import CalibratedImu

__all__ = [
    "PITCH_COMPENSATIONS",
    "compensate_attitude",
    "compensate_grade",
    "gps_grade_rad",
    "thinned_speed_m_s",
]

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

PITCH_COMPENSATIONS = ("none", "gps_grade", "attitude")
#: weight (s of driving) of the rest tilt in the running estimate of the body's pitch offset
OFFSET_PRIOR_S = 30.0
#: a body pitch against the road beyond this (deg) is noted in the calibration report
PITCH_OFFSET_NOTE_DEG = 1.0


def _thinned(tr: GpsTrack, every_s: float) -> npt.NDArray[np.int64]:
    """Indices of the valid epochs ``every_s`` apart (every ``every_s / step``-th one)."""
    ok = np.flatnonzero(np.isfinite(tr.p_ned_m[:, 0]) & np.isfinite(tr.p_ned_m[:, 2]))
    if ok.size < 2:
        return ok
    step = float(np.median(np.diff(tr.t_gps_s[ok])))
    return ok[:: max(1, int(round(every_s / step)))]


def gps_grade_rad(t_gps_s: FloatArray, tr: GpsTrack, every_s: float = 4.0,
                  min_speed_m_s: float = 1.0, causal: bool = False) -> FloatArray:
    """Road grade (rad, positive uphill) at the IMU times from the GPS heights.

    Only the epochs ``every_s`` apart are used (every ``every_s / step``-th valid epoch, so a
    4 s grade carries no more GPS information than 4 s updates), where the horizontal speed
    over the span is above ``min_speed_m_s``.

    * central (default): the grade between epochs k-1 and k+1,
      ``atan2(-(d_{k+1} - d_{k-1}), |p_{k+1} - p_{k-1}|_horizontal)``, placed at epoch k and
      interpolated linearly to the IMU times (held at the ends); it looks ``every_s`` ahead.
    * ``causal``: the grade between epochs k-1 and k, held from epoch k until the next one:
      at any IMU time only epochs already received are used (a real-time filter could).
    """
    t = np.asarray(t_gps_s, np.float64)
    k = _thinned(tr, every_s)
    if k.size < (2 if causal else 3):
        return np.zeros(t.size)
    p = tr.p_ned_m[k]
    tk = tr.t_gps_s[k]
    lag = 1 if causal else 2
    d = p[lag:] - p[:-lag]
    dist = np.hypot(d[:, 0], d[:, 1])
    span = tk[lag:] - tk[:-lag]
    moving = dist / span > min_speed_m_s
    if not np.any(moving):
        return np.zeros(t.size)
    grade = np.arctan2(-d[moving, 2], dist[moving])
    if causal:
        known = tk[1:][moving]
        i = np.searchsorted(known, t, side="right") - 1
        return grade[np.maximum(i, 0)]  # before the first: the first (the car stood)
    return np.interp(t, tk[1:-1][moving], grade)


def thinned_speed_m_s(t_gps_s: FloatArray, tr: GpsTrack, every_s: float = 4.0,
                      causal: bool = False) -> FloatArray:
    """Horizontal speed at the IMU times from the positions of epochs ``every_s`` apart.

    Central differences of those positions, interpolated linearly; ``causal``: the last
    interval's mean speed, held until the next epoch. NaN outside the track.
    """
    t = np.asarray(t_gps_s, np.float64)
    k = _thinned(tr, every_s)
    if k.size < 2:
        return np.full(t.size, np.nan)
    tk = tr.t_gps_s[k]
    if causal:
        d = np.diff(tr.p_ned_m[k, :2], axis=0)
        sp = np.hypot(d[:, 0], d[:, 1]) / np.diff(tk)
        i = np.searchsorted(tk[1:], t, side="right") - 1
        return np.where((t >= tk[0]) & (t <= tk[-1]), sp[np.maximum(i, 0)], np.nan)
    v = np.gradient(tr.p_ned_m[k, :2], tk, axis=0)
    return np.interp(t, tk, np.hypot(v[:, 0], v[:, 1]), left=np.nan, right=np.nan)


def compensate_grade(imu: CalibratedImu, t_gps_s: FloatArray, tr: GpsTrack,
                     every_s: float = 4.0, causal: bool = False,
                     ) -> tuple[CalibratedImu, dict[str, Any]]:
    """Remove the gravity the road grade puts on the x accelerometer: ``f_x -= g sin(grade)``.

    The grade comes from the GPS heights (``gps_grade_rad``); the car's own pitch on its
    suspension (braking, 0.5-1 deg) and the cross slope on f_y are not removed. The rest-phase
    levelling stays as it was (the parking spot's tilt is in the bias removed at rest).
    """
    grade = gps_grade_rad(t_gps_s, tr, every_s, causal=causal)
    f = imu.f_b_m_s2.copy()
    f[:, 0] -= G_M_S2 * np.sin(grade)
    rep = dict(imu.report)
    info: dict[str, Any] = {
        "method": "gps_grade", "grade_every_s": float(every_s), "grade_causal": causal,
        "grade_rms_deg": float(np.degrees(np.sqrt(np.mean(grade**2)))),
        "grade_max_deg": float(np.degrees(np.max(np.abs(grade)))),
        "removed_rms_m_s2": float(G_M_S2 * np.sqrt(np.mean(np.sin(grade) ** 2))),
        "note": "f_x -= g sin(grade), grade from the GPS heights of epochs every grade_every_s "
                + ("(causal: the last interval's, held)" if causal
                   else "(central differences: looks grade_every_s ahead)"),
    }
    rep["pitch_compensation"] = info
    return dataclasses.replace(imu, f_b_m_s2=f, f_b_g=f / G_M_S2, report=rep), info


def compensate_attitude(imu: CalibratedImu, t_gps_s: FloatArray, tr: GpsTrack,
                        every_s: float = 4.0, tau_s: float = 10.0, causal: bool = False,
                        ) -> tuple[CalibratedImu, dict[str, Any], RollPitch]:
    """Level the specific force with roll and pitch from the gyros (``fusion.sensors.attitude``).

    The rest-phase levelling of ``calibrate_imu_log`` is undone first (its x/y shift is the
    tilt where the car stood, which the attitude now carries): the raw specific force is
    rotated by the estimated roll and pitch, so x/y become the horizontal acceleration plus the
    accelerometer biases, and those are zero at rest by construction of the initial tilt.
    While moving the pitch is held to the GPS grade plus the body's pitch against the road
    (``estimate_pitch_offset``: an undeclared mounting pitch or an x accelerometer bias, which
    the grade does not see; held to the grade alone, 0.6 deg of mounting put 0.1 m/s^2 into the
    levelled f_x for the whole drive). Returns the levelled IMU (statistics in
    ``report['pitch_compensation']``), the same statistics, and the roll/pitch series.
    """
    if not np.all(np.isfinite(imu.omega_b_deg_s[:, :2])):
        raise ConfigError("pitch_compensation",
                          "'attitude' needs the x and y gyro channels at every sample")
    rest_g = np.asarray(imu.report["rest_specific_force_body_g"], np.float64)
    f_raw = imu.f_b_m_s2 + (rest_g - np.array([0.0, 0.0, -1.0])) * G_M_S2
    t = np.asarray(t_gps_s, np.float64)
    grade = gps_grade_rad(t, tr, every_s, causal=causal)
    speed = thinned_speed_m_s(t, tr, every_s, causal=causal)
    start = imu.rest.end_idx
    th0 = float(np.arctan2(rest_g[0], np.hypot(rest_g[1], rest_g[2])))
    # the prior: the tilt at rest against the grade where the car drove off. Without a rest
    # phase the initial tilt comes from a stretch of driving whose grade is not known here:
    # no prior (0, the IMU taken as parallel to the road), the running estimate takes over
    offset0 = th0 - float(grade[min(start, t.size - 1)]) if imu.rest.found else 0.0
    offset = estimate_pitch_offset(f_raw[:, 0], t, start, grade, speed, offset0,
                                   prior_s=OFFSET_PRIOR_S)
    att = estimate_roll_pitch(f_raw, np.radians(imu.omega_b_deg_s), t, start,
                              rest_g * G_M_S2, grade, speed, tau_s=tau_s,
                              pitch_offset_rad=offset)
    f = imu.f_b_m_s2.copy()
    f[:, :2] = level_specific_force(f_raw, att)
    moving = np.nan_to_num(speed) > 1.0
    body_minus_road = att.pitch_rad[moving] - grade[moving]
    info: dict[str, Any] = {
        "method": "attitude", "grade_every_s": float(every_s), "tau_s": float(tau_s),
        "grade_causal": causal,
        "roll_rms_deg": float(np.degrees(np.sqrt(np.mean(att.roll_rad**2)))),
        "roll_max_deg": float(np.degrees(np.max(np.abs(att.roll_rad)))),
        "pitch_rms_deg": float(np.degrees(np.sqrt(np.mean(att.pitch_rad**2)))),
        "pitch_max_deg": float(np.degrees(np.max(np.abs(att.pitch_rad)))),
        "grade_rms_deg": float(np.degrees(np.sqrt(np.mean(grade**2)))),
        "pitch_minus_grade_rms_deg": float(np.degrees(np.sqrt(np.mean(body_minus_road**2))))
        if body_minus_road.size else None,
        "pitch_offset_deg": float(np.degrees(offset[-1])),
        "pitch_offset_prior_deg": float(np.degrees(offset0)),
        "pitch_offset_prior_s": float(OFFSET_PRIOR_S),
        "roll_mean_moving_deg": float(np.degrees(np.mean(att.roll_rad[moving])))
        if np.any(moving) else None,
        "removed_x_rms_m_s2": float(np.sqrt(np.mean((imu.f_b_m_s2[:, 0] - f[:, 0]) ** 2))),
        "removed_y_rms_m_s2": float(np.sqrt(np.mean((imu.f_b_m_s2[:, 1] - f[:, 1]) ** 2))),
        "note": "roll/pitch from the three gyros (Euler kinematics), held to the GPS grade of "
                "epochs every grade_every_s plus the body's pitch against the road "
                "(pitch_offset_deg: mounting pitch plus x accelerometer bias / g, a running "
                "estimate from the specific force against the GPS speed and grade) and to the "
                "accelerometer (centripetal part removed; in turns the gyros carry the roll) "
                "with time constant tau_s; the raw specific force is rotated into the levelled "
                "heading frame",
    }
    rep = dict(imu.report)
    if abs(info["pitch_offset_deg"]) > PITCH_OFFSET_NOTE_DEG:
        old_notes = rep.get("notes")
        rep["notes"] = [*(old_notes if isinstance(old_notes, list) else []), (
            f"the IMU is pitched {info['pitch_offset_deg']:+.2f} deg against the road while "
            "driving (mounting pitch plus the x accelerometer bias / g, estimated from the x "
            "specific force against the GPS speed and grade): the attitude levelling holds the "
            "pitch to grade + this; if it is the mounting, declare it in mounting_rpy_deg")]
    rep["pitch_compensation"] = info
    return dataclasses.replace(imu, f_b_m_s2=f, f_b_g=f / G_M_S2, report=rep), info, att
