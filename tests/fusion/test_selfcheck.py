"""Self-checks without truth (fusion.evaluation.selfcheck): GNSS-only baselines and the
recording's own figures against its settings."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fusion.evaluation.selfcheck import gnss_baselines, recording_checks
from fusion.formats.imu_log.bundle import preprocess_imulog_bundle, read_imulog_bundle
from fusion.gnss.track import GpsTrack

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "walk_0827.imulog.json"


def _track(t: np.ndarray, p: np.ndarray, v: np.ndarray | None, q: np.ndarray | None = None
           ) -> GpsTrack:
    n = t.size
    p3 = np.column_stack([p, np.zeros(n)])
    return GpsTrack(t_gps_s=t, p_ned_m=p3, psi_rad=np.full(n, np.nan), ant1_ned_m=p3,
                    ant2_ned_m=None, baseline_length_m=None, baseline_error_m=None,
                    q=np.ones(n, np.int64) if q is None else q, sd_n_m=np.full(n, 0.01),
                    sd_e_m=np.full(n, 0.01), sd_psi_rad=np.full(n, np.nan),
                    fixed=np.ones(n, bool), v_ned_m_s=None if v is None else
                    np.column_stack([v, np.zeros(n)]))


def _circle(t: np.ndarray, r_m: float = 10.0, w_rad_s: float = 0.2) -> tuple[np.ndarray, ...]:
    p = np.column_stack([r_m * np.sin(w_rad_s * t), r_m * (1 - np.cos(w_rad_s * t))])
    v = np.column_stack([r_m * w_rad_s * np.cos(w_rad_s * t), r_m * w_rad_s * np.sin(w_rad_s * t)])
    return p, v


def test_baselines_on_a_circle() -> None:
    """A walk round a circle, fixes every 0.25 s, every 16th used, one 15 s gap: the truth as
    the fused track beats both baselines; a track 2 m off is flagged as worse than the GNSS."""
    t_ref = np.arange(0.0, 60.0, 0.25)
    p, v = _circle(t_ref)
    ref = _track(t_ref, p, v)
    k = np.arange(0, t_ref.size, 16)
    k = k[(t_ref[k] < 20.0) | (t_ref[k] > 35.0)]
    used = _track(t_ref[k], p[k], v[k])
    t_imu = np.arange(0.0, 60.0, 0.01)
    pi, vi = _circle(t_imu)
    good: dict[str, Any] = {"fused_north_m": pi[:, 0], "fused_east_m": pi[:, 1],
                            "forward_north_m": pi[:, 0], "forward_east_m": pi[:, 1]}
    k_all = np.arange(0, t_ref.size, 16)
    every_4s = _track(t_ref[k_all], p[k_all], v[k_all])
    no_gap = gnss_baselines(ref, every_4s, np.arange(k_all.size), t_imu, good, 0.0)
    # chords of a 10 m circle 4 s apart (0.8 rad): interpolation misses by up to 0.8 m
    assert 0.3 < no_gap["smoothed"]["baseline_rms_m"] < 0.8
    assert no_gap["smoothed"]["rms_m"] < 1e-3 and no_gap["smoothed"]["ratio"] < 0.01
    b = gnss_baselines(ref, used, np.arange(k.size), t_imu, good, 0.0, [(20.0, 35.0)])
    assert set(b) == {"smoothed", "forward", "outages"}
    assert b["smoothed"]["baseline_rms_m"] > no_gap["smoothed"]["baseline_rms_m"]  # the gap
    # constant velocity for 15 s round a circle: metres off
    assert b["outages"]["baseline_rms_m"] > 5.0 and b["outages"]["n_epochs"] == 59
    bad = {k2: a + 2.0 for k2, a in good.items()}
    b_bad = gnss_baselines(ref, every_4s, np.arange(k_all.size), t_imu, bad, 0.0)
    assert b_bad["smoothed"]["ratio"] > 1.0
    from fusion.evaluation.selfcheck import self_checks

    sc = self_checks({}, ref, every_4s, np.arange(k_all.size), t_imu, bad, 0.0)
    codes = [w["code"] for w in sc["warnings"]]
    assert "imu_worse_than_gnss_interpolation" in codes
    w = next(w for w in sc["warnings"] if w["code"] == "imu_worse_than_gnss_interpolation")
    assert set(w) == {"code", "message", "value", "limit"} and w["limit"] == 1.0
    assert w["value"] == pytest.approx(b_bad["smoothed"]["ratio"])
    json.dumps(sc, allow_nan=False)  # strict JSON: nothing non-finite


def test_cv_baseline_uses_the_difference_without_velocity() -> None:
    t = np.arange(0.0, 20.0, 1.0)
    p = np.column_stack([1.5 * t, np.zeros(t.size)])  # straight at 1.5 m/s
    ref = _track(t, p, None)
    used = _track(t[:10], p[:10], None)
    t_imu = np.arange(0.0, 20.0, 0.01)
    s = {"fused_north_m": 1.5 * t_imu, "fused_east_m": np.zeros(t_imu.size)}
    b = gnss_baselines(ref, used, np.arange(10), t_imu, s, 0.0)
    assert "smoothed" not in b  # a forward result: extrapolation only
    assert b["forward"]["baseline_rms_m"] == pytest.approx(0.0, abs=1e-9)


def _walk(src: Path, dst: Path, **spec: Any) -> dict[str, Any]:
    dst.mkdir(parents=True, exist_ok=True)
    for f in ("imu_1730.csv", "imu_1730.csv.tag", "gnss_1730_sf.pos"):
        shutil.copy(src / f, dst / f)
    doc = json.loads(EXAMPLE.read_text())
    doc.update(spec)
    (dst / "imulog.json").write_text(json.dumps(doc))
    return preprocess_imulog_bundle(read_imulog_bundle(dst)).report


def test_recording_checks_on_the_real_walk(real_walk_dir: Path, tmp_path: Path) -> None:
    """As documented: no warning from the recording's figures; the form's defaults (no
    mounting rotation, the IMU upside down) and a wrong unit each say so with the number."""
    ok = recording_checks(_walk(real_walk_dir, tmp_path / "ok"))
    assert [w["code"] for w in ok if w["code"].startswith(("rest", "attitude", "mounting"))] == []
    flat_report = _walk(real_walk_dir, tmp_path / "flat", mounting_rpy_deg=[])
    flat = recording_checks(flat_report)
    assert flat_report["warnings"] == flat  # the recording's report carries them too
    roll = next(w for w in flat if w["code"] == "rest_roll")
    assert abs(roll["value"]) > 170.0 and roll["limit"] == 20.0
    units = recording_checks(_walk(real_walk_dir, tmp_path / "units", acc_unit="m_s2"))
    norm = next(w for w in units if w["code"] == "rest_specific_force_norm")
    assert norm["value"] == pytest.approx(1.012 / 9.80665, rel=0.02)
    for w in flat + units:
        assert all(v is None or math.isfinite(v) for v in (w["value"], w["limit"]))


def test_time_offset_at_the_edge_is_flagged() -> None:
    report = {"sync": {"residual_offset_source": "estimate vs positions-derived course",
                       "time_offset_estimates": {"positions": {"offset_s": -0.995,
                                                               "search_range_s": 1.0}}}}
    w = recording_checks(report)
    assert [x["code"] for x in w] == ["time_offset_at_edge"]
    assert w[0]["value"] == -0.995 and w[0]["limit"] == pytest.approx(0.95)
    report["sync"]["time_offset_estimates"]["positions"]["offset_s"] = -0.13
    assert recording_checks(report) == []
