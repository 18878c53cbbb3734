"""Timestamped IMU log + single-antenna RTKLIB solution -> ``Preprocessed`` (README section 6).

Most users have no 1998 DAQ: their IMU logs calibrated values with a device tick, and their
GPS is one antenna processed by RTKLIB. This module builds the same ``fusion.pipeline.
Preprocessed`` that ``preprocess`` builds for a DAQ run, so ``fusion.pipeline.solve`` runs on
it unchanged.

Chain (``load_imu_log_recording``)
    1. ``fusion.io.read_imu_csv``: the declared columns, units -> SI on the IMU's axes.
    2. Mounting: ``v_b = C_k ... C_2 C_1 v_imu`` (``mounting_matrix``), each
       ``C_i = R_z(yaw_i) R_y(pitch_i) R_x(roll_i)`` with right-handed active rotations, i.e.
       the direction-cosine matrix of eq. (14)'s family taken from the IMU frame to the body
       frame; the list is applied in its order (the nominal mounting first, then the
       misalignment). Checked on drive_0708: at rest f_b = (-0.001, 0.031, -1.012) g (the 0.03 g
       is a 1.8 deg cross slope where the car was parked), the gyro z correlates with the
       course rate at +0.996, and while driving straight the lateral specific force does not
       follow the longitudinal one (slope 0.03, i.e. a residual 1.8 deg yaw); composing the two
       rotations the other way round leaves a 12 deg yaw and a 0.005 g x residual at rest.
    3. Time: tick -> GPS time from the RTKLIB ``.tag`` file (``tick_sync_from_tag``) or a given
       constant offset, minus the logger delay, plus the residual offset estimated from the
       yaw rate (``fusion.timeoffset``) or given.
    4. Rest phase and biases (``calibrate_imu_log``), like ``fusion.calibration``: gyro rest
       means hold bias + earth rate (removed once), x/y specific force levelled at rest.
    5. GPS: ``fusion.gps.single_antenna_track`` (heading from the velocity while moving), put
       under the key ``'carrier_phase'`` (FilterConfig.gps_solution knows only 'carrier_phase'
       and 'pseudorange'; an RTK fix is a carrier-phase solution), optionally moved from the
       antenna to the IMU through the lever arm with the current heading.

Evaluation (``score_withheld``): thin the 4 Hz RTK to 1 s / 4 s updates and score the fused
track at every epoch NOT used for an update while driving (speed > 1 m/s).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion import __version__
from fusion.calibration import EARTH_RATE_RAD_S, CalibratedImu, RestPhase, detect_rest_phase
from fusion.errors import ConfigError, InputFormatError, ProcessingError
from fusion.gps import GpsTrack, single_antenna_track
from fusion.io import ImuLog, PosSolution, RunMeta, TimeTag, read_imu_csv, read_pos, read_timetag
from fusion.io.imu_csv import COLUMN_KEYS
from fusion.mounting_check import residual_yaw
from fusion.pipeline import Preprocessed, Solution, track_series
from fusion.slopes import (
    PITCH_COMPENSATIONS,
    compensate_attitude,
    compensate_grade,
    gps_grade_rad,
    thinned_speed_m_s,
)
from fusion.timebase import t_gps_s_to_gpst_calendar, t_gps_s_to_week_sow
from fusion.timeoffset import (
    TimeOffsetEstimate,
    course_rate_from_positions,
    course_rate_from_velocity,
    estimate_time_offset,
)
from fusion.withheld import withheld_errors

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

__all__ = [
    "DRIVE_0708_AUGMENTED",
    "DRIVE_0708_MOUNTING_RPY_DEG",
    "ImuLogSpec",
    "TickSync",
    "PITCH_COMPENSATIONS",
    "calibrate_imu_log",
    "compensate_attitude",
    "compensate_grade",
    "gps_grade_rad",
    "load_imu_log_recording",
    "load_imu_log_spec",
    "lever_arm_to_imu",
    "mounting_matrix",
    "score_withheld",
    "tag_arrival_t_gps_s",
    "tick_sync_from_tag",
    "with_noisy_track",
]

DRIVE_0708_MOUNTING_RPY_DEG: tuple[tuple[float, float, float], ...] = (
    (180.0, 0.0, 180.0), (0.0, -6.79, 5.35))

#: the augmented filter tuned for this MEMS IMU (100 Hz; rest noise 0.12 m/s^2 and 0.33 deg/s
#: per sample, i.e. 0.012 m/s^2/sqrt(Hz) and 5.7e-4 rad/s/sqrt(Hz), engine running), coarse grid
#: on case (a) of this drive. Accelerometer noise well above the rest figure: it also covers
#: what the 2-D model leaves out (car pitch on its suspension, cross slope on f_y, residual
#: grade). Accelerometer biases with a short correlation time (0.1 m/s^2, 30 s) absorb the
#: residual slope terms; ZUPT thresholds opened for the engine vibration.
DRIVE_0708_AUGMENTED: dict[str, Any] = {
    "acc_noise_m_s2_sqrt_hz": 0.05,
    "gyro_noise_rad_s_sqrt_hz": 6.0e-4,
    "acc_bias_sigma_m_s2": 0.1,
    "acc_bias_tau_s": 30.0,
    "gyro_bias_sigma_rad_s": 3.0e-4,
    "gyro_bias_tau_s": 200.0,
    "zupt_acc_std_m_s2": 0.15,
    "zupt_acc_mean_m_s2": 0.3,
    "zupt_gyro_mean_rad_s": 0.01,
    "lever_arm_b_m": [0.0, 0.0],  # the loader already moved the positions to the IMU
}


# --------------------------------------------------------------------------- mounting


def _rot_x(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mounting_matrix(rpy_deg: Sequence[Sequence[float]]) -> FloatArray:
    """C_b_imu with v_b = C_b_imu @ v_imu: the rotations applied in order.

    ``C = C_k ... C_1``, ``C_i = R_z(yaw_i) R_y(pitch_i) R_x(roll_i)`` (degrees in).
    """
    C = np.eye(3)
    for i, rpy in enumerate(rpy_deg):
        if len(rpy) != 3:
            raise ConfigError(f"mounting_rpy_deg[{i}]", "must be [roll, pitch, yaw] in degrees")
        r, p, y = (math.radians(float(a)) for a in rpy)
        C = _rot_z(y) @ _rot_y(p) @ _rot_x(r) @ C
    return C


# --------------------------------------------------------------------------- time


@dataclass(frozen=True)
class TickSync:
    """IMU tick -> GPS time: ``t_gps_s = tick_ms / 1000 + offset_s + rate * (tick - tick0)
    - logger_delay_s + residual_offset_s``.

    ``offset_s`` and ``rate`` come from the lower envelope of (tag arrival time - tick) over the
    run (or a given constant offset); residuals are arrival minus that line (>= 0 ideally: the
    logger receives a line after it is sampled, in chunks).
    """

    method: str  # 'tag' | 'constant'
    offset_s: float
    rate: float  # dimensionless clock-rate error of the tick against GPS time
    tick0_ms: float
    logger_delay_s: float
    residual_offset_s: float = 0.0
    residual_offset_source: str = "none"
    tag_start_t_gps_s: float | None = None
    n_records: int = 0
    n_samples_mapped: int = 0
    line_end_adjust: str = "none"
    residual_min_s: float = float("nan")
    residual_median_s: float = float("nan")
    residual_p99_s: float = float("nan")
    residual_max_s: float = float("nan")
    envelope_fit_rms_s: float = float("nan")
    estimates: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def rate_ppm(self) -> float:
        return self.rate * 1e6

    def t_gps_s(self, tick_ms: FloatArray) -> FloatArray:
        tick = np.asarray(tick_ms, np.float64)
        return (tick * 1e-3 + self.offset_s + self.rate * (tick - self.tick0_ms) * 1e-3
                - self.logger_delay_s + self.residual_offset_s)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "method": self.method,
            "offset_s": self.offset_s,
            "rate_ppm": self.rate_ppm,
            "tick0_ms": self.tick0_ms,
            "logger_delay_s": self.logger_delay_s,
            "residual_offset_s": self.residual_offset_s,
            "residual_offset_source": self.residual_offset_source,
            "total_latency_s": self.logger_delay_s - self.residual_offset_s,
            "formula": "t_gps_s = tick_ms/1000 + offset_s + rate_ppm*1e-6*(tick_ms - tick0_ms)"
                       "/1000 - logger_delay_s + residual_offset_s",
        }
        if self.method == "tag":
            assert self.tag_start_t_gps_s is not None
            out.update({
                "tag_start_t_gps_s": self.tag_start_t_gps_s,
                "tag_start_gpst": t_gps_s_to_gpst_calendar(self.tag_start_t_gps_s)
                .isoformat(timespec="milliseconds"),
                "n_tag_records": self.n_records,
                "n_samples_mapped": self.n_samples_mapped,
                "line_end_adjust": self.line_end_adjust,
                "arrival_minus_envelope_s": {
                    "min": self.residual_min_s, "median": self.residual_median_s,
                    "p99": self.residual_p99_s, "max": self.residual_max_s,
                },
                "envelope_fit_rms_s": self.envelope_fit_rms_s,
            })
        out["time_offset_estimates"] = self.estimates
        return out


def tag_arrival_t_gps_s(
    line_end_offsets: npt.ArrayLike, tag: TimeTag, line_ends_before: npt.ArrayLike | None = None,
) -> FloatArray:
    """GPS arrival time of each line: the first tag record whose byte count covers its end.

    ``line_ends_before[i]`` is added to the line's end offset to get the position in the file
    the tag counted (the number of line ends up to and including line i when the tag counted a
    CRLF original of this LF file; None when the tag counted this file). NaN where the tag
    ended before the line.
    """
    pos = np.asarray(line_end_offsets, np.int64)
    if line_ends_before is not None:
        pos = pos + np.asarray(line_ends_before, np.int64)
    counts = tag.byte_offset.astype(np.int64)
    k = np.searchsorted(counts, pos, side="left")
    out = np.full(pos.size, np.nan)
    ok = k < counts.size
    out[ok] = tag.t_gps_s[k[ok]]
    return out


def tick_sync_from_tag(
    tick_ms: FloatArray,
    arrival_t_gps_s: FloatArray,
    *,
    tag: TimeTag,
    logger_delay_s: float = 0.0,
    window_s: float = 10.0,
    line_end_adjust: str = "none",
) -> TickSync:
    """Fit tick -> GPS time to the lower envelope of (arrival - tick).

    The arrival is at or after the sampling (the logger writes in chunks), so the minimum of
    each ``window_s`` window lies closest to the fixed part of the latency; a straight line
    through the window minima (two passes, minima more than 3 MAD above the first line dropped)
    gives offset and rate.
    """
    tick = np.asarray(tick_ms, np.float64)
    arr = np.asarray(arrival_t_gps_s, np.float64)
    ok = np.isfinite(arr)
    if np.count_nonzero(ok) < 10:
        raise ProcessingError(
            f"only {int(np.count_nonzero(ok))} IMU lines are covered by the time tags: "
            "the .tag file does not belong to this log")
    tick0 = float(tick[ok][0])
    x_s = (tick[ok] - tick0) * 1e-3
    d_s = arr[ok] - tick[ok] * 1e-3
    win = np.floor(x_s / window_s).astype(np.int64)
    starts = np.flatnonzero(np.r_[True, np.diff(win) != 0])
    ends = np.r_[starts[1:], win.size]
    mx = np.empty(starts.size)
    md = np.empty(starts.size)
    for j, (a, b) in enumerate(zip(starts, ends, strict=True)):
        i = a + int(np.argmin(d_s[a:b]))
        mx[j], md[j] = x_s[i], d_s[i]
    keep = np.ones(mx.size, bool)
    if mx.size >= 2:
        for _ in range(2):
            c = np.polyfit(mx[keep], md[keep], 1)
            r = md - np.polyval(c, mx)
            mad = float(np.median(np.abs(r[keep] - np.median(r[keep])))) + 1e-4
            keep = r <= 3.0 * 1.4826 * mad
            if np.count_nonzero(keep) < 2:
                keep[:] = True
                break
        slope, icpt = np.polyfit(mx[keep], md[keep], 1)
    else:
        slope, icpt = 0.0, float(md[0])
    fit_rms = float(np.sqrt(np.mean((md[keep] - (icpt + slope * mx[keep])) ** 2)))
    res = d_s - (icpt + slope * x_s)
    return TickSync(
        method="tag", offset_s=float(icpt), rate=float(slope), tick0_ms=tick0,
        logger_delay_s=float(logger_delay_s), tag_start_t_gps_s=tag.start_t_gps_s,
        n_records=int(tag.tick_ms.size), n_samples_mapped=int(np.count_nonzero(ok)),
        line_end_adjust=line_end_adjust,
        residual_min_s=float(res.min()), residual_median_s=float(np.median(res)),
        residual_p99_s=float(np.percentile(res, 99)), residual_max_s=float(res.max()),
        envelope_fit_rms_s=fit_rms,
    )


def _line_end_adjustment(log: ImuLog, raw: bytes, tag: TimeTag, mode: str) -> tuple[
        npt.NDArray[np.int64] | None, str]:
    """Line ends to add so positions match the tag's byte counts ('auto' | 'crlf' | 'none')."""
    # newlines up to and including each data line's end
    nl_upto = log.line.copy()
    if raw and not raw.endswith(b"\n"):
        nl_upto[-1] -= 1
    if mode == "none":
        return None, "none"
    if mode == "crlf":
        return nl_upto, "crlf"
    if mode != "auto":
        raise ConfigError("tag_line_ends", f"must be 'auto', 'crlf' or 'none', got {mode!r}")
    if b"\r\n" in raw[:4096]:
        return None, "none"  # the file still has its CRLF ends: offsets match the tag's counts
    last = int(tag.byte_offset[-1]) if tag.byte_offset.size else 0
    size = len(raw)
    n_nl = raw.count(b"\n")
    if abs(last - (size + n_nl)) < abs(last - size):
        return nl_upto, "crlf (auto: the tag counted CRLF line ends, this file has LF)"
    return None, "none (auto)"


