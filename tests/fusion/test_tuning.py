"""Sweeps and likelihood autotuning (fusion.tuning) on the shared sample and closed-form cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from fusion.errors import ConfigError
from fusion.pipeline import load_recording, load_truth, parse_config, preprocess, solve
from fusion.tuning import (
    MAX_RUNS,
    PreparedRecording,
    autotune,
    innovation_log_likelihood,
    parse_sweep,
    sweep,
)
from fusion.tuning.autotune import log_likelihoods


@pytest.fixture(scope="module")
def sample(sample_dir):
    pre = preprocess(load_recording(sample_dir))
    truth = load_truth(sample_dir / "truth.csv")
    return pre, truth, PreparedRecording(pre, truth)


# --------------------------------------------------------------------------- sweep specs


@pytest.mark.parametrize("doc, key", [
    ({"grid": {"noise.q_foo": [1.0]}}, "grid.noise.q_foo"),
    ({"grid": {"foo": [1.0]}}, "grid.foo"),
    ({"grid": {"smoother.x": [True]}}, "grid.smoother.x"),
    ({"grid": {"augmented.no_such": [1.0]}}, "grid.augmented.no_such"),
    ({"grid": {"noise.q_position_m": [1.0, -1.0]}}, "grid.noise.q_position_m"),
    ({"grid": {"update.every_s": ["4"]}}, "grid.update.every_s"),
    ({"grid": {"model": ["paper_lkf", "kalman"]}}, "grid.model"),
    ({"grid": {"noise.q_position_m": []}}, "grid.noise.q_position_m"),
    ({"grid": {"noise.q_position_m": list(range(1, 31)),
               "noise.q_velocity_m_s": list(range(1, 21))}}, "grid"),
    ({"random": {"noise.q_position_m": {"log_uniform": [0.1, 1]}}}, "n"),
    ({"random": {"noise.q_position_m": {"log_uniform": [0.1, 1]}}, "n": MAX_RUNS + 1}, "n"),
    ({"random": {"noise.q_position_m": {"log_uniform": [0.0, 1]}}, "n": 3},
     "random.noise.q_position_m.log_uniform"),
    ({"random": {"noise.q_position_m": {"gauss": [0.0, 1]}}, "n": 3},
     "random.noise.q_position_m.gauss"),
    ({"random": {"noise.r_position_m": {"uniform": [-1.0, 1.0]}}, "n": 20, "seed": 2},
     "random.noise.r_position_m"),
    ({"grid": {"noise.q_position_m": [1.0]}, "n": 3}, "n"),
    ({"grid": {"noise.q_position_m": [1.0]}, "random": {}}, "sweep"),
    ({"grids": {"noise.q_position_m": [1.0]}}, "grids"),
    ({"base": {"noise": {"q_x": 1}}, "grid": {"noise.q_position_m": [1.0]}}, "base.noise.q_x"),
])
def test_invalid_sweep_specs_are_refused_by_key(doc, key):
    with pytest.raises(ConfigError) as info:
        parse_sweep(doc)
    assert info.value.key == key, str(info.value)


def test_grid_expands_every_combination_onto_the_base():
    space = parse_sweep({"base": {"update": {"random_sigma_s": 4, "seed": 3},
                                  "observations": ["position", "heading"]},
                         "grid": {"noise.q_position_m": [0.1, 1, 5], "update.every_s": [1, 4]}})
    assert len(space) == 6
    got = {(p["noise.q_position_m"], p["update.every_s"]) for p in space.points}
    assert got == {(q, e) for q in (0.1, 1, 5) for e in (1, 4)}
    for p, cfg in zip(space.points, space.configs, strict=True):
        assert cfg.noise.q_position_m == p["noise.q_position_m"]
        # the every_s kind replaced the base's random schedule (and its seed)
        assert cfg.update.every_s == p["update.every_s"] and cfg.update.random_sigma_s is None
        assert cfg.observations == ("position", "heading")
    rebased = space.rebase(parse_config({"gps_solution": "pseudorange"}))
    assert all(c.gps_solution == "pseudorange" and c.observations == ("position",)
               for c in rebased.configs)


def test_random_space_is_seeded_and_inside_its_ranges():
    doc = {"random": {"noise.q_position_m": {"log_uniform": [0.01, 10]},
                      "noise.r_position_m": {"uniform": [0.005, 0.05]},
                      "observations": {"choice": [["position"], ["position", "heading"]]}},
           "n": 200, "seed": 1}
    a, b = parse_sweep(doc), parse_sweep(doc)
    c = parse_sweep({**doc, "seed": 2})
    assert a.points == b.points and a.points != c.points
    q = np.array([p["noise.q_position_m"] for p in a.points])
    assert q.min() >= 0.01 and q.max() <= 10
    # log-uniform: about half of the draws below the geometric mean (0.316)
    assert 0.35 < np.mean(q < math.sqrt(0.1)) < 0.65
    r = np.array([p["noise.r_position_m"] for p in a.points])
    assert r.min() >= 0.005 and r.max() <= 0.05
    assert {tuple(c.observations) for c in a.configs} == {("position",), ("position", "heading")}


# --------------------------------------------------------------------------- likelihood


def test_log_likelihood_closed_form():
    rng = np.random.default_rng(4)
    m = 30
    # scalar updates (heading only): exact with the diagonal
    S = rng.uniform(0.5, 2.0, m)
    nu = rng.normal(0.0, np.sqrt(S))
    innov = np.full((m, 5), np.nan)
    S_diag = np.full((m, 5), np.nan)
    innov[:, 4], S_diag[:, 4] = nu, S
    nis = nu**2 / S
    nis[3] = np.nan  # an update not applied: left out
    ll, n = innovation_log_likelihood(innov, S_diag, nis)
    keep = np.arange(m) != 3
    assert n == m - 1
    assert ll == pytest.approx(float(np.sum(norm.logpdf(nu[keep], 0.0, np.sqrt(S[keep])))),
                               rel=1e-12)
    # two correlated components: exact with the full log det
    C = np.array([[1.0, 0.3], [0.3, 2.0]])
    v = rng.multivariate_normal(np.zeros(2), C, m)
    innov2 = np.full((m, 5), np.nan)
    S2 = np.full((m, 5), np.nan)
    innov2[:, :2], S2[:, :2] = v, np.diag(C)
    nis2 = np.einsum("ki,ij,kj->k", v, np.linalg.inv(C), v)
    exact = float(np.sum(multivariate_normal(np.zeros(2), C).logpdf(v)))
    ll_full, _ = innovation_log_likelihood(innov2, S2, nis2,
                                           np.full(m, np.linalg.slogdet(C)[1]))
    ll_diag, _ = innovation_log_likelihood(innov2, S2, nis2)
    assert ll_full == pytest.approx(exact, rel=1e-12)
    # Hadamard: the diagonal product over-states det S, so the approximation is lower
    assert ll_diag < ll_full


def test_full_and_diagonal_likelihood_agree_for_position_only(sample):
    _, _, prep = sample
    cfg = parse_config({})
    full, n = prep.log_likelihood(cfg, full=True)
    diag, n2 = prep.log_likelihood(cfg, full=False)
    assert n == n2 == 519
    # the north-east correlation of P is small beside R: below 0.01 per update
    assert full >= diag and abs(full - diag) < 0.01 * n
    cfg3 = parse_config({"observations": ["position", "velocity", "heading"]})
    assert prep.log_likelihood(cfg3, full=True)[0] > prep.log_likelihood(cfg3, full=False)[0]


# --------------------------------------------------------------------------- sweeps on the sample


def test_sweep_grid_on_the_sample_matches_solve(sample):
    pre, truth, _ = sample
    space = parse_sweep({"grid": {"noise.q_position_m": [0.05, 1.0, 5.0],
                                  "update.every_s": [1, 4]}})
    seen: list[float] = []
    res = sweep(pre, parse_config({}), space, truth=truth,
                progress=lambda phase, f: seen.append(f))
    assert len(res.rows) == 6 and res.reference == "truth" and seen[-1] == 1.0
    assert [r.values for r in res.rows] == list(space.points)
    for r in res.rows:
        assert r.error is None and r.metrics is not None
        for k in ("horizontal_rms_m", "horizontal_p95_m", "horizontal_max_m", "heading_rms_deg",
                  "nis_mean_over_dof", "within_2_sigma", "log_likelihood"):
            assert math.isfinite(r.metrics[k]), (r.values, k)
        assert r.metrics["horizontal_rms_m"] <= r.metrics["horizontal_p95_m"] \
            <= r.metrics["horizontal_max_m"]
        assert r.config["update"] == {"every_s": r.values["update.every_s"]}
    # 4 s updates: about a quarter of the 1 s updates
    n1 = {r.metrics["n_updates"] for r in res.rows if r.values["update.every_s"] == 1}
    n4 = {r.metrics["n_updates"] for r in res.rows if r.values["update.every_s"] == 4}
    assert len(n1) == len(n4) == 1 and 3.5 < n1.pop() / n4.pop() < 4.5
    best = res.best("horizontal_rms_m")
    sol = solve(pre, parse_config(best.config), truth=truth)
    assert best.metrics["horizontal_rms_m"] == pytest.approx(sol.metrics["horizontal_rms_m"],
                                                             rel=1e-12)
    assert best.metrics["heading_rms_deg"] == pytest.approx(sol.metrics["heading_rms_deg"],
                                                            rel=1e-12)
    assert min(r.metrics["horizontal_rms_m"] for r in res.rows) == \
        best.metrics["horizontal_rms_m"]
    assert res.best("log_likelihood").metrics["log_likelihood"] == \
        max(r.metrics["log_likelihood"] for r in res.rows)
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["n_runs"] == 6 and d["params"] == ["noise.q_position_m", "update.every_s"]
    with pytest.raises(ConfigError):
        res.best("rms")


def test_prepared_metrics_equal_solve_for_other_settings(sample):
    """The fast path mirrors solve(): smoother, augmented, more observations with an outage."""
    pre, truth, prep = sample
    sow0 = pre.report["recording"]["start_gps_sow"]
    docs = [
        {"smoother": True},
        {"model": "augmented", "update": {"every_s": 4}},
        {"observations": ["position", "velocity", "heading"], "velocity_method": "spline",
         "update": {"random_sigma_s": 4, "seed": 2},
         "outages_gps_sow": [[sow0 + 300, sow0 + 330]]},
        {"gps_solution": "pseudorange", "use_reported_sd": False, "loop": "open",
         "interval_mean_inputs": False},
    ]
    for doc in docs:
        cfg = parse_config(doc)
        m = solve(pre, cfg, truth=truth).metrics
        s = prep.score(cfg)
        assert s["horizontal_rms_m"] == pytest.approx(m["horizontal_rms_m"], rel=1e-12), doc
        assert s["heading_rms_deg"] == pytest.approx(m["heading_rms_deg"], rel=1e-12), doc
        assert s["nis_mean_over_dof"] == pytest.approx(
            m["diagnostics"]["nis"]["mean_nis_over_dof"], rel=1e-12), doc
        assert s["within_2_sigma"] == pytest.approx(
            m["diagnostics"]["sigma_honesty"]["within_2_sigma"], rel=1e-12), doc
        assert s["n_updates"] == m["n_updates"]
        errs = [o["max_error_m"] for o in m["outages"] if o["max_error_m"] is not None]
        assert s["outage_max_error_m"] == (max(errs) if errs else None), doc
        if "outages_gps_sow" in doc:
            assert s["outage_max_error_m"] > 0.1  # 30 s without GPS


def test_measurements_are_prepared_once_per_schedule(sample):
    pre, truth, _ = sample
    prep = PreparedRecording(pre, truth)
    space = parse_sweep({"grid": {"noise.q_position_m": [0.1, 1.0], "noise.r_position_m":
                                  [0.01, 0.1], "update.every_s": [1, 2]}})
    res = sweep(prep, None, space)
    assert len(res.rows) == 8 and prep.measurement_builds == 2
    # the larger R (above the reported ~1 cm sd) changes the result; q too
    rms = {(r.values["noise.q_position_m"], r.values["noise.r_position_m"]):
           r.metrics["horizontal_rms_m"] for r in res.rows if r.values["update.every_s"] == 1}
    assert len(set(rms.values())) == 4


def test_parallel_sweep_gives_the_same_rows(sample):
    pre, truth, prep = sample
    space = parse_sweep({"random": {"noise.q_position_m": {"log_uniform": [0.01, 10]},
                                    "noise.q_heading_rad": {"log_uniform": [1e-4, 0.1]}},
                         "n": 8, "seed": 5})
    one = sweep(prep, None, space)
    two = sweep(prep, None, space, n_jobs=2)
    assert two.n_jobs in (1, 2)
    assert [r.values for r in two.rows] == [r.values for r in one.rows]
    assert [r.metrics for r in two.rows] == [r.metrics for r in one.rows]


# --------------------------------------------------------------------------- autotune


def test_autotune_improves_the_likelihood_over_the_paper_defaults(sample):
    pre, truth, prep = sample
    base = parse_config({})
    params = ("noise.q_position_m", "noise.q_velocity_m_s", "noise.q_heading_rad")
    res = autotune(prep, base, params=params, max_evaluations=80)
    assert res.likelihood == "full" and res.n_evaluations == len(res.trace) <= 81 + 2
    assert res.values_before == {"noise.q_position_m": 5.0, "noise.q_velocity_m_s": 2.0,
                                 "noise.q_heading_rad": 0.01}
    # the paper's Q (5 m, 2 m/s as spectral densities) is far too wide for this recording:
    # NIS / dof ~ 1e-5; the tuned Q gives a far larger likelihood and a NIS near its dof
    assert res.log_likelihood_after > res.log_likelihood_before + 1000.0
    assert res.log_likelihood_after == max(t["log_likelihood"] for t in res.trace
                                           if t["log_likelihood"] is not None)
    assert res.values["noise.q_position_m"] < 0.5
    for k in params:
        lo, hi = res.bounds[k]
        assert lo <= res.values[k] <= hi
        assert getattr(res.config.noise, k.split(".")[1]) == pytest.approx(res.values[k])
    nb, na = res.metrics_before["nis_mean_over_dof"], res.metrics_after["nis_mean_over_dof"]
    assert abs(math.log(na)) < abs(math.log(nb)) and 0.1 < na < 3.0
    # against the truth (never seen by the criterion) the tuned filter is not worse
    assert res.metrics_after["horizontal_rms_m"] <= res.metrics_before["horizontal_rms_m"]
    assert res.metrics_after["heading_rms_deg"] < res.metrics_before["heading_rms_deg"]
    # the reported config re-solves to the reported figures
    sol = solve(pre, res.config, truth=truth)
    assert sol.metrics["horizontal_rms_m"] == pytest.approx(
        res.metrics_after["horizontal_rms_m"], rel=1e-12)
    json.dumps(res.to_dict(), allow_nan=False)


def test_autotune_augmented_defaults(sample):
    _, _, prep = sample
    res = autotune(prep, parse_config({"model": "augmented"}), max_evaluations=40)
    assert res.params == ("augmented.acc_noise_m_s2_sqrt_hz", "augmented.gyro_noise_rad_s_sqrt_hz",
                          "augmented.pos_noise_m_sqrt_hz", "noise.r_position_m")
    assert res.likelihood == "diagonal"
    assert res.log_likelihood_after >= res.log_likelihood_before
    assert res.config.augmented.acc_noise_m_s2_sqrt_hz == pytest.approx(
        res.values["augmented.acc_noise_m_s2_sqrt_hz"])


def test_autotune_lbfgsb_and_diagonal(sample):
    _, _, prep = sample
    res = autotune(prep, parse_config({}), params=("noise.q_position_m",), method="L-BFGS-B",
                   likelihood="diagonal", max_evaluations=40)
    assert res.likelihood == "diagonal"
    assert res.log_likelihood_after > res.log_likelihood_before + 1000.0


@pytest.mark.parametrize("method", ["L-BFGS-B", "Nelder-Mead"])
def test_autotune_batches_split_anyhow_give_the_same_result(sample, method):
    """An evaluator that splits every batch into single points, each on a prepared recording
    of its own, evaluated last point first (as chunks on other workers may be): the result
    equals the in-process run's exactly."""
    pre, truth, prep = sample
    base = parse_config({})
    params = ("noise.q_position_m", "noise.r_position_m")
    kw = {"params": params, "method": method, "max_evaluations": 15}
    local = autotune(prep, base, **kw)
    batches: list[int] = []

    def elsewhere(points):
        batches.append(len(points))
        return [log_likelihoods(PreparedRecording(pre, truth), base, [p], full=True)[0]
                for p in reversed(points)][::-1]

    split = autotune(prep, base, **kw, evaluate_batch=elsewhere)
    assert split.trace == local.trace and split.values == local.values
    assert split.log_likelihood_after == local.log_likelihood_after
    assert split.n_evaluations == local.n_evaluations == sum(batches) == len(split.trace)
    assert split.n_batches == local.n_batches == len(batches)
    assert split.metrics_after == local.metrics_after
    assert split.log_likelihood_after > split.log_likelihood_before
    if method == "L-BFGS-B":  # every call: the point and one step per parameter
        assert batches[0] == 3 and all(b <= 3 for b in batches) and batches.count(3) >= 3
    else:  # the initial simplex, then one point at a time
        assert batches[0] == 3 and set(batches[1:]) == {1}
    # no point is evaluated twice (scipy's own calls at evaluated points are looked up)
    seen = [tuple(t["values"].values()) for t in split.trace]
    assert len(set(seen)) == len(seen)


@pytest.mark.parametrize("kw, key", [
    ({"params": ("noise.q_foo",)}, "params.noise.q_foo"),
    ({"params": ("model",)}, "params.model"),
    ({"params": ()}, "params"),
    ({"params": ("noise.q_position_m",), "bounds": {"noise.q_velocity_m_s": (0.1, 1.0)}},
     "bounds.noise.q_velocity_m_s"),
    ({"params": ("noise.q_position_m",), "bounds": {"noise.q_position_m": (1.0, 0.5)}},
     "bounds.noise.q_position_m"),
    ({"params": ("noise.q_position_m",), "method": "BFGS"}, "method"),
    ({"params": ("noise.q_heading_rad",), "base": {"model": "augmented"}},
     "params.noise.q_heading_rad"),
    ({"params": ("noise.r_position_m",), "likelihood": "full", "base": {"model": "augmented"}},
     "likelihood"),
])
def test_autotune_refuses_bad_arguments(sample, kw, key):
    _, _, prep = sample
    base = parse_config(kw.pop("base", {}))
    with pytest.raises(ConfigError) as info:
        autotune(prep, base, **kw)
    assert info.value.key == key
