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


BATCH_SPACE = {"noise.q_position_m": {"log_uniform": [0.01, 5]},
               "noise.q_heading_rad": {"log_uniform": [1e-4, 0.05]},
               "noise.r_position_m": {"log_uniform": [0.005, 0.2]},
               "noise.p0_heading_rad": {"log_uniform": [0.002, 0.1]}}


@pytest.mark.parametrize(("loop", "with_truth", "window"),
                         [("closed", True, False), ("open", True, False),
                          ("closed", False, False), ("closed", True, True)],
                         ids=["closed-truth", "open-truth", "closed-no-truth", "closed-window"])
def test_batched_sweep_rows_are_the_solves_of_configurations_that_differ(
        sample, loop, with_truth, window):
    """Configurations that differ in what the batched filter call varies (Q, R, P0) run in one
    kernel call and are scored together: each row is still the solve of its configuration, and
    a subset of the sweep (as a chunk of it run elsewhere) gives the same rows."""
    from fusion.tuning.space import expand

    pre, truth = sample
    truth = truth if with_truth else None
    base = {"loop": loop, "update": {"every_s": 2}}
    if window:
        sow0 = pre.report["recording"]["start_gps_sow"]
        base["window_gps_sow"] = [sow0 + 60, sow0 + 500]
    space = parse_sweep({"base": base, "random": BATCH_SPACE, "n": 4, "seed": 7})
    prep = PreparedRecording(pre, truth)
    res = sweep(prep, None, space)
    for row in res.rows:
        assert row.error is None
        m = solve(pre, parse_config(row.config), truth=truth).metrics
        for key in ("horizontal_rms_m", "heading_rms_deg"):
            assert row.metrics[key] == pytest.approx(m[key], rel=1e-12), key
        assert row.metrics["n_updates"] == m["n_updates"]
        if not with_truth:
            assert row.metrics["withheld_rms_m"] == pytest.approx(
                m["withheld"]["fused"]["rms_m"], rel=1e-12)
    assert len({r.metrics["horizontal_rms_m"] for r in res.rows}) == 4  # they do differ
    one_by_one = sweep(prep, None, space, batched=False)
    sub = expand(space.base, space.kind, space.params, [space.points[i] for i in (0, 2, 3)])
    part = sweep(prep, None, sub)
    for i, row in zip((0, 2, 3), part.rows, strict=True):
        assert row.metrics == res.rows[i].metrics
    for a, b in zip(res.rows, one_by_one.rows, strict=True):
        for key, v in b.metrics.items():
            assert a.metrics[key] == (pytest.approx(v, rel=1e-12) if v is not None else None)


def test_batched_scoring_equals_the_one_configuration_scoring(sample):
    """``fusion.tuning.batch.score_group`` (one kernel call, vectorised figures) against
    ``PreparedRecording.score`` of each configuration, every figure."""
    from fusion.tuning.batch import batch_key, score_group

    pre, truth = sample
    prep = PreparedRecording(pre, truth)
    space = parse_sweep({"base": {"outages_gps_sow": [[pre.report["recording"]["start_gps_sow"]
                                                        + 300, pre.report["recording"][
                                                            "start_gps_sow"] + 330]]},
                         "random": BATCH_SPACE, "n": 5, "seed": 2})
    inps = [prep.filter_inputs(c) for c in space.configs]
    assert len({batch_key(c, i) for c, i in zip(space.configs, inps, strict=True)}) == 1
    rows, res = score_group(prep, space.configs, inps)
    assert res.n_configs == 5
    for cfg, row in zip(space.configs, rows, strict=True):
        ref = prep.score(cfg)
        assert ref["outage_max_error_m"] is not None
        for key, v in ref.items():
            assert row[key] == (pytest.approx(v, rel=1e-12) if v is not None else None), key