# --------------------------------------------------------------------------- calibration


def calibrate_imu_log(
    f_b_m_s2: FloatArray, omega_b_rad_s: FloatArray, t_gps_s: FloatArray, lat_deg: float,
    *, min_rest_s: float = 10.0,
) -> CalibratedImu:
    """Rest phase, turn-on biases and levelling of a body-frame IMU, like fusion.calibration.

    The rest phase must last ``min_rest_s`` (10 s; a note says when it is under 30 s).
    Gyros: the rest mean holds bias + earth rate on the axis; the earth rate on a level body
    is (Omega cos lat, 0, -Omega sin lat) with the heading taken as north (it is unknown at rest
    with one antenna; the horizontal part is <= 0.004 deg/s). ``omega_z_nav`` = gyro z minus its
    rest mean: the earth rate is removed exactly once. Accelerometers: the rest mean minus
    (0, 0, -1) g is removed (x/y: bias and tilt together, not separable at rest).
    """
    f_g_raw = np.asarray(f_b_m_s2, np.float64) / G_M_S2
    w_deg = np.degrees(np.asarray(omega_b_rad_s, np.float64))
    t = np.asarray(t_gps_s, np.float64)
    rate_hz = float((t.size - 1) / (t[-1] - t[0])) if t.size > 1 else 1.0
    rest = detect_rest_phase(f_g_raw, w_deg[:, 2], rate_hz, min_rest_s=min_rest_s)
    sl = slice(rest.start_idx, rest.end_idx)
    duration_s = float(t[rest.end_idx] - t[rest.start_idx])
    rest = RestPhase(start_idx=rest.start_idx, end_idx=rest.end_idx, duration_s=duration_s)
    f_rest_mean = f_g_raw[sl].mean(axis=0)
    f_bias = f_rest_mean - np.array([0.0, 0.0, -1.0])
    f_g = f_g_raw - f_bias
    lat = math.radians(lat_deg)
    earth_deg_s = np.degrees(EARTH_RATE_RAD_S) * np.array([math.cos(lat), 0.0, -math.sin(lat)])
    w_rest_mean = w_deg[sl].mean(axis=0)
    w_bias = w_rest_mean - earth_deg_s
    omega = w_deg - w_bias
    omega_z_nav_rad_s = np.radians(w_deg[:, 2] - w_rest_mean[2])
    roll_deg = math.degrees(math.atan2(-f_rest_mean[1], -f_rest_mean[2]))
    pitch_deg = math.degrees(math.atan2(f_rest_mean[0], math.hypot(f_rest_mean[1],
                                                                   f_rest_mean[2])))
    report: dict[str, Any] = {
        "rest": {"start_idx": rest.start_idx, "end_idx": rest.end_idx,
                 "duration_s": duration_s},
        "rest_specific_force_body_g": [float(v) for v in f_rest_mean],
        "rest_specific_force_norm_g": float(np.linalg.norm(f_rest_mean)),
        "rest_tilt_deg": {"roll": roll_deg, "pitch": pitch_deg},
        "accelerometer": {
            ax: {"bias_mg": float(f_bias[i] * 1000.0),
                 "rest_residual_std_mg": float(np.std(f_g[sl, i]) * 1000.0)}
            for i, ax in enumerate("xyz")
        },
        "gyroscope": {
            ax: {"rest_mean_deg_s": float(w_rest_mean[i]), "bias_deg_s": float(w_bias[i]),
                 "earth_rate_on_axis_deg_s": float(earth_deg_s[i]),
                 "rest_residual_std_deg_s": float(np.std(w_deg[sl, i]))}
            for i, ax in enumerate("xyz")
        },
        "notes": [
            "x/y specific force levelled at rest: the rest mean holds bias and the tilt of "
            "where the vehicle stood (rest_tilt_deg), which are not separable at rest",
            "gyro z rest mean holds bias and earth rate; the earth rate is removed once",
            "no temperature channel: temperature_degC is NaN",
        ],
    }
    if duration_s < 30.0:
        report["notes"].append(  # type: ignore[attr-defined]
            f"short rest phase ({duration_s:.0f} s, at least {min_rest_s:.0f} s needed): the "
            "turn-on biases are less certain than after the paper's two minutes; the "
            "augmented model's bias states take up the rest")
    return CalibratedImu(
        f_b_g=f_g, f_b_m_s2=f_g * G_M_S2, omega_b_deg_s=omega,
        omega_z_nav_rad_s=omega_z_nav_rad_s, temperature_degC=np.full(t.size, np.nan),
        rest=rest, report=report,
    )


