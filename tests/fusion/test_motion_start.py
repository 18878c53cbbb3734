"""Starts in motion (issue 13, item 2): no rest phase is not an error.

Simulated recordings (``fusion.simulate``, truth from it): a drive that starts at 12 m/s with no
rest phase and a handheld walk (1.4 m/s, 1.8 Hz gait, 2 m turns, stops), each against the same
trajectory with the paper's rest phase first. Augmented filter + RTS, carrier-phase positions
every 4 s, scored against the truth while moving (speed > 1 m/s) from the in-motion run's
convergence time on (``metrics.alignment.convergence``), at the same time after the start of
the motion in both runs. Bar: within 2x of the run with a rest phase.

Measured (printed by the tests): drive smoothed 0.0053 m vs 0.0052 m, forward 0.015 vs
0.016 m after its convergence at 21 s; walk smoothed 0.0065 vs 0.0057 m, forward 0.021 vs
0.029 m after 45 s (over the whole motion, convergence included: drive 0.0052 / 0.018 m, walk
0.0076 / 0.068 m). On the shared sample's tight circuit (9 m corners) driven at 8 m/s the
forward error needs about 60 s instead: the gyro scale error times the mean turn rate of a
circuit of right turns looks like a bias, which the rest phase has not measured either.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fusion.config import parse_config
from fusion.io.truth import Truth, read_truth_csv
from fusion.pipeline import Preprocessed, load_recording, preprocess, solve
from fusion.results import Solution
from fusion.simulate import SimParams, SimResult, simulate_run
from fusion.simulate.params import drive_at_speed_params, walk_params

AUGMENTED_4S: dict[str, Any] = {"model": "augmented", "smoother": True,
                                "update": {"every_s": 4}}


@dataclass
class Run:
    sim: SimResult
    pre: Preprocessed
    truth: Truth
    sol: Solution

    @property
    def motion_start_t_gps_s(self) -> float:
        return self.sim.motion_start_t_gps_s


def _run(d: Path, p: SimParams, cfg: dict[str, Any] = AUGMENTED_4S) -> Run:
    sim = simulate_run(d, p)
    pre = preprocess(load_recording(d))
    truth = read_truth_csv(d / "truth.csv")
    return Run(sim, pre, truth, solve(pre, parse_config(cfg), truth=truth))


def _rms_after(r: Run, after_motion_start_s: float, estimate: str) -> float:
    """Horizontal RMS against the truth while moving, from this long after the motion start."""
    s = r.sol.series
    t = s["t_gps_s"]
    prefix = "fused" if estimate == "smoothed" else "forward"
    e = np.hypot(s[f"{prefix}_north_m"] - s["ref_north_m"], s[f"{prefix}_east_m"] - s["ref_east_m"])
    speed = np.interp(t, r.truth.t_gps_s, np.hypot(r.truth.v_north_m_s, r.truth.v_east_m_s))
    m = (t >= r.motion_start_t_gps_s + after_motion_start_s) & (speed > 1.0)
    m &= t >= r.sol.metrics["filter_start_t_gps_s"]
    assert np.count_nonzero(m) > 1000
    return float(np.sqrt(np.mean(e[m] ** 2)))


def _compare(moving: Run, rest: Run, label: str) -> dict[str, float]:
    al = moving.sol.metrics["alignment"]
    conv = al["convergence"]
    assert conv["t_gps_s"] is not None, conv
    t_conv = conv["t_gps_s"] - moving.motion_start_t_gps_s
    out = {"convergence_s": float(conv["after_alignment_s"])}
    for est in ("smoothed", "forward"):
        out[f"{est}_moving"] = _rms_after(moving, t_conv, est)
        out[f"{est}_rest"] = _rms_after(rest, t_conv, est)
        out[f"{est}_moving_all"] = _rms_after(moving, 0.0, est)
    print(label, {k: round(v, 4) for k, v in out.items()})
    return out


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> tuple[Run, Run]:
    d = tmp_path_factory.mktemp("motion_start")
    moving = _run(d / "at_speed", drive_at_speed_params())
    # the same trajectory (circuit, speed, stop, seed) with the paper's 3 minutes of rest first
    rest = _run(d / "rest", drive_at_speed_params(start_at_speed=False, rest0_s=180.0,
                                                  duration_s=480.0))
    return moving, rest


@pytest.fixture(scope="module")
def walks(tmp_path_factory: pytest.TempPathFactory) -> tuple[Run, Run]:
    d = tmp_path_factory.mktemp("walk")
    moving = _run(d / "walking", walk_params(start_at_speed=True, rest0_s=0.0,
                                             duration_s=240.0))
    rest = _run(d / "rest", walk_params())  # 120 s at rest, then the same 240 s of walking
    return moving, rest


def test_the_simulator_starts_at_speed_and_walks(drives: tuple[Run, Run],
                                                 walks: tuple[Run, Run]) -> None:
    at_speed = drives[0].truth
    v0 = np.hypot(at_speed.v_north_m_s[0], at_speed.v_east_m_s[0])
    assert v0 == pytest.approx(12.0, abs=1e-4)  # moving at the first sample: no rest phase
    walk = walks[0].truth
    speed = np.hypot(walk.v_north_m_s, walk.v_east_m_s)
    walking = speed > 1.0
    assert 1.4 <= np.mean(speed[walking]) <= 1.75
    assert np.count_nonzero(speed == 0.0) / speed.size > 0.05  # standing still at times
    # the gait: the along-track speed oscillates at the step rate (1.8 Hz)
    rate = 1.0 / np.median(np.diff(walk.t_gps_s))
    seg = speed[walking][: int(60 * rate)]
    spec = np.abs(np.fft.rfft(seg - seg.mean()))
    freq = np.fft.rfftfreq(seg.size, 1.0 / rate)
    assert freq[np.argmax(spec)] == pytest.approx(1.8, abs=0.1)
    # tight turns: 2 m radius at walking speed, about 40 deg/s
    yaw_rate = np.abs(np.gradient(np.unwrap(np.radians(walk.heading_deg)), walk.t_gps_s))
    assert 0.6 < float(np.max(yaw_rate[walking])) < 1.2


def test_a_drive_at_speed_has_no_rest_phase_and_says_why(drives: tuple[Run, Run]) -> None:
    moving, rest = drives
    rep = moving.pre.report["calibration"]["rest"]
    assert rep["found"] is False and rep["gnss_checked"] is True
    assert "GNSS speed is 12.0 m/s" in rep["reason"]
    assert "steady straight motion" in moving.pre.report["calibration"]["levelling"]
    assert rest.pre.report["calibration"]["rest"]["found"] is True
    al = moving.sol.metrics["alignment"]
    assert al["mode"] == "in_motion" and al["speed_m_s"] == pytest.approx(12.0, abs=0.1)
    assert al["t_gps_s"] - moving.sim.t0_gps_s < 5.0  # at the first GPS epochs
    assert al["bias_prior"]["source"].startswith("sensor class")
    assert al["warnings"] == []
    assert rest.sol.metrics["alignment"]["mode"] == "rest"


def test_a_drive_at_speed_within_2x_of_the_run_with_rest(drives: tuple[Run, Run]) -> None:
    r = _compare(*drives, "drive at speed vs with rest")
    assert r["convergence_s"] < 60.0
    assert r["smoothed_moving"] <= 2.0 * r["smoothed_rest"]
    assert r["forward_moving"] <= 2.0 * r["forward_rest"]


def test_a_walk_that_starts_walking_within_2x_of_the_walk_with_rest(
        walks: tuple[Run, Run]) -> None:
    moving, rest = walks
    assert moving.pre.report["calibration"]["rest"]["found"] is False
    assert moving.sol.metrics["alignment"]["mode"] == "in_motion"
    r = _compare(moving, rest, "walk, starting to walk vs with rest")
    assert r["convergence_s"] < 90.0
    assert r["smoothed_moving"] <= 2.0 * r["smoothed_rest"]
    assert r["forward_moving"] <= 2.0 * r["forward_rest"]


def test_the_papers_lkf_without_rest_warns_that_the_biases_are_unestimated(
        tmp_path: Path) -> None:
    p = drive_at_speed_params(duration_s=120.0, stops=0)
    r = _run(tmp_path / "lkf", p, {"model": "paper_lkf", "update": {"every_s": 4}})
    warnings = r.sol.metrics["alignment"]["warnings"]
    assert any(w["code"] == "turn_on_biases_unestimated" for w in warnings), warnings
    # and at the top of the solution's checks, where the pages show them
    assert any(w["code"] == "turn_on_biases_unestimated"
               for w in r.sol.metrics["self_checks"]["warnings"])
    assert "bias_prior" not in r.sol.metrics["alignment"]


def test_the_cli_writes_the_scenarios(tmp_path: Path) -> None:
    from fusion.simulate.__main__ import main

    assert main([str(tmp_path / "walk"), "--scenario", "walk-moving", "--minutes", "1.5",
                 "--seed", "3"]) == 0
    truth = read_truth_csv(tmp_path / "walk" / "truth.csv")
    assert np.hypot(truth.v_north_m_s[0], truth.v_east_m_s[0]) > 1.3  # walking from the start
    assert truth.t_gps_s[-1] - truth.t_gps_s[0] == pytest.approx(90.0, abs=0.1)



def test_a_minute_of_highway_at_30_m_s_is_not_a_rest_phase(tmp_path: Path) -> None:
    """The issue's case: 60 s logged at 30 m/s on a smooth highway (gentle 1 km curves). The
    IMU is as quiet as at rest; the GNSS says 30 m/s, so there is no rest phase, the filter
    aligns at the first epochs and the track moves with the car (it sat still for 57 s).
    Measured: the IMU alone looked at rest for 32 s; smoothed 0.018 m, forward 0.029 m."""
    p = drive_at_speed_params(speed_m_s=30.0, l1_m=2000.0, l2_m=1000.0, radius_m=1000.0,
                              transition_m=50.0, duration_s=60.0, stops=0, rest1_s=0.0)
    r = _run(tmp_path / "highway", p)
    rest = r.pre.report["calibration"]["rest"]
    assert rest["found"] is False and "GNSS speed is 30.0 m/s" in rest["reason"]
    al = r.sol.metrics["alignment"]
    assert al["mode"] == "in_motion" and al["t_gps_s"] - r.sim.t0_gps_s < 5.0
    assert r.sol.metrics["horizontal_rms_m"] < 0.1  # against the truth, from the alignment on
