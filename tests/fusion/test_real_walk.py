"""Bars of the real-data issue on walk_0827 (a handheld walk; skipped when the shared data is
absent): the files as the logger wrote them, through docs/examples/walk_0827.imulog.json.

GNSS-only baselines at the withheld fixed epochs (``fusion.evaluation.selfcheck``); measured
(docs/real-data.md): fixed epochs every 4 s, augmented + RTS with positions and velocities,
smoothed 0.13 m against 0.83 m by straight-line interpolation between the used fixes (0.75 m
over all withheld epochs, the rest phase included); fixed epochs every 1 s with two 15 s gaps,
causal (grade_causal, forward filter): about 5 m inside the gaps against 10.1 m by
constant-velocity extrapolation from the last fix.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fusion.config import parse_config
from fusion.errors import ConfigError
from fusion.evaluation.selfcheck import gnss_baselines
from fusion.formats.imu_log.bundle import preprocess_imulog_bundle, read_imulog_bundle
from fusion.io import read_pos
from fusion.pipeline import Preprocessed, solve
from fusion.timing.timebase import t_gps_s_to_week_sow

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "walk_0827.imulog.json"
FILES = ("imu_1730.csv", "imu_1730.csv.tag", "gnss_1730_sf.pos")
#: the filter of the bars (docs/real-data.md): the augmented model's defaults (raised to the
#: rest floors), positions and velocities of the thinned fixes, RTS
FILTER: dict[str, Any] = {"model": "augmented", "update": {"all_epochs": True},
                          "observations": ["position", "velocity"], "smoother": True}


def _bundle(src: Path, dst: Path, pos_text: str | None = None, **spec: Any) -> Preprocessed:
    """The example bundle in ``dst`` with the published files (the .pos replaced by a thinned
    copy when given), preprocessed."""
    dst.mkdir(parents=True, exist_ok=True)
    for f in FILES:
        shutil.copy(src / f, dst / f)
    doc = json.loads(EXAMPLE.read_text())
    doc.update(spec)
    if pos_text is not None:
        (dst / "thin.pos").write_text(pos_text)
        doc["pos_file"] = "thin.pos"
    (dst / "imulog.json").write_text(json.dumps(doc))
    return preprocess_imulog_bundle(read_imulog_bundle(dst))


def _thinned(pos: Path, every_s: float, drop_s: tuple[tuple[float, float], ...] = ()) -> str:
    """The fixed (Q=1) epochs of a .pos, at least ``every_s`` apart, without those inside
    ``drop_s`` (seconds after the first epoch): a copy, the original untouched."""
    sol = read_pos(pos)
    t0 = float(sol.t_gps_s[0])
    out, last, k = [], -np.inf, 0
    for line in pos.read_text().splitlines(keepends=True):
        if line.startswith("%") or not line.strip():
            out.append(line)
            continue
        t, q = float(sol.t_gps_s[k]), int(sol.q[k])
        k += 1
        if q != 1 or t < last + every_s - 1e-6 or any(a < t - t0 < b for a, b in drop_s):
            continue
        out.append(line)
        last = t
    return "".join(out)


@pytest.fixture(scope="module")
def walk(real_walk_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Preprocessed:
    return _bundle(real_walk_dir, tmp_path_factory.mktemp("walk"))


def test_processes_as_published(walk: Preprocessed) -> None:
    """No edit: the partial lines are skipped with notes, the EX tag is read, the platform is
    the given one (and the data agree), the rest phase is short but enough."""
    rep = walk.report
    skipped = rep["imu_log"]["skipped_lines"]
    assert [s["line"] for s in skipped] == [1, 20_457]
    assert (skipped[0]["byte_start"], skipped[-1]["byte_end"]) == (0, 981_527)
    notes = " ".join(rep["notes"])
    assert "line 1 (bytes 0..39) skipped" in notes and "line 20457" in notes
    assert rep["sync"]["line_end_adjust"].startswith("crlf")
    assert rep["sync"]["n_samples_mapped"] == 20_455
    assert rep["sync"]["envelope_fit_rms_s"] < 0.005  # the tag's bytes meet the lines
    assert rep["platform"]["platform"] == "pedestrian"
    assert rep["platform"]["source"] == "given" and rep["platform"]["detected"] == "pedestrian"
    # at walking speed the offset is estimated, but a walker's yaw leads the course: declared
    est = rep["sync"]["time_offset_estimates"]
    assert est["min_speed_m_s"] < 1.0 and est["positions"]["peak_correlation"] > 0.8
    assert rep["sync"]["residual_offset_source"] == "declared (pedestrian)"
    assert rep["sync"]["residual_offset_s"] == 0.0
    cal = rep["calibration"]
    assert 5.0 < cal["rest"]["duration_s"] < 10.0
    assert any("short rest phase" in n for n in cal["notes"])


def test_platform_detected_from_the_data(real_walk_dir: Path, tmp_path: Path) -> None:
    doc = json.loads(EXAMPLE.read_text())
    pre = _bundle(real_walk_dir, tmp_path, platform=None)
    plat = pre.report["platform"]
    assert doc["platform"] == "pedestrian" and plat["source"] == "detected"
    assert plat["platform"] == "pedestrian"
    assert plat["speed_p95_m_s"] < 2.5 and 1.5 < plat["step_frequency_hz"] < 2.5
    assert any("detected pedestrian" in n for n in pre.report["notes"])


def test_nhc_off_on_foot(walk: Preprocessed) -> None:
    sol = solve(walk, parse_config({"model": "augmented", "update": {"every_s": 4}}))
    notes = sol.metrics["self_checks"]["notes"]
    assert any("non-holonomic constraint off" in n for n in notes)
    assert sol.metrics["withheld"]["fused"]["rms_m"] is not None


def test_smoothed_4s_beats_interpolation(real_walk_dir: Path, walk: Preprocessed,
                                         tmp_path: Path) -> None:
    """Fixed epochs every 4 s: the smoothed error at the withheld fixed epochs is at most 0.35
    of straight-line interpolation between the used fixes (issue 13)."""
    pre = _bundle(real_walk_dir, tmp_path,
                  _thinned(real_walk_dir / "gnss_1730_sf.pos", 4.0))
    used = pre.tracks["carrier_phase"]
    assert np.diff(used.t_gps_s).min() > 0.0 and np.median(np.diff(used.t_gps_s)) == 4.0
    sol = solve(pre, parse_config(FILTER))
    b = gnss_baselines(walk.tracks["carrier_phase"], used, np.arange(used.t_gps_s.size),
                       sol.series["t_gps_s"], sol.series,
                       sol.metrics["filter_start_t_gps_s"])["smoothed"]
    assert b["n_epochs"] > 250
    assert 0.6 < b["baseline_rms_m"] < 1.0  # measured 0.83 m (0.75 m with the rest phase)
    assert b["ratio"] <= 0.35, b  # measured 0.13 m: 0.16


def test_forward_through_15s_gaps_beats_extrapolation(real_walk_dir: Path, walk: Preprocessed,
                                                      tmp_path: Path) -> None:
    """Fixed epochs every 1 s with two 15 s gaps (25-40 s and 70-85 s after the first epoch),
    causal: the forward error inside the gaps at most half of constant-velocity extrapolation
    from the last fix (issue 13)."""
    gaps = ((25.0, 40.0), (70.0, 85.0))
    pos = _thinned(real_walk_dir / "gnss_1730_sf.pos", 1.0, gaps)
    pre = _bundle(real_walk_dir, tmp_path, pos, grade_causal=True)
    used = pre.tracks["carrier_phase"]
    t0 = float(walk.tracks["carrier_phase"].t_gps_s[0])
    sol = solve(pre, parse_config(FILTER))
    b = gnss_baselines(walk.tracks["carrier_phase"], used, np.arange(used.t_gps_s.size),
                       sol.series["t_gps_s"], sol.series, sol.metrics["filter_start_t_gps_s"],
                       [(t0 + a, t0 + c) for a, c in gaps])["outages"]
    assert b["n_epochs"] > 100  # the fixed epochs inside the gaps
    assert 8.0 < b["baseline_rms_m"] < 13.0  # measured 10.1 m (the issue: 10.6 m)
    assert b["ratio"] <= 0.5, b


def test_window_limits_everything(walk: Preprocessed) -> None:
    """window_gps_sow: IMU, updates, alignment, series and scores inside the window only; a
    window after the rest phase aligns in motion; one without data is refused by key."""
    t0 = float(walk.t_gps_s[0])
    _, sow0 = t_gps_s_to_week_sow(t0)
    doc = {"model": "augmented", "update": {"every_s": 4}, "smoother": True,
           "window_gps_sow": [sow0 + 40.0, sow0 + 100.0]}
    sol = solve(walk, parse_config(doc))
    t = sol.series["t_gps_s"]
    assert t[0] >= t0 + 40.0 - 0.01 and t[-1] <= t0 + 100.0 + 0.01
    assert sol.gps["t_gps_s"].min() >= t0 + 40.0 and sol.gps["t_gps_s"].max() <= t0 + 100.0
    assert sol.metrics["filter_start_t_gps_s"] >= t0 + 40.0
    assert "in motion" in sol.metrics["alignment"]["source"]
    assert sol.config["window_gps_sow"] == doc["window_gps_sow"]
    assert any("window_gps_sow" in n for n in sol.metrics["self_checks"]["notes"])
    assert sol.metrics["withheld"]["fused"]["n_epochs"] > 100
    with pytest.raises(ConfigError) as exc:
        solve(walk, parse_config({"window_gps_sow": [sow0 - 100.0, sow0 - 50.0]}))
    assert exc.value.key == "window_gps_sow"
    for bad in ([1.0], [sow0 + 10.0, sow0], "all"):
        with pytest.raises(ConfigError, match="window_gps_sow"):
            parse_config({"window_gps_sow": bad})