# --------------------------------------------------------------------------- GPS


def _held_heading(psi_rad: FloatArray) -> FloatArray:
    """Heading with the gaps (standing) filled by the nearest known heading."""
    ok = np.isfinite(psi_rad)
    if not np.any(ok):
        return psi_rad.copy()
    idx = np.flatnonzero(ok)
    nearest = np.interp(np.arange(psi_rad.size), idx, np.arange(idx.size))
    return psi_rad[idx[np.rint(nearest).astype(np.int64)]]


def lever_arm_to_imu(
    tr: GpsTrack, lever_arm_imu_m: Sequence[float], lever_arm_antenna_m: Sequence[float],
) -> tuple[GpsTrack, dict[str, Any]]:
    """Move the track's positions from the antenna to the IMU with the track's heading.

    Lever arms are body-frame (forward, right, down) from the system origin. The horizontal
    part r = antenna - imu is rotated by C_b^n(psi) (eq. (14)) and subtracted; where the
    heading is unknown (standing) the nearest known heading is used.
    """
    r_b = np.asarray(lever_arm_antenna_m, np.float64) - np.asarray(lever_arm_imu_m, np.float64)
    info: dict[str, Any] = {
        "antenna_minus_imu_body_m": [float(v) for v in r_b],
        "horizontal_offset_m": float(np.hypot(r_b[0], r_b[1])),
    }
    if np.hypot(r_b[0], r_b[1]) == 0.0:
        info["corrected"] = False
        return tr, info
    psi = _held_heading(tr.psi_rad)
    c, s = np.cos(psi), np.sin(psi)
    dn = c * r_b[0] - s * r_b[1]
    de = s * r_b[0] + c * r_b[1]
    p = tr.p_ned_m.copy()
    good = np.isfinite(psi)
    p[good, 0] -= dn[good]
    p[good, 1] -= de[good]
    p[good, 2] -= r_b[2]
    info["corrected"] = True
    info["n_epochs_without_heading"] = int(np.count_nonzero(~good))
    return dataclasses.replace(tr, p_ned_m=p), info


