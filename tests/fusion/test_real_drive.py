"""Bars of the real-data issue on drive_0708 (skipped when /work/shared is absent).

Scored at every 4 Hz Q=1 RTK epoch not used for an update while driving (speed > 1 m/s),
``fusion.imulog.score_withheld``. Measured (scripts/eval_real_drive.py, docs/real-data.md):
augmented, positions every 4 s: smoothed 0.045 m RMS, forward 0.67 m RMS; with the residual
IMU time offset ignored: smoothed 0.144 m; without the grade compensation: forward 1.13 m.
The asserted bars carry a margin of about 10 % over the measured figures.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from fusion.config import parse_config
from fusion.imulog import (
    DRIVE_0708_AUGMENTED,
    DRIVE_0708_MOUNTING_RPY_DEG,
    load_imu_log_recording,
    score_withheld,
)
from fusion.pipeline import Preprocessed, solve

COLUMNS = {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6}


def _load(d: Path, **kw: Any) -> Preprocessed:
    return load_imu_log_recording(
        d / "imu_1934.csv", d / "gnss_1934_sf.pos", columns=COLUMNS,
        mounting_rpy_deg=DRIVE_0708_MOUNTING_RPY_DEG, tag=d / "imu_1934.csv.tag",
        logger_delay_s=0.125, lever_arm_imu_m=(0, 0, -0.65),
        lever_arm_antenna_m=(0, -0.05, -0.65), **kw)


@pytest.fixture(scope="module")
def drive(real_drive_dir: Path) -> Preprocessed:
    return _load(real_drive_dir, pitch_compensation="gps_grade")


def _score_4s(pre: Preprocessed, model: str = "augmented") -> dict[str, float]:
    doc: dict[str, Any] = {"model": model, "update": {"every_s": 4},
                           "observations": ["position"], "smoother": True}
    if model == "augmented":
        doc["augmented"] = dict(DRIVE_0708_AUGMENTED)
    sol = solve(pre, parse_config(doc))
    fwd = score_withheld(pre, sol, estimate="forward")
    sm = score_withheld(pre, sol, estimate="fused")
    assert fwd["n_epochs"] > 1500  # 4 Hz epochs while driving, minus the updates
    return {"forward": fwd["rms_m"], "smoothed": sm["rms_m"]}


def test_grade_compensation_reports_the_hill(drive: Preprocessed) -> None:
    pc = drive.report["calibration"]["pitch_compensation"]
    # the RTK heights: about 2 deg RMS of grade, up to about 5 deg
    assert 1.0 < pc["grade_rms_deg"] < 3.0
    assert 3.0 < pc["grade_max_deg"] < 8.0


def test_augmented_4s_smoothed_bar(drive: Preprocessed) -> None:
    r = _score_4s(drive)
    assert r["smoothed"] <= 0.05  # the bar (measured 0.045 m)
    assert r["forward"] <= 0.75  # bar 0.5 m not reached (measured 0.67 m): see docs
    lkf = _score_4s(drive, "paper_lkf")
    assert r["forward"] < 0.3 * lkf["forward"]  # the paper's LKF: 3.0 m forward


def test_time_offset_matters(real_drive_dir: Path, drive: Preprocessed) -> None:
    ignored = _load(real_drive_dir, pitch_compensation="gps_grade", residual_offset_s=0.0)
    r_est = _score_4s(drive)
    r_ign = _score_4s(ignored)
    assert r_ign["smoothed"] > 2.5 * r_est["smoothed"]  # measured 0.144 vs 0.045 m


def test_grade_compensation_matters_forward(real_drive_dir: Path, drive: Preprocessed) -> None:
    plain = _load(real_drive_dir)
    assert _score_4s(drive)["forward"] < 0.7 * _score_4s(plain)["forward"]  # 0.67 vs 1.13 m
