"""Timestamped IMU log + single-antenna RTKLIB solution -> ``Preprocessed`` (docs/real-data.md).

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
       yaw rate (``fusion.timing.timeoffset``) or given.
    4. Rest phase and biases (``calibrate_imu_log``), like ``fusion.sensors.calibration``: gyro rest
       means hold bias + earth rate (removed once), x/y specific force levelled at rest.
    5. GPS: ``fusion.gnss.track.single_antenna_track`` (heading from the velocity while moving), put
       under the key ``'carrier_phase'`` (FilterConfig.gps_solution knows only 'carrier_phase'
       and 'pseudorange'; an RTK fix is a carrier-phase solution), optionally moved from the
       antenna to the IMU through the lever arm with the current heading.

Evaluation (``score_withheld``): thin the 4 Hz RTK to 1 s / 4 s updates and score the fused
track at every epoch NOT used for an update while driving (speed > 1 m/s).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion import __version__
from fusion.errors import ConfigError, InputFormatError, ProcessingError
from fusion.evaluation.selfcheck import recording_checks
from fusion.formats.imu_log.platform import platform_report, speed_of_solution
from fusion.formats.imu_log.spec import PLATFORMS, ImuLogSpec
from fusion.gnss.lever_arm import lever_arm_to_imu
from fusion.gnss.track import single_antenna_track
from fusion.io import PosSolution, RunMeta, read_imu_csv, read_pos, read_timetag
from fusion.results import Preprocessed, track_series
from fusion.sensors.calibration import CalibratedImu
from fusion.sensors.imu_log_calibration import calibrate_imu_log, gnss_motion_of_solution
from fusion.sensors.mounting import mounting_matrix
from fusion.sensors.mounting_check import residual_yaw
from fusion.sensors.slopes import (
    PITCH_COMPENSATIONS,
    compensate_attitude,
    compensate_grade,
    thinned_speed_m_s,
)
from fusion.timing.ticksync import (
    TickSync,
    line_end_adjustment,
    tag_arrival_t_gps_s,
    tick_sync_from_tag,
)
from fusion.timing.timebase import t_gps_s_to_week_sow
from fusion.timing.timeoffset import (
    TimeOffsetEstimate,
    course_rate_from_positions,
    course_rate_from_velocity,
    estimate_time_offset,
)

FloatArray = npt.NDArray[np.float64]
G_M_S2 = 9.80665

_SLOPE_NOTES = {
    "attitude": "here the specific force is levelled with roll and pitch from the gyros, held "
                "to the GPS grade (fusion.sensors.slopes.compensate_attitude); what remains is the "
                "attitude error (about gyro bias x attitude_tau_s) and the accelerometer biases",
    "gps_grade": "here only g sin(grade) is removed from f_x, with the grade from the GPS "
                 "heights: a ramp entered within a few seconds, the suspension pitch and the "
                 "cross slope remain",
    "none": "here nothing is compensated (pitch_compensation 'none')",
}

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
        attitude_tau_s=spec.attitude_tau_s, grade_causal=spec.grade_causal,
        platform=spec.platform, **kw)


# --------------------------------------------------------------------------- loader


def _level_heading_rate(imu: CalibratedImu, roll_rad: FloatArray, pitch_rad: FloatArray
                        ) -> CalibratedImu:
    """The heading rate of a tilted body for eq. (3): the z-y-x Euler kinematics
    ``psi_dot = (omega_y sin(roll) + omega_z cos(roll)) / cos(pitch)`` with the rest-corrected
    rates (``omega_z_nav``: gyro z minus its rest mean). Level (a car on a road: a few
    degrees) it is the gyro z; a hand-held IMU tilted by 10-20 degrees turns its z axis away
    from the vertical, and the gyro z alone under-reads the turns and mixes in the pitching."""
    w_y = np.radians(imu.omega_b_deg_s[:, 1])
    if not np.all(np.isfinite(w_y)):
        return imu
    psi_dot = ((w_y * np.sin(roll_rad) + imu.omega_z_nav_rad_s * np.cos(roll_rad))
               / np.cos(pitch_rad))
    imu.report["heading_rate"] = (
        "levelled: psi_dot = (omega_y sin(roll) + omega_z cos(roll)) / cos(pitch), roll and "
        "pitch from the attitude filter")
    return dataclasses.replace(imu, omega_z_nav_rad_s=psi_dot)


#: course-rate speed thresholds tried in turn: driving speed, then walking speed
OFFSET_MIN_SPEEDS_M_S = (2.0, 0.5)
#: an estimate whose correlation peak is lower than this is not used (the declared offset is)
OFFSET_MIN_PEAK_CORRELATION = 0.5


def _estimates(
    t_imu_s: FloatArray, omega_z_rad_s: FloatArray, sol: PosSolution, base_llh: Sequence[float],
    min_speed_m_s: float = OFFSET_MIN_SPEEDS_M_S[0],
) -> dict[str, TimeOffsetEstimate | str]:
    """Residual-offset estimates against the position- and the velocity-derived course."""
    from fusion.gnss.track import to_local_ned

    out: dict[str, TimeOffsetEstimate | str] = {}
    p = to_local_ned(sol.lat_deg, sol.lon_deg, sol.h_m, base_llh)
    try:
        out["positions"] = estimate_time_offset(
            t_imu_s, omega_z_rad_s, course_rate_from_positions(
                sol.t_gps_s, p[:, 0], p[:, 1], min_speed_m_s=min_speed_m_s))
    except ProcessingError as exc:
        out["positions"] = exc.message
    if sol.v_n_m_s is not None and sol.v_e_m_s is not None:
        try:
            out["velocity"] = estimate_time_offset(
                t_imu_s, omega_z_rad_s,
                course_rate_from_velocity(sol.t_gps_s, sol.v_n_m_s, sol.v_e_m_s,
                                          min_speed_m_s=min_speed_m_s))
        except ProcessingError as exc:
            out["velocity"] = exc.message
    return out


def _offset_unusable(e: TimeOffsetEstimate | str | None) -> str | None:
    """Why an estimate cannot be used (None: it can)."""
    if e is None:
        return "no course to estimate against"
    if isinstance(e, str):
        return e
    if not np.isfinite(e.offset_s) or not np.isfinite(e.peak_correlation):
        return "the correlation has no finite peak"
    if e.peak_correlation < OFFSET_MIN_PEAK_CORRELATION:
        return (f"the correlation peak {e.peak_correlation:.2f} is below "
                f"{OFFSET_MIN_PEAK_CORRELATION}: the gyro yaw rate does not follow the course")
    edge = float(np.max(np.abs(e.lags_s))) if e.lags_s.size else 0.0
    if edge > 0 and abs(e.offset_s) >= edge - 1e-9:
        return f"the peak {e.offset_s:+.2f} s is at the edge of the +-{edge:g} s search range"
    return None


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
    platform: str | None = None,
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
    Platform: ``platform`` 'vehicle' | 'pedestrian', or None to detect it from the data
    (``fusion.formats.imu_log.platform``); the report's "platform" says which and why.
    ``preloaded``: {"imu": ImuLog, "imu_bytes": bytes, "pos": PosSolution, "tag": TimeTag}
    already read (``fusion.formats.imu_log.bundle``); the paths then only name the files.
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
    if platform is not None and platform not in PLATFORMS:
        raise ConfigError("platform", f"must be one of {PLATFORMS} or null, got {platform!r}")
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
        adjust, how = line_end_adjustment(log, raw, tt, tag_line_ends)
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
    notes: list[str] = list(log.notes)
    # --- platform (before the offset: a walker's yaw leads the path's course)
    plat = platform_report(platform, t0, f_b, sol.t_gps_s, speed_of_solution(sol, base))
    if "note" in plat:
        notes.append(plat["note"])
    on_foot = plat["platform"] == "pedestrian"
    speed_used = OFFSET_MIN_SPEEDS_M_S[0]
    if estimate_offset:
        for speed_used in OFFSET_MIN_SPEEDS_M_S:  # driving speed first, then walking speed
            est = _estimates(t0, w_b[:, 2], sol, base, speed_used)
            if _offset_unusable(est.get(offset_course_from)) is None:
                break
    if residual_offset_s is not None:
        sync = dataclasses.replace(sync, residual_offset_s=float(residual_offset_s),
                                   residual_offset_source="given")
    elif estimate_offset:
        chosen = est.get(offset_course_from)
        why = _offset_unusable(chosen)
        if why is None and on_foot:
            assert isinstance(chosen, TimeOffsetEstimate)
            why = (f"the platform is a pedestrian: the body and a hand-held IMU turn before "
                   f"the path does, so the lag of the yaw rate behind the course "
                   f"({chosen.offset_s:+.3f} s) need not be the clock offset")
        if why is None:
            assert isinstance(chosen, TimeOffsetEstimate)
            sync = dataclasses.replace(sync, residual_offset_s=chosen.offset_s,
                                       residual_offset_source=f"estimate vs {offset_course_from}"
                                                              "-derived course")
            if speed_used != OFFSET_MIN_SPEEDS_M_S[0]:
                notes.append(
                    f"time offset estimated at walking speed (GPS epochs above "
                    f"{speed_used:g} m/s; too few above {OFFSET_MIN_SPEEDS_M_S[0]:g} m/s): "
                    f"{chosen.offset_s:+.3f} +- {chosen.sigma_quoted_s:.3f} s, correlation "
                    f"{chosen.peak_correlation:.2f}")
        else:
            sync = dataclasses.replace(sync, residual_offset_s=0.0,
                                       residual_offset_source="declared ("
                                       + ("pedestrian" if on_foot else "estimate unusable")
                                       + ")")
            notes.append(
                f"the IMU time offset could not be estimated ({why}); the declared offset is "
                f"used (logger_delay_s {logger_delay_s:g} s, no residual offset): an error in it "
                "shifts the IMU against the GPS")
    est_dict: dict[str, Any] = {
        k: (v.to_dict() if isinstance(v, TimeOffsetEstimate) else {"error": v})
        for k, v in est.items()}
    if isinstance(est.get("positions"), TimeOffsetEstimate) and isinstance(
            est.get("velocity"), TimeOffsetEstimate):
        ep, ev = est["positions"], est["velocity"]
        assert isinstance(ep, TimeOffsetEstimate) and isinstance(ev, TimeOffsetEstimate)
        est_dict["velocity_lag_behind_positions_s"] = ev.offset_s - ep.offset_s
    if estimate_offset:
        est_dict["min_speed_m_s"] = speed_used
    sync = dataclasses.replace(sync, estimates=est_dict)
    t_gps_s = sync.t_gps_s(tick)

    # --- calibration
    try:
        imu = calibrate_imu_log(f_b, w_b, t_gps_s, base[0],
                                gnss=gnss_motion_of_solution(sol, base))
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
        imu = _level_heading_rate(imu, attitude.roll_rad, attitude.pitch_rad)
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
        "platform": plat,
        "imu_log": {"skipped_lines": [dict(d) for d in log.skipped_lines],
                    "timing": dict(log.timing)},
        "notes": [*notes,
            "the 2-D model (eq. 3) assumes level driving: on slopes the pitch leaks gravity "
            "(g sin(pitch), 0.17 m/s^2 per degree) into the x accelerometer and the roll into y; "
            + _SLOPE_NOTES[pitch_compensation],
            "the vertical motion is not modelled: positions and velocities are horizontal",
            "heading from one antenna is the course over ground: unknown at rest, and off by "
            "the side slip in turns",
            "the RTK solution is both the aiding and the reference: score only at withheld "
            "epochs (fusion.formats.imu_log.score_withheld)",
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
    # the recording's own figures against its settings (the same checks every solution
    # repeats in metrics.self_checks): shown on the recording page before any solution
    report["warnings"] = recording_checks(report)
    return Preprocessed(run=run, sync=sync,
                        t_gps_s=t_gps_s, imu=imu, tracks=tracks, report=report, series=series)