_SLOPE_NOTES = {
    "attitude": "here the specific force is levelled with roll and pitch from the gyros, held "
                "to the GPS grade (fusion.slopes.compensate_attitude); what remains is the "
                "attitude error (about gyro bias x attitude_tau_s) and the accelerometer biases",
    "gps_grade": "here only g sin(grade) is removed from f_x, with the grade from the GPS "
                 "heights: a ramp entered within a few seconds, the suspension pitch and the "
                 "cross slope remain",
    "none": "here nothing is compensated (pitch_compensation 'none')",
}

# --------------------------------------------------------------------------- upload spec


_SPEC_KEYS = {
    "columns", "acc_unit", "gyro_unit", "delimiter", "has_header", "mounting_rpy_deg",
    "time_source", "time_offset_s", "logger_delay_s", "residual_offset", "offset_course_from",
    "tag_line_ends", "base_llh", "lever_arm_imu_m", "lever_arm_antenna_m", "gps_velocity",
    "pitch_compensation", "grade_every_s", "attitude_tau_s", "grade_causal",
}


@dataclass(frozen=True)
class ImuLogSpec:
    """The upload form of a timestamped IMU log (JSON-able; ``from_dict`` validates).

    columns        {"ax": 0, ..., "gz": 5, "tick_ms": 6} (0-based; tick_ms or time_s)
    acc_unit       "g" | "m_s2";  gyro_unit "deg_s" | "rad_s"
    mounting_rpy_deg  [[roll, pitch, yaw], ...] degrees, IMU axes -> body, applied in order
    time_source    "tag" (an RTKLIB .tag file comes with the log) | "offset"
    time_offset_s  GPS time of tick 0 in t_gps_s (time_source "offset")
    logger_delay_s the logger's known latency, subtracted
    residual_offset "estimate" (from the yaw rate) | a number of seconds (added) | 0
    offset_course_from "positions" | "velocity": the GPS course the estimate is taken against
    pitch_compensation "none" | "gps_grade" (f_x -= g sin(grade), grade from the GPS heights
                   of epochs grade_every_s apart) | "attitude" (roll and pitch from the three
                   gyros held to that grade with time constant attitude_tau_s; the specific
                   force is levelled: fusion.slopes)
    grade_causal   false (central grade, looks grade_every_s ahead) | true (the last interval's
                   grade, held: only epochs already received, as a real-time filter)
    """

    columns: dict[str, int]
    acc_unit: str = "g"
    gyro_unit: str = "deg_s"
    delimiter: str | None = None
    has_header: bool = False
    mounting_rpy_deg: tuple[tuple[float, float, float], ...] = ()
    time_source: str = "tag"
    time_offset_s: float | None = None
    logger_delay_s: float = 0.0
    residual_offset: str | float = "estimate"
    offset_course_from: str = "positions"
    tag_line_ends: str = "auto"
    base_llh: tuple[float, float, float] | None = None
    lever_arm_imu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lever_arm_antenna_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gps_velocity: str = "solution"
    pitch_compensation: str = "attitude"
    grade_every_s: float = 4.0
    attitude_tau_s: float = 10.0
    grade_causal: bool = False

    @staticmethod
    def _num(key: str, v: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(key, f"must be a finite number, got {v!r}")
        if not lo <= float(v) <= hi:
            raise ConfigError(key, f"must be within [{lo:g}, {hi:g}], got {v!r}")
        return float(v)

    @classmethod
    def _triple(cls, key: str, v: Any, lo: float = -math.inf, hi: float = math.inf,
                ) -> tuple[float, float, float]:
        if not isinstance(v, list | tuple) or len(v) != 3:
            raise ConfigError(key, f"must be a list of 3 numbers, got {v!r}")
        a, b, c = (cls._num(f"{key}[{i}]", x, lo, hi) for i, x in enumerate(v))
        return (a, b, c)

    @classmethod
    def _choice(cls, key: str, v: Any, allowed: Sequence[str]) -> str:
        if v not in allowed:
            raise ConfigError(key, f"must be one of {', '.join(map(repr, allowed))}, got {v!r}")
        return str(v)

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> ImuLogSpec:
        if not isinstance(doc, Mapping):
            raise ConfigError("imu_log", "must be an object")
        unknown = sorted(set(doc) - _SPEC_KEYS)
        if unknown:
            raise ConfigError(unknown[0], f"unknown key; allowed: {', '.join(sorted(_SPEC_KEYS))}")
        if "columns" not in doc:
            raise ConfigError("columns", "required: which column holds what")
        cols = doc["columns"]
        if not isinstance(cols, Mapping) or not cols:
            raise ConfigError("columns", "must be an object of column key -> 0-based index")
        columns: dict[str, int] = {}
        for k, v in cols.items():
            if k not in COLUMN_KEYS:
                raise ConfigError(f"columns.{k}", f"unknown column; allowed: "
                                  f"{', '.join(COLUMN_KEYS)}")
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"columns.{k}", f"must be an integer >= 0, got {v!r}")
            columns[k] = v
        for k in ("ax", "ay", "az", "gx", "gy", "gz"):
            if k not in columns:
                raise ConfigError(f"columns.{k}", "required")
        if "tick_ms" not in columns and "time_s" not in columns:
            raise ConfigError("columns.tick_ms", "declare tick_ms or time_s")
        if len(set(columns.values())) != len(columns):
            raise ConfigError("columns", "two keys share a column index")
        kw: dict[str, Any] = {"columns": columns}
        if "acc_unit" in doc:
            kw["acc_unit"] = cls._choice("acc_unit", doc["acc_unit"], ("g", "m_s2"))
        if "gyro_unit" in doc:
            kw["gyro_unit"] = cls._choice("gyro_unit", doc["gyro_unit"], ("deg_s", "rad_s"))
        if doc.get("delimiter") is not None:
            d = doc["delimiter"]
            if d not in (",", ";", "\t", " "):
                raise ConfigError("delimiter", f"must be ',', ';', tab or space, got {d!r}")
            kw["delimiter"] = d
        if "has_header" in doc:
            if not isinstance(doc["has_header"], bool):
                raise ConfigError("has_header", "must be true or false")
            kw["has_header"] = doc["has_header"]
        if "mounting_rpy_deg" in doc:
            m = doc["mounting_rpy_deg"]
            if not isinstance(m, list | tuple):
                raise ConfigError("mounting_rpy_deg", "must be a list of [roll, pitch, yaw]")
            kw["mounting_rpy_deg"] = tuple(
                cls._triple(f"mounting_rpy_deg[{i}]", r, -360.0, 360.0) for i, r in enumerate(m))
        ts = cls._choice("time_source", doc.get("time_source", "tag"), ("tag", "offset"))
        kw["time_source"] = ts
        if ts == "offset":
            if doc.get("time_offset_s") is None:
                raise ConfigError("time_offset_s", "required when time_source is 'offset'")
            kw["time_offset_s"] = cls._num("time_offset_s", doc["time_offset_s"])
        elif doc.get("time_offset_s") is not None:
            raise ConfigError("time_offset_s", "only with time_source 'offset'")
        if "logger_delay_s" in doc:
            kw["logger_delay_s"] = cls._num("logger_delay_s", doc["logger_delay_s"], -10.0, 10.0)
        if "residual_offset" in doc:
            r = doc["residual_offset"]
            kw["residual_offset"] = "estimate" if r == "estimate" else cls._num(
                "residual_offset", r, -10.0, 10.0)
        if "offset_course_from" in doc:
            kw["offset_course_from"] = cls._choice("offset_course_from",
                                                   doc["offset_course_from"],
                                                   ("positions", "velocity"))
        if "tag_line_ends" in doc:
            kw["tag_line_ends"] = cls._choice("tag_line_ends", doc["tag_line_ends"],
                                              ("auto", "crlf", "none"))
        if doc.get("base_llh") is not None:
            b = cls._triple("base_llh", doc["base_llh"])
            cls._num("base_llh[0]", b[0], -90.0, 90.0)
            cls._num("base_llh[1]", b[1], -180.0, 360.0)
            kw["base_llh"] = b
        for k in ("lever_arm_imu_m", "lever_arm_antenna_m"):
            if k in doc:
                kw[k] = cls._triple(k, doc[k], -100.0, 100.0)
        if "gps_velocity" in doc:
            kw["gps_velocity"] = cls._choice("gps_velocity", doc["gps_velocity"],
                                             ("solution", "positions"))
        if "pitch_compensation" in doc:
            kw["pitch_compensation"] = cls._choice("pitch_compensation",
                                                   doc["pitch_compensation"],
                                                   PITCH_COMPENSATIONS)
        if "grade_every_s" in doc:
            kw["grade_every_s"] = cls._num("grade_every_s", doc["grade_every_s"], 0.01, 60.0)
        if "grade_causal" in doc:
            if not isinstance(doc["grade_causal"], bool):
                raise ConfigError("grade_causal", f"must be true or false, got "
                                                  f"{doc['grade_causal']!r}")
            kw["grade_causal"] = doc["grade_causal"]
        if "attitude_tau_s" in doc:
            kw["attitude_tau_s"] = cls._num("attitude_tau_s", doc["attitude_tau_s"], 0.5, 600.0)
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["mounting_rpy_deg"] = [list(r) for r in self.mounting_rpy_deg]
        for k in ("base_llh", "lever_arm_imu_m", "lever_arm_antenna_m"):
            d[k] = list(d[k]) if d[k] is not None else None
        return d


