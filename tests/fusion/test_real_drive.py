"""Bars of the real-data issue on drive_0708 (skipped when FIELD_DATA_DIR holds none).

Scored at every 4 Hz Q=1 RTK epoch not used for an update while driving (speed > 1 m/s),
``fusion.formats.imu_log.score_withheld``. Measured (scripts/eval_real_drive.py, docs/real-data.md),
augmented filter, positions every 4 s, specific force levelled by the gyro attitude (the
default ``pitch_compensation='attitude'``): smoothed 0.029 m RMS, forward 0.31 m RMS; with the
residual IMU time offset ignored: smoothed 0.139 m; with the GPS grade only: forward 0.67 m;
with no slope compensation: forward 1.13 m. The paper's LKF: forward 1.55 m.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from drive_0708_example import AUGMENTED, MOUNTING_RPY_DEG

from fusion.config import parse_config
from fusion.evaluation.withheld import score_withheld
from fusion.formats.imu_log import (
    load_imu_log_recording,
)
from fusion.pipeline import Preprocessed, solve

COLUMNS = {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6}


def _load(d: Path, **kw: Any) -> Preprocessed:
    return load_imu_log_recording(
        d / "imu_1934.csv", d / "gnss_1934_sf.pos", columns=COLUMNS,
        mounting_rpy_deg=MOUNTING_RPY_DEG, tag=d / "imu_1934.csv.tag",
        logger_delay_s=0.125, lever_arm_imu_m=(0, 0, -0.65),
        lever_arm_antenna_m=(0, -0.05, -0.65), **kw)


@pytest.fixture(scope="module")
def drive(real_drive_dir: Path) -> Preprocessed:
    return _load(real_drive_dir)  # the default: pitch_compensation="attitude"


def _score_4s(pre: Preprocessed, model: str = "augmented") -> dict[str, float]:
    doc: dict[str, Any] = {"model": model, "update": {"every_s": 4},
                           "observations": ["position"], "smoother": True}
    if model == "augmented":
        doc["augmented"] = dict(AUGMENTED)
    sol = solve(pre, parse_config(doc))
    fwd = score_withheld(pre, sol, estimate="forward")
    sm = score_withheld(pre, sol, estimate="fused")
    assert fwd["n_epochs"] > 1500  # 4 Hz epochs while driving, minus the updates
    return {"forward": fwd["rms_m"], "smoothed": sm["rms_m"]}


def test_attitude_reports_the_hill_and_the_ramp(drive: Preprocessed) -> None:
    pc = drive.report["calibration"]["pitch_compensation"]
    assert pc["method"] == "attitude"
    # the RTK heights: about 2 deg RMS of grade; the gyro pitch sees the garage ramp (9 deg)
    assert 1.0 < pc["grade_rms_deg"] < 3.0
    assert 6.0 < pc["pitch_max_deg"] < 15.0
    assert pc["pitch_minus_grade_rms_deg"] < 1.5  # body pitch follows the road
    imu = drive.series["imu"]
    assert {"roll_deg", "pitch_deg"} <= set(imu)


def test_augmented_4s_bars(drive: Preprocessed) -> None:
    r = _score_4s(drive)
    assert r["smoothed"] <= 0.05  # the bar (measured 0.029 m)
    assert r["forward"] <= 0.5  # the bar (measured 0.31 m)
    lkf = _score_4s(drive, "paper_lkf")
    # the paper's LKF, with the same levelled inputs: 0.90 m forward (no bias states)
    assert r["forward"] < 0.4 * lkf["forward"]


def test_default_settings_with_rest_floors(drive: Preprocessed) -> None:
    """The augmented model with its default settings (tuned for the 1998 sample's IMU): the
    floors from this drive's rest phase raise the noise, ZUPT thresholds and acc bias (measured
    forward 0.32 m, smoothed 0.029 m; without the floors 0.60 m and 0.066 m)."""
    doc: dict[str, Any] = {"model": "augmented", "update": {"every_s": 4},
                           "observations": ["position"], "smoother": True}
    sol = solve(drive, parse_config(doc))
    raised = sol.metrics["rest_floors"]["raised"]
    assert {"acc_noise_m_s2_sqrt_hz", "zupt_acc_std_m_s2", "acc_bias_sigma_m_s2"} <= set(raised)
    fwd = score_withheld(drive, sol, estimate="forward")["rms_m"]
    sm = score_withheld(drive, sol)["rms_m"]
    assert fwd <= 0.5 and sm <= 0.05
    # every solution without truth carries the same scores in its metrics (API, dashboard)
    assert sol.metrics["withheld"]["forward"]["rms_m"] == pytest.approx(fwd)
    assert sol.metrics["withheld"]["fused"]["rms_m"] == pytest.approx(sm)
    off = dict(doc, augmented={"noise_floor_from_rest": False})
    sol_off = solve(drive, parse_config(off))
    assert "rest_floors" not in sol_off.metrics
    assert score_withheld(drive, sol_off, estimate="forward")["rms_m"] > 1.5 * fwd


def test_time_offset_matters(real_drive_dir: Path, drive: Preprocessed) -> None:
    ignored = _load(real_drive_dir, residual_offset_s=0.0)
    r_est = _score_4s(drive)
    r_ign = _score_4s(ignored)
    assert r_ign["smoothed"] > 3.0 * r_est["smoothed"]  # measured 0.139 vs 0.029 m


def test_slope_compensation_matters_forward(real_drive_dir: Path, drive: Preprocessed) -> None:
    grade = _score_4s(_load(real_drive_dir, pitch_compensation="gps_grade"))["forward"]
    plain = _score_4s(_load(real_drive_dir, pitch_compensation="none"))["forward"]
    levelled = _score_4s(drive)["forward"]
    assert grade < 0.7 * plain  # measured 0.67 vs 1.13 m
    assert levelled < 0.6 * grade  # measured 0.31 vs 0.67 m


def test_sweep_rows_carry_the_withheld_scores_of_solve(drive: Preprocessed) -> None:
    """A sweep on a recording without truth ranks by what solve reports at the withheld epochs
    (its horizontal_rms_m is against the aiding track itself, updates included)."""
    from fusion.tuning.evaluate import PreparedRecording

    cfg = parse_config({"model": "augmented", "update": {"every_s": 4},
                        "observations": ["position"], "smoother": True})
    row = PreparedRecording(drive).score(cfg)
    sol = solve(drive, cfg)
    assert row["withheld_rms_m"] == pytest.approx(sol.metrics["withheld"]["fused"]["rms_m"],
                                                  rel=1e-9)
    assert row["withheld_forward_rms_m"] == pytest.approx(
        sol.metrics["withheld"]["forward"]["rms_m"], rel=1e-9)
    assert row["horizontal_rms_m"] < row["withheld_rms_m"]  # the used epochs flatter it


def test_causal_grade_and_speed(real_drive_dir: Path, drive: Preprocessed) -> None:
    """grade_causal: the attitude's references use only GPS epochs already received (the last
    interval's grade and speed, held), as a real-time filter would: measured forward 0.63 m
    (the bar of 0.5 m is for the default, central grade: 0.31 m), smoothed 0.030 m."""
    pre = _load(real_drive_dir, grade_causal=True)
    assert pre.report["calibration"]["pitch_compensation"]["grade_causal"] is True
    r = _score_4s(pre)
    assert r["forward"] <= 0.7 and r["smoothed"] <= 0.05
    assert r["forward"] > _score_4s(drive)["forward"]  # the look-ahead is worth something


def test_mounting_check_points_at_a_wrong_yaw(real_drive_dir: Path, drive: Preprocessed) -> None:
    """The given mounting passes the check; 3 deg more yaw in it is flagged with its sign."""
    ok = drive.report["calibration"]["mounting_check"]
    assert ok["n_samples"] > 50 and not ok["significant"]
    rot = [list(r) for r in MOUNTING_RPY_DEG]
    rot[-1][2] += 3.0
    bad = load_imu_log_recording(
        real_drive_dir / "imu_1934.csv", real_drive_dir / "gnss_1934_sf.pos", columns=COLUMNS,
        mounting_rpy_deg=rot, tag=real_drive_dir / "imu_1934.csv.tag", logger_delay_s=0.125,
        lever_arm_imu_m=(0, 0, -0.65), lever_arm_antenna_m=(0, -0.05, -0.65))
    chk = bad.report["calibration"]["mounting_check"]
    assert chk["significant"] and 1.0 < chk["residual_yaw_deg"] < 4.0
    assert any("mounting looks off" in n for n in bad.report["calibration"]["notes"])


# --------------------------------------------------------------------------- start in motion
#: the full run's figures (positions every 4 s, augmented + RTS): the 2x bars below
FULL_RUN_SMOOTHED_M = 0.029
FULL_RUN_FORWARD_M = 0.31


def _log_from(d: Path, start_s: float) -> Preprocessed:
    """drive_0708 as a logger that started ``start_s`` after this one would have written it:
    the IMU lines from ``start_s`` of ticks on (their byte offsets kept, so the tag file still
    maps them) and the RTK epochs from the first kept sample on; then the whole loader, so the
    rest detection, the turn-on biases, the levelling and the time offset see only the cut log.
    (``window_gps_sow`` cuts a recording after its preprocessing, keeping its biases.)"""
    import dataclasses

    import numpy as np

    from fusion.io import read_imu_csv, read_pos, read_timetag

    log = read_imu_csv(d / "imu_1934.csv", columns=COLUMNS, acc_unit="g", gyro_unit="deg_s")
    assert log.tick_ms is not None
    keep = (log.tick_ms - log.tick_ms[0]) >= start_s * 1e3
    cut = dataclasses.replace(log, tick_ms=log.tick_ms[keep], f_imu_m_s2=log.f_imu_m_s2[keep],
                              omega_imu_rad_s=log.omega_imu_rad_s[keep],
                              line_end_offsets=log.line_end_offsets[keep], line=log.line[keep])
    pos = read_pos(d / "gnss_1934_sf.pos")
    pre = _load(d, preloaded={"imu": cut, "imu_bytes": (d / "imu_1934.csv").read_bytes(),
                              "pos": pos, "tag": read_timetag(d / "imu_1934.csv.tag")})
    assert pre.t_gps_s[0] - float(np.min(pos.t_gps_s)) > start_s - 1.0
    return pre


@pytest.fixture(scope="module")
def drive_from_120s(real_drive_dir: Path) -> Preprocessed:
    return _log_from(real_drive_dir, 120.0)


def test_from_120_s_no_rest_phase_and_why(drive_from_120s: Preprocessed) -> None:
    """At 120 s the car drives at 5.6 m/s: no rest phase (the IMU alone took the first 3 s
    for rest), the levelling from steady straight driving, the attitude from its tilt."""
    cal = drive_from_120s.report["calibration"]
    assert cal["rest"]["found"] is False and cal["rest"]["gnss_checked"] is True
    assert "GNSS speed is" in cal["rest"]["reason"]
    assert "steady straight motion" in cal["levelling"]
    # the levelled gravity: the mounting's residual tilt plus the road's, a few degrees at most
    assert abs(cal["rest_tilt_deg"]["roll"]) < 3.0 and abs(cal["rest_tilt_deg"]["pitch"]) < 3.0


def test_from_120_s_within_2x_of_the_full_run_after_convergence(
        drive_from_120s: Preprocessed) -> None:
    """Positions every 4 s, the drive's augmented settings: smoothed and forward RMS at the
    withheld epochs from the reported convergence time on (measured: converged 12.2 s after
    the alignment; smoothed 0.029 m, forward 0.315 m; from the alignment on 0.029 / 0.391 m)."""
    from fusion.evaluation.withheld import withheld_errors

    pre = drive_from_120s
    doc: dict[str, Any] = {"model": "augmented", "update": {"every_s": 4},
                           "observations": ["position"], "smoother": True,
                           "augmented": dict(AUGMENTED)}
    sol = solve(pre, parse_config(doc))
    al = sol.metrics["alignment"]
    assert al["mode"] == "in_motion" and al["speed_m_s"] > 3.0
    assert al["bias_prior"]["source"].startswith("sensor class")
    conv = al["convergence"]
    assert conv["t_gps_s"] is not None and conv["after_alignment_s"] < 60.0
    s = sol.series
    used = sol.gps["t_gps_s"][sol.gps["used"] > 0.5]
    r = {est: withheld_errors(pre.tracks["carrier_phase"], used, s["t_gps_s"],
                              s[f"{est}_north_m"], s[f"{est}_east_m"], float(conv["t_gps_s"]),
                              ins_north_m=s["ins_north_m"], ins_east_m=s["ins_east_m"])
         for est in ("fused", "forward")}
    print("drive_0708 from 120 s: converged after", round(conv["after_alignment_s"], 1), "s;",
          {k: round(v["rms_m"], 3) for k, v in r.items()}, "from the alignment:",
          round(score_withheld(pre, sol, estimate="forward")["rms_m"], 3))
    assert r["fused"]["n_epochs"] > 1000
    assert r["fused"]["rms_m"] <= 2.0 * FULL_RUN_SMOOTHED_M
    assert r["forward"]["rms_m"] <= 2.0 * FULL_RUN_FORWARD_M


def test_from_120_s_through_the_window_key(drive: Preprocessed) -> None:
    """The same bar through ``window_gps_sow`` (the recording preprocessed whole, then cut at
    120 s in the preparation stage: the rest phase is outside the window, so the filter aligns
    in motion; the turn-on biases are the whole recording's, their P0 still widened).
    Measured: converged after 12.2 s; smoothed 0.028 m, forward 0.317 m."""
    from fusion.evaluation.withheld import withheld_errors

    sow0 = float(drive.report["recording"]["start_gps_sow"])
    doc: dict[str, Any] = {"model": "augmented", "update": {"every_s": 4},
                           "observations": ["position"], "smoother": True,
                           "augmented": dict(AUGMENTED),
                           "window_gps_sow": [sow0 + 120.0, sow0 + 3600.0]}
    sol = solve(drive, parse_config(doc))
    al = sol.metrics["alignment"]
    assert al["mode"] == "in_motion" and al["rest_phase"]["found"] is False
    assert al["t_gps_s"] >= float(drive.t_gps_s[0]) + 120.0
    conv = al["convergence"]
    assert conv["t_gps_s"] is not None and conv["after_alignment_s"] < 60.0
    s = sol.series
    used = sol.gps["t_gps_s"][sol.gps["used"] > 0.5]
    r = {est: withheld_errors(drive.tracks["carrier_phase"], used, s["t_gps_s"],
                              s[f"{est}_north_m"], s[f"{est}_east_m"], float(conv["t_gps_s"]),
                              ins_north_m=s["ins_north_m"], ins_east_m=s["ins_east_m"])
         for est in ("fused", "forward")}
    print("drive_0708, window from 120 s: converged after", round(conv["after_alignment_s"], 1),
          "s;", {k: round(v["rms_m"], 3) for k, v in r.items()})
    assert r["fused"]["n_epochs"] > 1000
    assert r["fused"]["rms_m"] <= 2.0 * FULL_RUN_SMOOTHED_M
    assert r["forward"]["rms_m"] <= 2.0 * FULL_RUN_FORWARD_M


def test_from_120_s_the_papers_lkf_warns(drive_from_120s: Preprocessed) -> None:
    sol = solve(drive_from_120s, parse_config({"update": {"every_s": 4}}))
    assert any("turn-on biases are unestimated" in w["message"]
               for w in sol.metrics["alignment"]["warnings"])
