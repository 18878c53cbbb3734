"""The whole chain on the shared sample (against its truth) and on simulated recordings."""

from __future__ import annotations

import dataclasses
import json
from datetime import UTC, datetime

import numpy as np
import pytest

from fusion.cli import main as cli_main
from fusion.pipeline import (
    TRAJECTORY_COLUMNS,
    load_recording,
    load_truth,
    parse_config,
    preprocess,
    solve,
    trajectory_columns,
)
from fusion.simulate import SimParams, simulate_run
from fusion.timing.timebase import t_gps_s_to_week_sow


@pytest.fixture(scope="module")
def sample(sample_run_dir):
    pre = preprocess(load_recording(sample_run_dir))
    truth = load_truth(sample_run_dir / "truth.csv")
    extra = json.loads((sample_run_dir / "truth_extra.json").read_text())
    return pre, truth, extra


def test_sample_sync_bars(sample):
    pre, _, extra = sample
    s = pre.report["sync"]
    assert s["daq_first_sample_gps_week"] == extra["daq_first_sample_gps_week"]
    assert abs(s["daq_first_sample_gps_sow"] - extra["daq_first_sample_gps_sow"]) < 1e-3
    assert abs(s["daq_clock_ppm"] - extra["daq_clock_ppm"]) < 5.0
    assert s["gps_minus_utc_s"] == 12


@pytest.mark.parametrize(
    ("config", "bar_m"),
    [
        ({"update": {"every_s": 1}}, 0.03),
        ({"update": {"every_s": 4}}, 0.12),
        ({"update": {"random_sigma_s": 4, "seed": 1}}, 0.2),
        ({"gps_solution": "pseudorange", "update": {"every_s": 1}}, 1.0),
    ],
)
def test_sample_paper_lkf_bars(sample, config, bar_m):
    pre, truth, _ = sample
    sol = solve(pre, parse_config(config), truth=truth)
    m = sol.metrics
    assert m["reference"] == "truth"
    assert m["horizontal_rms_m"] <= bar_m, m
    # the INS alone drifts by metres to tens of metres (the paper's "ca. 20 m")
    assert 3.0 < m["ins_horizontal_rms_m"] < 200.0


def test_sample_solution_series_shapes(sample):
    pre, truth, _ = sample
    sol = solve(pre, parse_config({"update": {"every_s": 4}}), truth=truth)
    n = pre.t_gps_s.size
    for name, col in sol.series.items():
        assert col.shape == (n,), name
    assert np.all(np.diff(sol.series["t_gps_s"]) > 0)
    k = np.flatnonzero(sol.gps["used"])
    assert np.all(np.diff(sol.gps["t_gps_s"][k]) >= 4.0 - 1e-6)
    # sigmas from P: position sigma grows between updates and drops at them
    sd = sol.series["sd_north_m"][pre.imu.rest.end_idx:]
    assert np.nanmax(sd) > 2 * np.nanmin(sd)
    assert sol.innovations["t_gps_s"].size == sol.metrics["n_updates"]
    cols = trajectory_columns(sol, "fused")
    assert tuple(cols) == TRAJECTORY_COLUMNS
    assert np.all(np.isnan(trajectory_columns(sol, "ins")["sd_north_m"]))


def test_outage_is_reported_and_bounded(sample):
    pre, truth, _ = sample
    week, sow0 = t_gps_s_to_week_sow(pre.t_gps_s[pre.imu.rest.end_idx])
    a = float(sow0) + 200.0
    sol = solve(pre, parse_config({"update": {"every_s": 1}, "outages_gps_sow": [[a, a + 30]]}),
                truth=truth)
    (out,) = sol.metrics["outages"]
    assert out["duration_s"] == 30.0
    # the paper's LKF drifts through a 30 s outage, but far less than the INS alone
    assert out["max_error_m"] < out["ins_end_error_m"] or out["max_error_m"] < 20.0
    used_t = sol.gps["t_gps_s"][sol.gps["used"] == 1]
    _, used_sow = t_gps_s_to_week_sow(used_t)
    assert not np.any((used_sow >= a) & (used_sow <= a + 30))


def test_cli_writes_the_documented_files(sample_run_dir, tmp_path):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"update": {"every_s": 4}}))
    rc = cli_main(["process", str(sample_run_dir), "--out", str(tmp_path / "out"),
                   "--config", str(cfg), "--truth", str(sample_run_dir / "truth.csv")])
    assert rc == 0
    out = tmp_path / "out"
    header = (out / "fused.csv").read_text().splitlines()[0]
    assert header == ",".join(TRAJECTORY_COLUMNS)
    rows = (out / "fused.csv").read_text().splitlines()[1:]
    assert len(rows) == 17945
    sync = json.loads((out / "sync.json").read_text())
    for key in ("daq_first_sample_gps_week", "daq_first_sample_gps_sow", "daq_clock_ppm",
                "gps_minus_utc_s"):
        assert key in sync
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["horizontal_rms_m"] < 0.12


