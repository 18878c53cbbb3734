"""Bars of the real-data issue on drive_0708: withheld-epoch scores of the paper's LKF and the
augmented filter, forward and smoothed (docs/real-data.md).

Usage: OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/eval_real_drive.py [drive_dir] [--json]

Scored at every 4 Hz Q=1 RTK epoch NOT used for an update while the speed is above 1 m/s
(``fusion.formats.imu_log.score_withheld``). Cases: (a) positions every 4 s, (b) positions every 1 s
with 0.5 m white noise added (seed 1; the reference is the clean track), (c) positions and
velocities every 1 s, (d) positions at random intervals (half-normal, sigma 4 s, seed 1), (e)
positions every 1 s with a 60 s outage from 300 s after the IMU start. Models: the paper's LKF,
the augmented filter with the drive's settings, and with its defaults (raised to the rest-phase
floors).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from fusion.evaluation.degrade import with_noisy_track
from fusion.evaluation.withheld import score_withheld
from fusion.formats.imu_log import (
    load_imu_log_recording,
)
from fusion.pipeline import Preprocessed, parse_config, solve
from fusion.timing.timebase import t_gps_s_to_week_sow

REPO = Path(__file__).resolve().parents[1]
#: the shared test data beside the repository (override with FIELD_DATA_DIR)
DEFAULT_DIR = Path(os.environ.get("FIELD_DATA_DIR", REPO.parent / "shared" / "field-data")) \
    / "real" / "drive_0708"
#: the augmented filter tuned for this drive's MEMS IMU (docs/examples/drive_0708.config.json)
AUGMENTED: dict[str, Any] = json.loads(
    (REPO / "docs" / "examples" / "drive_0708.config.json").read_text())["augmented"]

LOADER_DRIVE_0708: dict[str, Any] = {
    "columns": {"ax": 0, "ay": 1, "az": 2, "gx": 3, "gy": 4, "gz": 5, "tick_ms": 6},
    "acc_unit": "g", "gyro_unit": "deg_s",
    "mounting_rpy_deg": [(180, 0, 180), (0, -6.79, 5.35)],
    "logger_delay_s": 0.125,
    "lever_arm_imu_m": (0, 0, -0.65), "lever_arm_antenna_m": (0, -0.05, -0.65),
}

CASES: dict[str, tuple[dict[str, Any], float]] = {
    "a: positions every 4 s": ({"update": {"every_s": 4}, "observations": ["position"]}, 0.0),
    "b: positions every 1 s + 0.5 m noise": (
        {"update": {"every_s": 1}, "observations": ["position"]}, 0.5),
    "c: positions + velocities every 1 s": (
        {"update": {"every_s": 1}, "observations": ["position", "velocity"]}, 0.0),
    "d: positions at random, sigma 4 s": (
        {"update": {"random_sigma_s": 4, "seed": 1}, "observations": ["position"]}, 0.0),
    "e: positions every 1 s, 60 s outage": (
        {"update": {"every_s": 1}, "observations": ["position"],
         "_outage_after_start_s": [300.0, 360.0]}, 0.0),
}

MODELS: dict[str, dict[str, Any]] = {
    "paper_lkf": {"model": "paper_lkf"},
    "augmented": {"model": "augmented", "augmented": dict(AUGMENTED)},
    # the defaults (the 1998 sample's IMU), raised to this drive's rest-phase floors
    "augmented_defaults": {"model": "augmented"},
}


def load_drive(drive: Path, *, pitch_compensation: str = "attitude",
               residual_offset_s: float | None = None,
               logger_delay_s: float = 0.125) -> Preprocessed:
    kw = dict(LOADER_DRIVE_0708, logger_delay_s=logger_delay_s)
    return load_imu_log_recording(
        drive / "imu_1934.csv", drive / "gnss_1934_sf.pos", tag=drive / "imu_1934.csv.tag",
        pitch_compensation=pitch_compensation, residual_offset_s=residual_offset_s, **kw)


def score_case(pre: Preprocessed, model: str, case: str) -> dict[str, tuple[float, float, float]]:
    """{'forward': (rms, p95, max), 'smoothed': (...)} in metres."""
    doc = dict(MODELS[model])
    upd, noise = CASES[case]
    doc.update({k: v for k, v in upd.items() if not k.startswith("_")})
    if "_outage_after_start_s" in upd:  # relative to the IMU start -> GPS seconds of week
        _, sow0 = t_gps_s_to_week_sow(float(pre.t_gps_s[0]))
        lo, hi = upd["_outage_after_start_s"]
        doc["outages_gps_sow"] = [[float(sow0) + lo, float(sow0) + hi]]
    doc["smoother"] = True
    p = with_noisy_track(pre, noise, seed=1) if noise > 0 else pre
    sol = solve(p, parse_config(doc))
    out = {}
    for name, est in (("forward", "forward"), ("smoothed", "fused")):
        r = score_withheld(p, sol, reference=pre, estimate=est)
        out[name] = (r["rms_m"], r["p95_m"], r["max_m"])
    return out


def main(argv: list[str]) -> int:
    args = [a for a in argv if not a.startswith("--")]
    drive = Path(args[0]) if args else DEFAULT_DIR
    if not (drive / "imu_1934.csv").is_file():
        print(f"drive_0708 not found in {drive}", file=sys.stderr)
        return 2
    main_variant = "attitude levelled, offset estimated"
    variants = {
        main_variant: load_drive(drive),
        "grade only (gps_grade)": load_drive(drive, pitch_compensation="gps_grade"),
        "no slope compensation": load_drive(drive, pitch_compensation="none"),
        "residual offset ignored (0)": load_drive(drive, residual_offset_s=0.0),
        "no time offset at all (no delay, no residual)": load_drive(
            drive, residual_offset_s=0.0, logger_delay_s=0.0),
    }
    rows: list[dict[str, Any]] = []
    print(f"{'variant':46s} {'model':10s} {'case':38s} {'forward RMS/95%/max m':>24s} "
          f"{'smoothed RMS/95%/max m':>24s}")
    for vname, pre in variants.items():
        for model in MODELS:
            for case in CASES:
                if vname != main_variant and not case.startswith("a"):
                    continue
                r = score_case(pre, model, case)
                rows.append({"variant": vname, "model": model, "case": case, **r})
                f, s = r["forward"], r["smoothed"]
                print(f"{vname:46s} {model:10s} {case:38s} "
                      f"{f[0]:7.3f} {f[1]:7.3f} {f[2]:7.2f}   {s[0]:7.3f} {s[1]:7.3f} {s[2]:7.2f}",
                      flush=True)
    if "--json" in argv:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