def load_imu_log_spec(spec: ImuLogSpec, imu_csv: Path | str, pos: Path | str,
                      tag: Path | str | None = None, **kw: Any) -> Preprocessed:
    """``load_imu_log_recording`` driven by an upload spec."""
    if spec.time_source == "tag" and tag is None:
        raise ConfigError("time_source", "'tag' needs the .tag file of the IMU log")
    res = spec.residual_offset
    return load_imu_log_recording(
        imu_csv, pos, columns=spec.columns, acc_unit=spec.acc_unit, gyro_unit=spec.gyro_unit,
        delimiter=spec.delimiter, has_header=spec.has_header,
        mounting_rpy_deg=spec.mounting_rpy_deg,
        tag=tag if spec.time_source == "tag" else None, time_offset_s=spec.time_offset_s,
        logger_delay_s=spec.logger_delay_s, estimate_offset=True,
        residual_offset_s=None if res == "estimate" else float(res),
        offset_course_from=spec.offset_course_from, tag_line_ends=spec.tag_line_ends,
        base_llh=spec.base_llh, lever_arm_imu_m=spec.lever_arm_imu_m,
        lever_arm_antenna_m=spec.lever_arm_antenna_m, gps_velocity=spec.gps_velocity,
        pitch_compensation=spec.pitch_compensation, grade_every_s=spec.grade_every_s,
        attitude_tau_s=spec.attitude_tau_s, grade_causal=spec.grade_causal, **kw)


