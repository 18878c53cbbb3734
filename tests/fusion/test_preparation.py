"""The one preparation stage (fusion.preparation): solve, sweeps and the evaluation helpers run
the filter on the same inputs, so a sweep row is the solve of its configuration, for every model,
with and without truth."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.evaluation.scores import filter_inputs, run_paper_lkf
from fusion.pipeline import load_recording, load_truth, parse_config, preprocess, solve
from fusion.preparation import Preparation, prepare
from fusion.tuning import PreparedRecording, parse_sweep, sweep

CONFIGS = [
    {"model": "paper_lkf", "update": {"every_s": 4}},
    {"model": "paper_lkf", "update": {"every_s": 2}, "smoother": True, "loop": "open"},
    {"model": "augmented", "update": {"every_s": 4}},
    {"model": "augmented", "update": {"every_s": 4}, "smoother": True,
     "augmented": {"scale_factors": True}},
    {"model": "augmented", "gps_solution": "pseudorange", "interval_mean_inputs": False},
]


@pytest.fixture(scope="module")
def sample(sample_dir):
    return preprocess(load_recording(sample_dir)), load_truth(sample_dir / "truth.csv")


@pytest.mark.parametrize("doc", CONFIGS, ids=lambda d: f"{d['model']}-{len(d)}")
@pytest.mark.parametrize("with_truth", [True, False], ids=["truth", "no-truth"])
def test_a_sweep_row_is_the_solve_of_its_configuration(sample, doc, with_truth):
    pre, truth = sample
    truth = truth if with_truth else None
    res = sweep(pre, parse_config(doc), parse_sweep({"grid": {"noise.q_heading_rad": [0.01]}}),
                truth=truth)
    (row,) = res.rows
    assert row.error is None
    m = solve(pre, parse_config(row.config), truth=truth).metrics
    assert row.metrics["horizontal_rms_m"] == pytest.approx(m["horizontal_rms_m"], rel=1e-12)
    assert row.metrics["heading_rms_deg"] == pytest.approx(m["heading_rms_deg"], rel=1e-12)
    assert row.metrics["n_updates"] == m["n_updates"]
    if not with_truth:  # the honest figures without truth: the withheld carrier-phase epochs
        assert m["reference"] == "carrier_phase"
        assert row.metrics["withheld_rms_m"] == pytest.approx(
            m["withheld"]["fused"]["rms_m"], rel=1e-12)


@pytest.mark.parametrize("doc", CONFIGS[:3], ids=lambda d: f"{d['model']}-{len(d)}")
def test_the_evaluation_helpers_get_what_solve_runs_on(sample, doc):
    """fusion.evaluation.scores.filter_inputs is the stage itself (it once skipped the
    interval means that solve applies by default)."""
    pre, _ = sample
    cfg = parse_config(doc)
    a = filter_inputs(pre, cfg).args()
    b = PreparedRecording(pre).filter_args(cfg)
    c = Preparation(pre).inputs(cfg).args()
    for x, y, z in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        np.testing.assert_array_equal(np.asarray(x), np.asarray(z))
    if cfg.model == "paper_lkf" and not cfg.smoother:
        sol = solve(pre, cfg)
        nav = run_paper_lkf(filter_inputs(pre, cfg), cfg)
        np.testing.assert_array_equal(nav[:, 0], sol.series["fused_north_m"])


def test_interval_means_are_what_the_strapdown_integrates(sample):
    pre, _ = sample
    on = prepare(pre, parse_config({}))
    off = prepare(pre, parse_config({"interval_mean_inputs": False}))
    w = pre.imu.omega_z_nav_rad_s
    np.testing.assert_array_equal(off.omega_z_rad_s, w)
    np.testing.assert_allclose(on.omega_z_rad_s[:-1], 0.5 * (w[:-1] + w[1:]), rtol=0, atol=0)


def test_the_preparation_caches_per_schedule_not_per_noise(sample):
    pre, _ = sample
    prep = Preparation(pre)
    prep.inputs(parse_config({"noise": {"r_position_m": 0.05}}))
    prep.inputs(parse_config({"noise": {"r_position_m": 0.5}}))
    assert prep.measurement_builds == 1
    prep.inputs(parse_config({"update": {"every_s": 4}}))
    assert prep.measurement_builds == 2


@pytest.mark.parametrize("model", ["paper_lkf", "augmented"])
def test_a_windowed_sweep_row_is_the_windowed_solve(sample, model):
    pre, truth = sample
    sow0 = pre.report["recording"]["start_gps_sow"]
    doc = {"model": model, "update": {"every_s": 4}, "window_gps_sow": [sow0 + 60, sow0 + 500]}
    res = sweep(pre, parse_config(doc), parse_sweep({"grid": {"noise.q_heading_rad": [0.01]}}),
                truth=truth)
    (row,) = res.rows
    assert row.error is None
    m = solve(pre, parse_config(row.config), truth=truth).metrics
    assert row.metrics["horizontal_rms_m"] == pytest.approx(m["horizontal_rms_m"], rel=1e-12)
    assert row.metrics["n_updates"] == m["n_updates"]


def test_a_sweep_over_windows_is_refused_by_key(sample):
    from fusion.errors import ConfigError

    pre, _ = sample
    sow0 = pre.report["recording"]["start_gps_sow"]
    space = parse_sweep({"grid": {"window_gps_sow": [[sow0, sow0 + 300], [sow0, sow0 + 400]]}})
    with pytest.raises(ConfigError) as ei:
        sweep(pre, parse_config({}), space)
    assert ei.value.key == "window_gps_sow"
