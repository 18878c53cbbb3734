"""The configuration matrix: every documented configuration key and value over every input
kind, with and without truth. Every run either succeeds with complete, strictly parseable
outputs, or is refused before the filter runs (ConfigError / exit code 2) naming the setting.

Input kinds (tests/matrix_recordings.py, simulated once per session): DAQ runs as text with a
separate marker, float32 with a marker swallowing a PPS pulse, float64 with a GPS outage and
missing PPS pulses, text after the 2017 leap second and just after the 1999 one; IMU logs
timed by a .tag and by a constant offset.

Combinations are drawn by hypothesis (derandomized: the same examples on every run;
``MATRIX_EXAMPLES`` sets how many, ``make matrix`` runs many more), plus a fixed grid of the
paper's cases on every kind. Most go through ``solve`` on the preprocessed recording and the
CLI's own output writer; a share goes through ``python -m fusion process`` in-process (its
``main`` with argv), and two as real subprocesses.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st
from matrix_recordings import IMU_LOG_KINDS, KINDS, make_recording

from fusion.cli import OUTPUT_FILES, write_process_outputs
from fusion.cli import main as cli_main
from fusion.errors import ConfigError
from fusion.jsonout import loads_strict
from fusion.pipeline import (
    TRAJECTORY_COLUMNS,
    Preprocessed,
    load_recording,
    load_truth,
    parse_config,
    preprocess,
    solve,
)
from fusion.timing.timebase import t_gps_s_to_week_sow

MAX_EXAMPLES = int(os.environ.get("MATRIX_EXAMPLES", "300"))
CLI_EXAMPLES = max(1, int(os.environ.get("MATRIX_CLI_EXAMPLES", "6")))
REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")

# --------------------------------------------------------------------------- recordings


@pytest.fixture(scope="session")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("matrix")
    return {k: make_recording(k, root / k) for k in KINDS}


@pytest.fixture(scope="session")
def prepared(recordings: dict[str, Path]) -> dict[str, tuple[Preprocessed, Any]]:
    return {k: (preprocess(load_recording(d)), load_truth(d / "truth.csv"))
            for k, d in recordings.items()}


# --------------------------------------------------------------------------- configurations

AUGMENTED = st.fixed_dictionaries({}, optional={
    "formulation": st.sampled_from(["ekf", "lkf"]),
    "bias_model": st.sampled_from(["gauss_markov", "random_walk"]),
    "scale_factors": st.booleans(),
    "nhc": st.booleans(),
    "zupt": st.booleans(),
    "zupt_yaw_rate": st.booleans(),
    "noise_floor_from_rest": st.booleans(),
    "acc_bias_sigma_m_s2": st.sampled_from([1e-3, 5e-3, 2e-2]),
    "gyro_bias_sigma_rad_s": st.sampled_from([3e-5, 1e-4, 1e-3]),
    "acc_bias_p0_m_s2": st.sampled_from([0.0, 0.05]),
    "gyro_noise_rad_s_sqrt_hz": st.sampled_from([1e-4, 3e-4, 3e-3]),
    "nhc_sigma_m_s": st.sampled_from([0.02, 0.05, 0.5]),
    "lever_arm_b_m": st.sampled_from([[0.0, 0.0], [0.3, -0.1]]),
})
UPDATE = st.one_of(
    st.sampled_from([1, 2, 4, 10]).map(lambda s: {"every_s": s}),
    st.tuples(st.sampled_from([2, 4]), st.integers(0, 5)).map(
        lambda a: {"random_sigma_s": a[0], "seed": a[1]}),
    st.just({"all_epochs": True}),
)
OBSERVATIONS = st.lists(st.sampled_from(["position", "velocity", "heading"]), min_size=1,
                        max_size=3, unique=True)
# outages as fractions of the recording, mapped to seconds of week by the test
OUTAGES = st.lists(st.tuples(st.floats(0.0, 0.95), st.floats(0.02, 0.3)), max_size=2)


@st.composite
def configs(draw: st.DrawFn) -> dict[str, Any]:
    doc: dict[str, Any] = draw(st.fixed_dictionaries({}, optional={
        "model": st.sampled_from(["paper_lkf", "augmented"]),
        "gps_solution": st.sampled_from(["carrier_phase", "pseudorange"]),
        "update": UPDATE,
        "observations": OBSERVATIONS,
        "smoother": st.booleans(),
        "loop": st.sampled_from(["closed", "open"]),
        "velocity_method": st.sampled_from(["central", "spline", "backward"]),
        "use_reported_sd": st.booleans(),
        "interval_mean_inputs": st.booleans(),
        "noise": st.fixed_dictionaries({}, optional={
            "q_position_m": st.sampled_from([0.5, 5.0]),
            "r_position_m": st.sampled_from([0.01, 0.5]),
            "q_heading_rad": st.sampled_from([0.001, 0.01])}),
    }))
    if draw(st.booleans()):
        doc["outages_fraction"] = draw(OUTAGES)
    if doc.get("model") == "augmented" and draw(st.booleans()):
        doc["augmented"] = draw(AUGMENTED)
    return doc


# each: (edit of a valid document, the key the refusal must name)
INVALID = [
    ({"updates": {"every_s": 1}}, "updates"),
    ({"model": "ukf"}, "model"),
    ({"gps_solution": "rtk"}, "gps_solution"),
    ({"update": {"every_s": -1}}, "update.every_s"),
    ({"update": {"every_s": 1, "all_epochs": True}}, "update"),
    ({"update": {"random_sigma_s": 4, "seed": -2}}, "update.seed"),
    ({"observations": []}, "observations"),
    ({"observations": ["position", "attitude"]}, "observations"),
    ({"outages_gps_sow": [[10.0, 5.0]]}, "outages_gps_sow[0]"),
    ({"loop": "half"}, "loop"),
    ({"velocity_method": "forward"}, "velocity_method"),
    ({"smoother": "yes"}, "smoother"),
    ({"use_reported_sd": 1}, "use_reported_sd"),
    ({"interval_mean_inputs": None}, "interval_mean_inputs"),
    ({"noise": {"r_position_m": 0}}, "noise.r_position_m"),
    ({"noise": {"r_pos": 1}}, "noise.r_pos"),
    ({"model": "augmented", "augmented": {"bias": 1}}, "augmented.bias"),
    ({"model": "augmented", "augmented": {"formulation": "ukf"}}, "augmented.formulation"),
    ({"model": "augmented", "augmented": {"smoother": True}}, "augmented.smoother"),
]


def concrete(doc: dict[str, Any], pre: Preprocessed) -> dict[str, Any]:
    """The drawn document with its outage fractions as seconds of week of this recording."""
    doc = json.loads(json.dumps(doc))
    fr = doc.pop("outages_fraction", None)
    if fr is not None:
        t0, t1 = float(pre.t_gps_s[0]), float(pre.t_gps_s[-1])
        outs = []
        for a, d in fr:
            start = t0 + a * (t1 - t0)
            _, sow = t_gps_s_to_week_sow(np.array([start, start + d * (t1 - t0)]))
            if sow[1] > sow[0]:  # a window across the week's end is not drawn
                outs.append([round(float(sow[0]), 3), round(float(sow[1]), 3)])
        doc["outages_gps_sow"] = outs
    return doc


# --------------------------------------------------------------------------- the judge


def check_solution(sol: Any, pre: Preprocessed, cfg_doc: dict[str, Any], truth: bool) -> None:
    """A successful run: complete series, honest metrics, strict JSON."""
    m = sol.metrics
    i0 = int(np.searchsorted(pre.t_gps_s, m["filter_start_t_gps_s"]))
    for key in ("fused_north_m", "fused_east_m", "fused_heading_deg", "sd_north_m"):
        col = sol.series[key]
        assert col.shape == pre.t_gps_s.shape
        assert np.all(np.isfinite(col[i0:])), f"{key}: non-finite after the filter start"
    text = json.dumps(m, default=str)  # numpy values are fine here; the dump below is strict
    assert text
    from fusion.jsonout import dumps

    back = loads_strict(dumps(m))
    assert back["reference"] == ("truth" if truth else "carrier_phase")
    cov = back["coverage"]
    assert cov["scored_samples"] > 0 and cov["scored_s"] > 0
    for v in cov["unscored_s"].values():
        assert isinstance(v, float) and 0.0 <= v <= pre.t_gps_s[-1] - pre.t_gps_s[0]
    if not truth:
        assert cov["scored_epochs"] > 0
    assert back["horizontal_rms_m"] is not None and back["horizontal_rms_m"] >= 0.0
    # not garbage: within the size of the circuit (a pseudorange-aligned heading through a
    # long drawn outage drifts by tens of metres, honestly reported), or said out loud
    codes = {w["code"] for w in back["self_checks"]["warnings"]}
    if "position" not in cfg_doc.get("observations", ["position"]):
        assert "position_unobserved" in codes
    else:
        assert back["horizontal_rms_m"] < 300.0, back["horizontal_rms_m"]
    if not truth:
        w = back["withheld"]["fused"]
        assert w["coverage"]["scored_epochs"] == w["n_epochs"]
        if cfg_doc.get("gps_solution") == "pseudorange":  # no carrier-phase epoch used
            assert w["n_reference_epochs_used"] == 0 and w["n_epochs"] > 0
        if w["n_epochs"]:
            assert 0.0 <= w["rms_m"] < (300.0 if "position_unobserved" not in codes
                                        else math.inf)
        else:  # every fixed epoch was used: nothing withheld, and it says so
            assert w["rms_m"] is None and w["why_none"]
    for o in back["outages"]:
        assert o["scored"] == (o["max_error_m"] is not None)
        if not o["scored"]:
            assert "no reference" in o["why_not_scored"]
    if cfg_doc.get("smoother"):
        assert back["estimate"] == "smoothed" and "coverage" in back["forward"]


def check_outputs(out: Path, n_samples: int) -> dict[str, Any]:
    """The CLI's output folder: every file, complete, strict JSON; returns metrics.json."""
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    docs = {p.name: loads_strict(p.read_text()) for p in out.glob("*.json")}
    for name in ("fused.csv", "ins.csv"):
        with (out / name).open(newline="") as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == list(TRAJECTORY_COLUMNS)
        assert len(rows) == n_samples + 1
        for r in (rows[1], rows[len(rows) // 2], rows[-1]):
            assert len(r) == len(TRAJECTORY_COLUMNS)
            assert all(v == "" or math.isfinite(float(v)) for v in r)
    m = docs["metrics.json"]
    assert "config" in m and "coverage" in m
    return m


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        rc = cli_main(argv)
    return rc, o.getvalue(), e.getvalue()


# --------------------------------------------------------------------------- drawn matrix

KIND = st.sampled_from(KINDS)


@settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(kind=KIND, doc=configs(), with_truth=st.booleans())
def test_drawn_configurations_solve_or_refuse(prepared, kind: str, doc: dict[str, Any],
                                              with_truth: bool) -> None:
    pre, truth = prepared[kind]
    cfg_doc = concrete(doc, pre)
    note(f"kind={kind} truth={with_truth} config={json.dumps(cfg_doc)}")
    cfg = parse_config(cfg_doc)  # documented values: never refused
    if cfg.gps_solution not in pre.tracks:  # an IMU log has one solution
        with pytest.raises(ConfigError) as info:
            solve(pre, cfg)
        assert info.value.key == "gps_solution"
        return
    sol = solve(pre, cfg, truth=truth if with_truth else None)
    check_solution(sol, pre, cfg_doc, with_truth)


@settings(max_examples=max(20, MAX_EXAMPLES // 5), deadline=None, derandomize=True,
          database=None)
@given(doc=configs(), bad=st.sampled_from(INVALID))
def test_invalid_settings_are_refused_naming_the_key(doc: dict[str, Any],
                                                     bad: tuple[dict[str, Any], str]) -> None:
    edit, key = bad
    doc = {k: v for k, v in doc.items() if k != "outages_fraction"}
    if "augmented" in edit:
        doc.pop("augmented", None)
    doc.update(edit)
    with pytest.raises(ConfigError) as info:
        parse_config(doc)
    assert info.value.key == key, str(info.value)


def test_cli_writer_on_drawn_configurations(prepared, tmp_path: Path) -> None:
    """The CLI's output writer (``fusion.cli.write_process_outputs``) on every kind, with
    and without truth, without preprocessing each time."""
    docs = [{}, {"model": "augmented", "smoother": True, "update": {"every_s": 4}},
            {"gps_solution": "pseudorange", "smoother": True},
            {"update": {"all_epochs": True}, "observations": ["position", "velocity"]}]
    for i, kind in enumerate(KINDS):
        pre, truth = prepared[kind]
        for j, d in enumerate(docs[i % 2::2]):
            cfg = parse_config(d)
            if cfg.gps_solution not in pre.tracks:
                continue
            for with_truth in (False, True):
                sol = solve(pre, cfg, truth=truth if with_truth else None)
                out = tmp_path / f"{kind}-{j}-{with_truth}"
                write_process_outputs(out, pre, sol)
                m = check_outputs(out, pre.t_gps_s.size)
                assert m["config"] == sol.config


# --------------------------------------------------------------------------- the paper's grid

PAPER_GRID = {
    "lkf cp 1 s": {},
    "lkf cp 4 s": {"update": {"every_s": 4}},
    "lkf cp random 4 s": {"update": {"random_sigma_s": 4, "seed": 1}},
    "lkf pr 1 s": {"gps_solution": "pseudorange"},
    "lkf cp all epochs": {"update": {"all_epochs": True}},
    "lkf cp pos+vel+heading": {"observations": ["position", "velocity", "heading"]},
    "aug nhc zupt rts cp 4 s": {"model": "augmented", "smoother": True,
                                "update": {"every_s": 4}},
    "aug rts pr 1 s": {"model": "augmented", "smoother": True, "gps_solution": "pseudorange"},
    "aug rts outage": {"model": "augmented", "smoother": True, "outages_fraction": [[0.7, 0.1]]},
    "lkf open loop outage": {"loop": "open", "outages_fraction": [[0.7, 0.1]]},
}


@pytest.mark.parametrize("case", list(PAPER_GRID))
@pytest.mark.parametrize("kind", KINDS)
def test_paper_grid(prepared, kind: str, case: str) -> None:
    pre, truth = prepared[kind]
    cfg_doc = concrete(PAPER_GRID[case], pre)
    cfg = parse_config(cfg_doc)
    if cfg.gps_solution not in pre.tracks:
        assert kind in IMU_LOG_KINDS
        with pytest.raises(ConfigError, match="gps_solution"):
            solve(pre, cfg)
        return
    for t in (None, truth):
        sol = solve(pre, cfg, truth=t)
        check_solution(sol, pre, cfg_doc, t is not None)
    if kind not in IMU_LOG_KINDS and case in ("lkf cp 1 s", "aug nhc zupt rts cp 4 s"):
        # against truth the paper's bars hold on these short runs too
        assert sol.metrics["horizontal_rms_m"] < 0.1


# --------------------------------------------------------------------------- through the CLI


@settings(max_examples=CLI_EXAMPLES, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(kind=KIND, doc=configs(), with_truth=st.booleans())
def test_cli_in_process(recordings, prepared, tmp_path_factory, kind: str, doc: dict[str, Any],
                        with_truth: bool) -> None:
    run = recordings[kind]
    pre, _ = prepared[kind]
    work = tmp_path_factory.mktemp("cli")
    cfg_doc = concrete(doc, pre)
    note(f"kind={kind} truth={with_truth} config={json.dumps(cfg_doc)}")
    (work / "c.json").write_text(json.dumps(cfg_doc))
    argv = ["process", str(run), "--out", str(work / "out"), "--config", str(work / "c.json")]
    if with_truth:
        argv += ["--truth", str(run / "truth.csv")]
    rc, out, err = run_cli(argv)
    if parse_config(cfg_doc).gps_solution not in pre.tracks:
        assert rc == 2 and "gps_solution" in err and not (work / "out").exists()
        return
    assert rc == 0, err
    m = check_outputs(work / "out", pre.t_gps_s.size)
    if not with_truth:
        assert f"at {m['coverage']['scored_epochs']:,} carrier-phase fixed epochs" in out


@pytest.mark.parametrize(("edit", "key"), INVALID[:6])
def test_cli_refuses_before_any_work(recordings, tmp_path: Path, edit: dict[str, Any],
                                     key: str) -> None:
    (tmp_path / "c.json").write_text(json.dumps(edit))
    rc, out, err = run_cli(["process", str(recordings["daq_text"]), "--out",
                            str(tmp_path / "out"), "--config", str(tmp_path / "c.json")])
    assert rc == 2 and key in err and out == ""
    assert not (tmp_path / "out").exists()


def test_cli_failure_leaves_no_partial_outputs(recordings, tmp_path: Path) -> None:
    """A run that fails after preprocessing (the IMU log has no pseudorange solution) leaves
    nothing; over an earlier complete output it leaves that output as it was."""
    run = recordings["imulog_tag"]
    rc, _, _ = run_cli(["process", str(run), "--out", str(tmp_path / "out")])
    assert rc == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()}
    (tmp_path / "c.json").write_text(json.dumps({"gps_solution": "pseudorange"}))
    for target in ("out", "new"):
        rc, _, err = run_cli(["process", str(run), "--out", str(tmp_path / target),
                              "--config", str(tmp_path / "c.json")])
        assert rc == 2 and "gps_solution" in err
    assert not (tmp_path / "new").exists()
    assert {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folder


@pytest.mark.parametrize("kind", ["daq_float64_outage", "imulog_offset"])
def test_cli_subprocess(recordings, prepared, tmp_path: Path, kind: str) -> None:
    """The documented command as a user runs it: pseudorange without truth (it crashed)."""
    (tmp_path / "c.json").write_text(json.dumps(
        {"gps_solution": "pseudorange" if kind not in IMU_LOG_KINDS else "carrier_phase",
         "smoother": True}))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-m", "fusion", "process", str(recordings[kind]),
                        "--out", str(tmp_path / "out"), "--config", str(tmp_path / "c.json")],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr
    m = check_outputs(tmp_path / "out", prepared[kind][0].t_gps_s.size)
    cov = m["coverage"]
    assert f"at {cov['scored_epochs']:,} carrier-phase fixed epochs" in r.stdout
    if kind == "daq_float64_outage":  # 15 s without GPS, partly while moving
        assert cov["unscored_s"]["outages"] > 1.0
        assert "s of outages" in r.stdout and "not scored (no reference)" in r.stdout


def test_strict_json_check_catches_non_finite(tmp_path: Path, json_output_problems) -> None:
    """The session's output check (tests/conftest.py) refuses NaN in an output folder."""
    out = tmp_path / "o"
    out.mkdir()
    (out / "metrics.json").write_text('{"a": NaN}')
    (out / "sync.json").write_text('{"a": 1.0}')
    problems = json_output_problems(tmp_path)
    assert len(problems) == 1 and "metrics.json" in problems[0]
    (out / "metrics.json").write_text('{"a": null, "a_null_reason": "not finite: nan"}')
    assert json_output_problems(tmp_path) == []


def test_strict_dump_turns_non_finite_into_null_with_a_reason(tmp_path: Path) -> None:
    """sync.json's time_offset_estimates.positions.sigma_s was NaN and crashed the writer."""
    from fusion.jsonout import dumps, finite_json, write_json

    doc = {"time_offset_estimates": {"positions": {"sigma_s": float("nan"), "offset_s": 0.1}},
           "series": np.array([1.0, np.inf, -np.inf]), "n": np.int64(3), "ok": np.bool_(True),
           "t": (np.float32(2.5), float("-inf")), "given": {"x": math.nan, "x_null_reason": "k"}}
    back = loads_strict(dumps(doc))
    pos = back["time_offset_estimates"]["positions"]
    assert pos == {"sigma_s": None, "sigma_s_null_reason": "not finite: nan", "offset_s": 0.1}
    assert back["series"] == [1.0, None, None] and back["n"] == 3 and back["ok"] is True
    assert back["t"] == [2.5, None] and back["given"] == {"x": None, "x_null_reason": "k"}
    assert finite_json({"a": np.float64(np.inf)}) == {"a": None, "a_null_reason":
                                                      "not finite: +inf"}
    write_json(tmp_path / "s.json", doc)
    assert loads_strict((tmp_path / "s.json").read_text()) == back
    assert [p.name for p in tmp_path.iterdir()] == ["s.json"]  # no temp file left
    with pytest.raises(ValueError):
        loads_strict('{"a": NaN}')