# --------------------------------------------------------------------------- loader


def _estimates(
    t_imu_s: FloatArray, omega_z_rad_s: FloatArray, sol: PosSolution, base_llh: Sequence[float],
) -> dict[str, TimeOffsetEstimate | str]:
    """Residual-offset estimates against the position- and the velocity-derived course."""
    from fusion.gps import to_local_ned

    out: dict[str, TimeOffsetEstimate | str] = {}
    p = to_local_ned(sol.lat_deg, sol.lon_deg, sol.h_m, base_llh)
    try:
        out["positions"] = estimate_time_offset(
            t_imu_s, omega_z_rad_s, course_rate_from_positions(sol.t_gps_s, p[:, 0], p[:, 1]))
    except ProcessingError as exc:
        out["positions"] = exc.message
    if sol.v_n_m_s is not None and sol.v_e_m_s is not None:
        try:
            out["velocity"] = estimate_time_offset(
                t_imu_s, omega_z_rad_s,
                course_rate_from_velocity(sol.t_gps_s, sol.v_n_m_s, sol.v_e_m_s))
        except ProcessingError as exc:
            out["velocity"] = exc.message
    return out


def load_imu_log_recording(
    imu_csv: Path | str,
    pos: Path | str,
    *,
    columns: dict[str, int],
    acc_unit: str = "g",
    gyro_unit: str = "deg_s",
    mounting_rpy_deg: Sequence[Sequence[float]] = (),
    tag: Path | str | None = None,
    time_offset_s: float | None = None,
    logger_delay_s: float = 0.0,
    estimate_offset: bool = True,
    residual_offset_s: float | None = None,
    offset_course_from: str = "positions",
    tag_line_ends: str = "auto",
    base_llh: Sequence[float] | None = None,
    lever_arm_imu_m: Sequence[float] = (0.0, 0.0, 0.0),
    lever_arm_antenna_m: Sequence[float] = (0.0, 0.0, 0.0),
    gps_velocity: str = "solution",
    pitch_compensation: str = "attitude",
    grade_every_s: float = 4.0,
    attitude_tau_s: float = 10.0,
    grade_causal: bool = False,
    delimiter: str | None = None,
    has_header: bool = False,
    display_names: Mapping[str, str] | None = None,
    preloaded: Mapping[str, Any] | None = None,
) -> Preprocessed:
    """A timestamped IMU CSV + a single-antenna RTKLIB .pos -> ``Preprocessed``.

    Time: ``tag`` (RTKLIB .tag of the IMU log) or ``time_offset_s`` (t_gps_s of tick 0, or of
    time_s 0) is required; ``logger_delay_s`` is subtracted. The residual offset is
    ``residual_offset_s`` when given, else (``estimate_offset``) the yaw-rate estimate against
    the course from ``offset_course_from`` ('positions' | 'velocity'), else 0. Both estimates
    are reported when the solution has velocity columns.
    GPS: the .pos becomes the 'carrier_phase' track; ``gps_velocity='positions'`` ignores the
    solution's velocity columns (their course lags the positions on drive_0708); with lever
    arms given the positions are moved from the antenna to the IMU.
    Slopes: ``pitch_compensation='gps_grade'`` removes g sin(grade) from f_x
    (``compensate_grade``); ``'attitude'`` levels the specific force with roll and pitch from
    the gyros, held to that grade (``compensate_attitude``, time constant ``attitude_tau_s``).
    ``preloaded``: {"imu": ImuLog, "imu_bytes": bytes, "pos": PosSolution, "tag": TimeTag}
    already read (``fusion.imulog_bundle``); the paths then only name the files.
    """
    names = dict(display_names or {})
    pl = dict(preloaded or {})
    imu_path, pos_path = Path(imu_csv), Path(pos)
    imu_name = names.get("imu", imu_path.name)
    pos_name = names.get("pos", pos_path.name)
    if offset_course_from not in ("positions", "velocity"):
        raise ConfigError("offset_course_from", "must be 'positions' or 'velocity'")
    if gps_velocity not in ("solution", "positions"):
        raise ConfigError("gps_velocity", "must be 'solution' or 'positions'")
    if pitch_compensation not in PITCH_COMPENSATIONS:
        raise ConfigError("pitch_compensation", f"must be one of {PITCH_COMPENSATIONS}, got "
                                                f"{pitch_compensation!r}")
    mount = mounting_matrix(mounting_rpy_deg)
    log = pl["imu"] if "imu" in pl else read_imu_csv(
        imu_path, columns=columns, acc_unit=acc_unit, gyro_unit=gyro_unit, delimiter=delimiter,
        has_header=has_header, display_name=imu_name)
    sol = pl["pos"] if "pos" in pl else read_pos(pos_path, display_name=pos_name)
    if sol.n_epochs < 3:
        raise ProcessingError(f"{sol.n_epochs} epochs: too few", file=pos_name)
    tick = log.tick_ms if log.tick_ms is not None else (
        None if log.time_s is None else log.time_s * 1e3)
    assert tick is not None  # read_imu_csv requires one of them
    steps = np.diff(tick)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise InputFormatError("the tick does not advance from the previous sample",
                               file=imu_name, line=int(log.line[i]),
                               field="tick_ms" if log.tick_ms is not None else "time_s")

    # --- time base
    if tag is not None:
        tag_path = Path(tag)
        tag_name = names.get("tag", tag_path.name)
        tt = pl["tag"] if "tag" in pl else read_timetag(tag_path, display_name=tag_name)
        raw = pl["imu_bytes"] if "imu_bytes" in pl else imu_path.read_bytes()
        adjust, how = _line_end_adjustment(log, raw, tt, tag_line_ends)
        arrival = tag_arrival_t_gps_s(log.line_end_offsets, tt, adjust)
        try:
            sync = tick_sync_from_tag(tick, arrival, tag=tt, logger_delay_s=logger_delay_s,
                                      line_end_adjust=how)
        except ProcessingError as exc:
            raise ProcessingError(exc.message, file=tag_name) from exc
    elif time_offset_s is not None:
        sync = TickSync(method="constant", offset_s=float(time_offset_s), rate=0.0,
                        tick0_ms=float(tick[0]), logger_delay_s=float(logger_delay_s))
    else:
        raise ConfigError("time_source", "give the IMU log's .tag file or time_offset_s")

    f_b = log.f_imu_m_s2 @ mount.T
    w_b = log.omega_imu_rad_s @ mount.T
    t0 = sync.t_gps_s(tick)
    overlap = (sol.t_gps_s >= t0[0]) & (sol.t_gps_s <= t0[-1])
    if not np.any(overlap):
        raise ProcessingError(
            f"the solution ({sol.t_gps_s[0]:.0f}..{sol.t_gps_s[-1]:.0f} s GPS) does not overlap "
            f"the IMU log ({t0[0]:.0f}..{t0[-1]:.0f} s GPS)", file=pos_name)
    if base_llh is None:
        base = sol.ref_llh if sol.ref_llh is not None else (
            float(sol.lat_deg[0]), float(sol.lon_deg[0]), float(sol.h_m[0]))
        base_src = "pos header ref pos" if sol.ref_llh is not None else "first epoch"
    else:
        base = (float(base_llh[0]), float(base_llh[1]), float(base_llh[2]))
        base_src = "given"

    # --- residual offset: the gyro z (bias irrelevant to the correlation) vs the course rate
    est: dict[str, TimeOffsetEstimate | str] = {}
    if estimate_offset:
        est = _estimates(t0, w_b[:, 2], sol, base)
    if residual_offset_s is not None:
        sync = dataclasses.replace(sync, residual_offset_s=float(residual_offset_s),
                                   residual_offset_source="given")
    elif estimate_offset:
        chosen = est.get(offset_course_from)
        if not isinstance(chosen, TimeOffsetEstimate):
            raise ProcessingError(f"cannot estimate the IMU time offset: {chosen}",
                                  file=pos_name)
        sync = dataclasses.replace(sync, residual_offset_s=chosen.offset_s,
                                   residual_offset_source=f"estimate vs {offset_course_from}"
                                                          "-derived course")
    est_dict: dict[str, Any] = {
        k: (v.to_dict() if isinstance(v, TimeOffsetEstimate) else {"error": v})
        for k, v in est.items()}
    if isinstance(est.get("positions"), TimeOffsetEstimate) and isinstance(
            est.get("velocity"), TimeOffsetEstimate):
        ep, ev = est["positions"], est["velocity"]
        assert isinstance(ep, TimeOffsetEstimate) and isinstance(ev, TimeOffsetEstimate)
        est_dict["velocity_lag_behind_positions_s"] = ev.offset_s - ep.offset_s
    sync = dataclasses.replace(sync, estimates=est_dict)
    t_gps_s = sync.t_gps_s(tick)

    # --- calibration
    try:
        imu = calibrate_imu_log(f_b, w_b, t_gps_s, base[0])
    except ProcessingError as exc:
        raise ProcessingError(exc.message, file=imu_name) from exc
    imu.report["mounting"] = {
        "rpy_deg_in_order": [list(map(float, r)) for r in mounting_rpy_deg],
        "composition": "C_b_imu = C_k ... C_1, C_i = Rz(yaw) Ry(pitch) Rx(roll); v_b = C v_imu",
        "C_b_imu": mount.tolist(),
    }

    # --- GPS
    sol_for_track = sol if gps_velocity == "solution" else dataclasses.replace(
        sol, v_n_m_s=None, v_e_m_s=None, v_u_m_s=None)
    tr = single_antenna_track(sol_for_track, base)
    tr, lever = lever_arm_to_imu(tr, lever_arm_imu_m, lever_arm_antenna_m)
    attitude = None
    if pitch_compensation == "gps_grade":
        imu, _ = compensate_grade(imu, t_gps_s, tr, grade_every_s, causal=grade_causal)
    elif pitch_compensation == "attitude":
        imu, _, attitude = compensate_attitude(imu, t_gps_s, tr, grade_every_s, attitude_tau_s,
                                               causal=grade_causal)
    check = residual_yaw(imu.f_b_m_s2, imu.omega_z_nav_rad_s,
                         thinned_speed_m_s(t_gps_s, tr, grade_every_s), t_gps_s)
    imu.report["mounting_check"] = check
    if check.get("significant"):
        imu.report["notes"].append(check["note"])  # type: ignore[attr-defined]
    tracks = {"carrier_phase": tr}
    gps_rep = {"carrier_phase": tr.to_dict()}
    gps_rep["carrier_phase"].update({
        "source": "single-antenna RTKLIB solution (RTK), under the key 'carrier_phase' "
                  "(FilterConfig.gps_solution allows 'carrier_phase' | 'pseudorange')",
        "pos_mode": sol.pos_mode,
        "heading": "course from the " + ("solution's velocity columns" if gps_velocity ==
                                         "solution" else "positions (spline)") + " while moving",
        "lever_arm": lever,
        "base_llh_source": base_src,
    })

    # --- report and series
    n = log.n_samples
    week0, sow0 = t_gps_s_to_week_sow(t_gps_s[0])
    dt = np.diff(t_gps_s)
    run = RunMeta(
        sample_rate_hz=float((n - 1) / (t_gps_s[-1] - t_gps_s[0])), daq_file=imu_path.name,
        daq_encoding="imu_csv", daq_channels=("acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y",
                                              "gyro_z"),
        calibration_file="", gps_files={"carrier_phase": {"antenna_1": pos_path.name}},
        marker_utc=datetime.fromtimestamp(0, UTC), base_llh=base, antenna_baseline_m=None,
        antenna_1_to_2_azimuth_in_body_deg=0.0, imu_at_baseline_centre=False,
        root=imu_path.parent, source=imu_name,
        extra={"kind": "imu_log", "tag_file": None if tag is None else Path(tag).name},
    )
    report: dict[str, Any] = {
        "recording": {
            "kind": "imu_log",
            "imu_file": imu_name, "pos_file": pos_name,
            "tag_file": None if tag is None else names.get("tag", Path(tag).name),
            "n_samples": int(n),
            "duration_s": float(t_gps_s[-1] - t_gps_s[0]),
            "start_t_gps_s": float(t_gps_s[0]),
            "start_gps_week": int(week0),
            "start_gps_sow": float(sow0),
            "sample_rate_hz": run.sample_rate_hz,
            "sample_interval_s": {"min": float(dt.min()), "median": float(np.median(dt)),
                                  "max": float(dt.max())},
            "base_llh": list(base),
            "gps_solutions": ["carrier_phase"],
            "fusion_version": __version__,
        },
        "sync": sync.to_dict(),
        "calibration": imu.report,
        "gps": gps_rep,
        "notes": [
            "the 2-D model (eq. 3) assumes level driving: on slopes the pitch leaks gravity "
            "(g sin(pitch), 0.17 m/s^2 per degree) into the x accelerometer and the roll into y; "
            + _SLOPE_NOTES[pitch_compensation],
            "the vertical motion is not modelled: positions and velocities are horizontal",
            "heading from one antenna is the course over ground: unknown at rest, and off by "
            "the side slip in turns",
            "the RTK solution is both the aiding and the reference: score only at withheld "
            "epochs (fusion.imulog.score_withheld)",
        ],
    }
    imu_series: dict[str, FloatArray] = {"t_gps_s": t_gps_s, "tick_ms": np.asarray(tick)}
    for i, ax in enumerate("xyz"):
        imu_series[f"f_{ax}_m_s2"] = imu.f_b_m_s2[:, i]
        imu_series[f"omega_{ax}_deg_s"] = imu.omega_b_deg_s[:, i]
    imu_series["temperature_degC"] = imu.temperature_degC
    if attitude is not None:
        imu_series["roll_deg"] = np.degrees(attitude.roll_rad)
        imu_series["pitch_deg"] = np.degrees(attitude.pitch_rad)
    series: dict[str, dict[str, FloatArray]] = {"imu": imu_series,
                                                "gps_carrier_phase": track_series(tr)}
    return Preprocessed(run=run, sync=sync,
                        t_gps_s=t_gps_s, imu=imu, tracks=tracks, report=report, series=series)