def test_cli_refuses_unknown_config_key(sample_run_dir, tmp_path, capsys):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"updates": {"every_s": 4}}))
    rc = cli_main(["process", str(sample_run_dir), "--out", str(tmp_path / "o"),
                   "--config", str(cfg)])
    assert rc == 2
    assert "updates" in capsys.readouterr().err


SIM_CASES = [
    # other seed, place, date after the 2017 leap second, clock error, mounting, encoding
    dict(seed=11, base_lat_deg=-33.9, base_lon_deg=18.4, base_h_m=20.0,
         start_utc=datetime(2021, 3, 2, 8, 15, 3, 200000, tzinfo=UTC), clock_ppm=-87.0,
         antenna_1_to_2_azimuth_in_body_deg=90.0, encoding="float32"),
    # seconds after a leap-second step (1999-01-01: 12 -> 13 s), a GPS outage, missing PPS
    dict(seed=5, start_utc=datetime(1999, 1, 1, 0, 0, 4, tzinfo=UTC), clock_ppm=95.0,
         outages=((300.0, 330.0),), missing_pps=3, encoding="float64",
         antenna_1_to_2_azimuth_in_body_deg=-35.0),
]


@pytest.mark.parametrize("case", SIM_CASES, ids=["south-2021-az90", "leap-1999-outage"])
def test_simulated_recordings(tmp_path, case):
    params = dataclasses.replace(SimParams(), duration_s=480.0, rest0_s=150.0, rest1_s=20.0,
                                 **case)
    res = simulate_run(tmp_path / "run", params)
    pre = preprocess(load_recording(tmp_path / "run"))
    extra = json.loads((tmp_path / "run" / "truth_extra.json").read_text())
    s = pre.report["sync"]
    assert s["gps_minus_utc_s"] == extra["gps_minus_utc_s"]
    assert abs(s["daq_first_sample_t_gps_s"] - res.t0_gps_s) < 1e-3
    assert abs(s["daq_clock_ppm"] - params.clock_ppm) < 5.0
    truth = load_truth(tmp_path / "run" / "truth.csv")
    sol1 = solve(pre, parse_config({"update": {"every_s": 1}}), truth=truth)
    sol4 = solve(pre, parse_config({"update": {"every_s": 4}}), truth=truth)
    gaps = [o for o in sol1.metrics["outages"] if o["kind"] == "gps_gap"]
    assert len(gaps) == len(params.outages)
    # with the paper's Q the LKF drifts by decimetres to metres through a 30 s outage
    bar1 = 0.05 if not params.outages else 0.6
    assert sol1.metrics["horizontal_rms_m"] < bar1
    assert sol4.metrics["horizontal_rms_m"] < 4 * bar1
    assert sol1.metrics["horizontal_rms_m"] < sol4.metrics["horizontal_rms_m"]
    for g in gaps:
        assert g["max_error_m"] < g["ins_end_error_m"] + 1.0
    # heading from the baseline honours the mounting azimuth
    assert sol1.metrics["heading_rms_deg"] < 2.0


def test_sample_beyond_the_paper_bars(sample):
    """Issue 7's bars through the pipeline: bias states + NHC/ZUPT + RTS."""
    pre, truth, _ = sample
    cfg = {"model": "augmented", "update": {"every_s": 4}, "smoother": True}
    m = solve(pre, parse_config(cfg), truth=truth).metrics
    assert m["estimate"] == "smoothed"
    assert m["horizontal_rms_m"] <= 0.03
    assert m["heading_rms_deg"] <= 0.1
    # an honest covariance: about 95 % of the errors within 2 sigma
    assert 0.9 <= m["diagnostics"]["sigma_honesty"]["within_2_sigma"] <= 0.995
    assert m["forward"]["horizontal_rms_m"] > m["horizontal_rms_m"]
    pr = solve(pre, parse_config({"model": "augmented", "gps_solution": "pseudorange",
                                  "smoother": True}), truth=truth).metrics
    assert pr["horizontal_rms_m"] <= 0.6


def test_sample_outage_with_bias_states_and_smoothing(sample):
    pre, truth, _ = sample
    _, sow0 = t_gps_s_to_week_sow(pre.t_gps_s[pre.imu.rest.end_idx])
    a = float(sow0) + 200.0
    cfg = {"model": "augmented", "update": {"every_s": 4}, "smoother": True,
           "outages_gps_sow": [[a, a + 45.0]]}
    m = solve(pre, parse_config(cfg), truth=truth).metrics
    (out,) = m["outages"]
    assert out["max_error_m"] <= 0.5
    paper = solve(pre, parse_config({**cfg, "model": "paper_lkf"}), truth=truth).metrics
    assert paper["outages"][0]["max_error_m"] > out["max_error_m"]