# --------------------------------------------------------------------------- evaluation


def with_noisy_track(pre: Preprocessed, sigma_m: float, seed: int = 1,
                     kind: str = "carrier_phase") -> Preprocessed:
    """A copy of ``pre`` whose track positions carry white noise (sigma_m per axis, seeded).

    The velocity is left as it was (only the positions are degraded); the reported sd becomes
    at least sigma_m.
    """
    tr = pre.tracks[kind]
    rng = np.random.default_rng(seed)
    p = tr.p_ned_m.copy()
    p[:, :2] += rng.normal(0.0, sigma_m, (p.shape[0], 2))
    noisy = dataclasses.replace(tr, p_ned_m=p, sd_n_m=np.maximum(tr.sd_n_m, sigma_m),
                                sd_e_m=np.maximum(tr.sd_e_m, sigma_m))
    tracks = dict(pre.tracks)
    tracks[kind] = noisy
    report = dict(pre.report)
    report["degraded"] = {"track": kind, "position_noise_sigma_m": sigma_m, "seed": seed}
    return dataclasses.replace(pre, tracks=tracks, report=report)


def score_withheld(
    pre: Preprocessed, sol: Solution, *, reference: Preprocessed | None = None,
    kind: str = "carrier_phase", min_speed_m_s: float = 1.0, fixed_only: bool = True,
    estimate: str = "fused",
) -> dict[str, Any]:
    """Horizontal error of the fused track at the GPS epochs NOT used for updates, while driving.

    The reference is ``reference``'s track (default ``pre``'s; pass the clean recording when
    ``pre`` carries a degraded track). The fused solution is interpolated linearly to the epoch
    times (100 Hz: the interpolation error is below a millimetre at 16 m/s). Epochs before the
    filter starts or after the IMU ends are not scored. ``estimate``: "fused" (the smoothed
    track when the solution was smoothed, else the forward one) or "forward" (the forward
    filter of a smoothed solution).
    """
    if estimate not in ("fused", "forward"):
        raise ConfigError("estimate", f"must be 'fused' or 'forward', got {estimate!r}")
    if estimate == "forward" and "forward_north_m" not in sol.series:
        estimate = "fused"  # not smoothed: the fused track is the forward filter
    ref_tr = (reference or pre).tracks[kind]
    s = sol.series
    return withheld_errors(
        ref_tr, sol.gps["t_gps_s"][sol.gps["used"] > 0.5], s["t_gps_s"],
        s[f"{estimate}_north_m"], s[f"{estimate}_east_m"],
        float(sol.metrics.get("filter_start_t_gps_s", s["t_gps_s"][0])),
        ins_north_m=s["ins_north_m"], ins_east_m=s["ins_east_m"],
        min_speed_m_s=min_speed_m_s, fixed_only=fixed_only)
