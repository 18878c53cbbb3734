"""fusion.timing.timesync: pulses, DAQ clock fit and absolute labelling by the marker.

Synthetic channels are generated here from first principles: PPS high for 0.1 s from every
integer GPS second, a 0.5 s marker OR-ed in, a first-order analog rise (sharp fall, as in the
shared sample), 10 mV noise, 16-bit quantisation over +-10 V, and a DAQ clock off nominal.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from fusion.errors import ProcessingError
from fusion.timing.timebase import GPS_EPOCH, t_gps_s_to_week_sow
from fusion.timing.timesync import detect_pulses, synchronise

NOMINAL_HZ = 25.0


@dataclass
class Channel:
    v: np.ndarray
    t0_gps_s: float
    ppm: float
    marker_start_gps_s: float


def _quantise(v: np.ndarray) -> np.ndarray:
    lsb = 20.0 / 65536.0
    return np.clip(np.round(v / lsb) * lsb, -10.0, 10.0 - lsb)


def make_channel(
    *,
    seed: int,
    ppm: float,
    marker_utc: datetime,
    leap_s: int,
    marker_offset_s: float,
    t0_before_marker_s: float = 40.3,
    duration_s: float = 600.0,
    tau_s: float = 0.003,
    high_V: float = 5.0,
    noise_V: float = 0.01,
    missing_pps_gps_s: tuple[float, ...] = (),
    extra_markers_gps_s: tuple[float, ...] = (),
) -> Channel:
    """A time-reference channel; the marker starts marker_offset_s into its UTC second."""
    rng = np.random.default_rng(seed)
    marker_gps = (marker_utc - GPS_EPOCH).total_seconds() + leap_s + marker_offset_s
    t0 = marker_gps - t0_before_marker_s
    rate = NOMINAL_HZ * (1.0 + ppm * 1e-6)
    n = int(duration_s * NOMINAL_HZ)
    t = t0 + np.arange(n) / rate
    # ideal high intervals
    intervals = []
    for k in np.arange(np.floor(t[0]) - 1, np.ceil(t[-1]) + 1):
        if float(k) not in missing_pps_gps_s:
            intervals.append((float(k), float(k) + 0.1))
    for m in (marker_gps, *extra_markers_gps_s):
        intervals.append((m, m + 0.5))
    intervals.sort()
    merged: list[list[float]] = []
    for a, b in intervals:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    v = np.zeros(n)
    starts = np.array([m[0] for m in merged])
    ends = np.array([m[1] for m in merged])
    j = np.searchsorted(starts, t, side="right") - 1
    ok = j >= 0
    inside = np.zeros(n, dtype=bool)
    inside[ok] = t[ok] < ends[j[ok]]
    dt = t[inside] - starts[j[inside]]
    v[inside] = high_V * (1.0 - np.exp(-dt / tau_s))  # first-order analog rise, sharp fall
    v += rng.normal(0.0, noise_V, n)
    return Channel(_quantise(v), t0, ppm, marker_gps)


D1998 = datetime(1998, 5, 14, 9, 58, 45, tzinfo=UTC)


def _check(ch: Channel, marker_utc: datetime, leap: int, *, tol_ppm: float | None = None) -> None:
    """First-sample time within 1 ms; clock within 1 ppm when the edge phase sweeps over more
    than two samples (the data then fix the rise time), else within 5 ppm (a family of about
    equally good fits: see the section comment of fusion.timing.timesync._edge_posterior)."""
    sweep = abs(ch.ppm) * 1e-6 * ch.v.size
    if tol_ppm is None:
        tol_ppm = 1.0 if sweep > 2.0 else 5.0
    cs = synchronise(ch.v, NOMINAL_HZ, marker_utc)
    assert cs.gps_minus_utc_s == leap
    assert abs(cs.t0_gps_s - ch.t0_gps_s) < 1e-3, (cs.t0_gps_s - ch.t0_gps_s, cs.to_dict())
    assert abs(cs.clock_ppm - ch.ppm) < tol_ppm, cs.to_dict()
    # whole run: every sample within 1 ms
    t = cs.t_gps_s(ch.v.size)
    t_true = ch.t0_gps_s + np.arange(ch.v.size) / (NOMINAL_HZ * (1 + ch.ppm * 1e-6))
    assert np.max(np.abs(t - t_true)) < (1e-3 if sweep > 2.0 else 3e-3)
    assert abs(cs.marker_t_gps_s - ch.marker_start_gps_s) < 0.11
    json.dumps(cs.to_dict())


@pytest.mark.parametrize("ppm", [-100.0, 150.0])
def test_clock_error_recovered(ppm: float) -> None:
    ch = make_channel(seed=1, ppm=ppm, marker_utc=D1998, leap_s=12, marker_offset_s=0.43)
    _check(ch, D1998, 12)


def test_rise_time_other_than_prior_is_fitted_when_edges_wrap() -> None:
    # +150 ppm sweeps the edge phase over 2.25 samples in 600 s: tau is identified by the data
    ch = make_channel(seed=2, ppm=150.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.2,
                      tau_s=0.0015)
    cs = synchronise(ch.v, NOMINAL_HZ, D1998)
    assert cs.edge_model == "first-order"
    assert abs(cs.rise_tau_s - 0.0015) < 0.0002
    assert abs(cs.t0_gps_s - ch.t0_gps_s) < 5e-4
    assert abs(cs.clock_ppm - 150.0) < 0.5


def test_marker_swallows_pps() -> None:
    # marker starts 0.3 s before a PPS: the PPS is inside the marker
    ch = make_channel(seed=3, ppm=-100.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.7)
    cs = synchronise(ch.v, NOMINAL_HZ, D1998)
    assert cs.n_pps_swallowed == 1 and cs.n_pps_missing == 0
    _check(ch, D1998, 12)


def test_marker_merged_with_following_pps() -> None:
    # marker starts 0.55 s into its second: it ends 0.05 s after the next PPS edge, so the
    # merged pulse lasts 0.55 s
    ch = make_channel(seed=4, ppm=150.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.55)
    p = detect_pulses(ch.v)
    long = p.duration_samples[p.duration_samples > 5] / NOMINAL_HZ
    assert long.size == 1 and 0.53 < long[0] < 0.57
    cs = synchronise(ch.v, NOMINAL_HZ, D1998)
    assert cs.n_pps_swallowed == 1
    _check(ch, D1998, 12)


def test_marker_started_while_pps_high() -> None:
    # marker starts 0.05 s after the PPS edge: the merged pulse rises on the PPS edge
    ch = make_channel(seed=5, ppm=150.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.05)
    cs = synchronise(ch.v, NOMINAL_HZ, D1998)
    assert cs.n_pps_swallowed == 1
    _check(ch, D1998, 12)


@pytest.mark.parametrize("offset", [0.02, 0.98])
def test_marker_near_both_ends_of_its_second(offset: float) -> None:
    ch = make_channel(seed=6, ppm=-100.0, marker_utc=D1998, leap_s=12, marker_offset_s=offset)
    _check(ch, D1998, 12)


def test_missing_pps() -> None:
    marker_gps = (D1998 - GPS_EPOCH).total_seconds() + 12
    missing = (marker_gps + 100, marker_gps + 101, marker_gps + 300)
    ch = make_channel(seed=7, ppm=150.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.4,
                      missing_pps_gps_s=missing)
    cs = synchronise(ch.v, NOMINAL_HZ, D1998)
    assert cs.n_pps_missing == 3 and cs.n_pps_swallowed == 0  # the marker at +0.4 swallows none
    _check(ch, D1998, 12)


@pytest.mark.parametrize(
    ("marker_utc", "leap"),
    [
        (datetime(2016, 12, 31, 23, 59, 40, tzinfo=UTC), 17),
        (datetime(2017, 1, 1, 0, 0, 20, tzinfo=UTC), 18),
        (datetime(1998, 12, 31, 23, 59, 30, tzinfo=UTC), 12),
        (datetime(1999, 1, 1, 0, 0, 30, tzinfo=UTC), 13),
    ],
)
def test_leap_second_boundaries(marker_utc: datetime, leap: int) -> None:
    ch = make_channel(seed=8, ppm=-100.0, marker_utc=marker_utc, leap_s=leap,
                      marker_offset_s=0.37)
    _check(ch, marker_utc, leap)


def test_marker_in_first_second_of_recording() -> None:
    ch = make_channel(seed=9, ppm=150.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.6,
                      t0_before_marker_s=0.3)
    _check(ch, D1998, 12)


def test_marker_in_last_second_of_recording() -> None:
    # the recording ends 0.7 s after the marker started (its 0.5 s are complete)
    ch = make_channel(seed=10, ppm=-100.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.1,
                      t0_before_marker_s=600.0 / (1 - 100e-6) - 0.7)
    _check(ch, D1998, 12)


def test_high_level_other_than_5V() -> None:
    ch = make_channel(seed=11, ppm=-100.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.3,
                      high_V=3.3)
    p = detect_pulses(ch.v)
    assert abs(p.high_V - 3.3) < 0.01 and abs(p.low_V) < 0.01
    _check(ch, D1998, 12)


def test_detect_pulses_subsample_with_known_tau() -> None:
    ch = make_channel(seed=12, ppm=150.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.3)
    rate = NOMINAL_HZ * (1 + 150e-6)
    p = detect_pulses(ch.v, rise_tau_samples=0.003 * NOMINAL_HZ)
    pps = p.duration_samples < 5
    x = p.rise_idx[pps]
    t = ch.t0_gps_s + x / rate
    err = t - np.round(t)
    on_rise = p.rise_fraction[pps] < 1 - p.edge_floor
    assert on_rise.sum() > 50
    # an edge sample on the rise locates its edge to a fraction of a millisecond (least well
    # near saturation, where 10 mV of noise is a large part of 1 - f)
    mid_rise = p.rise_fraction[pps] < 0.9
    assert np.max(np.abs(err[mid_rise])) < 2e-4
    assert np.max(np.abs(err[on_rise])) < 1.5e-3
    # the others only know their interval: within a sample
    assert np.max(np.abs(err)) < 1.0 / NOMINAL_HZ
    dur = p.duration_samples[pps] / rate
    assert np.all(np.abs(dur - 0.1) < 0.045)


def test_no_edge_on_the_rise_is_flagged() -> None:
    # 20 ppm over 600 s sweeps the edge phase by 0.3 samples; started at 0.5 sample after the
    # edge, no edge sample ever falls on the 3 ms rise: only intervals are known
    rate = NOMINAL_HZ * (1 + 20e-6)
    ch = make_channel(seed=20, ppm=20.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.3,
                      t0_before_marker_s=40.0 - 0.5 / rate)
    cs = synchronise(ch.v, NOMINAL_HZ, D1998)
    assert cs.n_edges_on_rise == 0
    assert cs.timing_note is not None and "interval" in cs.timing_note
    assert abs(cs.t0_gps_s - ch.t0_gps_s) < 0.5 / NOMINAL_HZ  # within half a sample


def test_no_edge_on_a_rise_or_fall_at_a_near_nominal_clock(tmp_path: Path) -> None:
    """-1 ppm for 40 min at 25 Hz, a 1 ms rise and fall (simulated recording, seed 111): the
    edges stay 30-32 ms before the next sample, so no sample ever reads an intermediate level,
    and the falls sit half a sample off the rises. The estimate is the centre of the 20 ms the
    brackets leave, with an honest sigma. Before, a MAP with an edge exactly on a sample took
    that kink for a sharp peak: 10 ms off with a 20 us sigma and no note."""
    from fusion.simulate.params import SimParams
    from fusion.simulate.run import simulate_run

    res = simulate_run(tmp_path, SimParams(seed=111, clock_ppm=-1.0, duration_s=2400.0,
                                           timeref_tau_s=0.001, sample_rate_hz=25.0))
    v = np.loadtxt(res.files["daq"], usecols=7)
    marker = json.loads(res.run_json.read_text())["marker_utc"]
    cs = synchronise(v, 25.0, marker)
    assert cs.n_edges_on_rise == 0 and cs.n_phase_wraps == 0
    err = abs(cs.t0_gps_s - res.t0_gps_s)
    assert cs.t0_sigma_s > 2e-3  # a flat 20 ms window: 5.8 ms
    assert err < 2.0 * cs.t0_sigma_s
    assert cs.timing_note is not None and "interval" in cs.timing_note


def test_levels_ignore_the_samples_on_edges() -> None:
    """40 % of the high samples on a rise (as at 25 Hz with every edge on it), 2 % of the low
    ones on a fall tail: the levels are those of the plateaus, within a fraction of a mV (a
    plain median was 3 mV low, which the rise-time fit took for a shorter rise)."""
    from fusion.timing.timesync import _levels

    rng = np.random.default_rng(4)
    hi = rng.normal(5.0, 0.01, 600)
    on_rise = rng.uniform(4.6, 4.95, 400)
    lo = rng.normal(0.0, 0.01, 20000)
    tails = rng.uniform(0.05, 0.4, 400)
    low, high, noise = _levels(np.concatenate([hi, on_rise, lo, tails]), None)  # type: ignore[misc]
    assert abs(high - 5.0) < 1.5e-3 and abs(low) < 0.5e-3
    assert abs(noise - 0.01) < 1e-3


def test_detect_pulses_no_pulses() -> None:
    rng = np.random.default_rng(13)
    p = detect_pulses(_quantise(rng.normal(0.0, 0.01, 5000)))
    assert len(p) == 0


def test_error_no_pps() -> None:
    rng = np.random.default_rng(14)
    with pytest.raises(ProcessingError, match="no PPS"):
        synchronise(_quantise(rng.normal(0.0, 0.01, 5000)), NOMINAL_HZ, D1998, file="daq.txt")


def test_error_only_marker() -> None:
    rng = np.random.default_rng(15)
    v = rng.normal(0.0, 0.01, 5000)
    v[1000:1013] += 5.0
    with pytest.raises(ProcessingError, match="PPS pulse"):
        synchronise(_quantise(v), NOMINAL_HZ, D1998)


def test_error_no_marker() -> None:
    ch = make_channel(seed=16, ppm=10.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.3,
                      t0_before_marker_s=-5.0)  # the marker is 5 s before the recording
    with pytest.raises(ProcessingError, match="no marker") as info:
        synchronise(ch.v, NOMINAL_HZ, D1998, file="daq.txt")
    assert info.value.file == "daq.txt" and "daq.txt" in str(info.value)


def test_error_marker_truncated_at_start() -> None:
    # the recording starts 0.2 s after the marker did
    ch = make_channel(seed=17, ppm=10.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.3,
                      t0_before_marker_s=-0.2)
    with pytest.raises(ProcessingError, match="begins before the first sample"):
        synchronise(ch.v, NOMINAL_HZ, D1998)


def test_error_markers_disagree() -> None:
    marker_gps = (D1998 - GPS_EPOCH).total_seconds() + 12
    ch = make_channel(seed=18, ppm=10.0, marker_utc=D1998, leap_s=12, marker_offset_s=0.3,
                      extra_markers_gps_s=(marker_gps + 120.3,))
    with pytest.raises(ProcessingError, match="disagree"):
        synchronise(ch.v, NOMINAL_HZ, D1998)


# --- the shared sample ----------------------------------------------------------------------


def test_sample_run(sample_dir: Path) -> None:
    daq = np.loadtxt(sample_dir / "daq.txt", comments="#")
    run = json.loads((sample_dir / "run.json").read_text())
    extra = json.loads((sample_dir / "truth_extra.json").read_text())
    channel = run["daq_channels"].index("time_reference")
    cs = synchronise(daq[:, channel], run["sample_rate_hz"], run["marker_utc"], file="daq.txt")
    d = cs.to_dict()
    assert d["daq_first_sample_gps_week"] == extra["daq_first_sample_gps_week"]
    assert abs(d["daq_first_sample_gps_sow"] - extra["daq_first_sample_gps_sow"]) < 1e-3
    assert abs(d["daq_clock_ppm"] - extra["daq_clock_ppm"]) < 5.0
    assert d["gps_minus_utc_s"] == extra["gps_minus_utc_s"] == 12
    _, msow = t_gps_s_to_week_sow(cs.marker_t_gps_s)
    assert abs(float(msow) - extra["marker_start_gps_sow"]) < 0.01
    assert cs.n_pps_missing == 0
    # the PPS rises land on integer GPS seconds
    t_pps = cs.index_to_t_gps_s(cs.pps_rise_idx)
    assert np.max(np.abs(t_pps - cs.pps_t_gps_s)) < 0.021  # saturated edges: interval midpoint
    assert cs.residual_rms_s < 2e-4


# --- recordings of the project's simulator (analog rise AND tail, pulses 0.1 s) ---------------


def _sim_sync(tmp_path: Path, seed: int, ppm: float, duration_s: float) -> tuple[float, object]:
    import dataclasses

    from fusion.io import read_daq
    from fusion.io.run import read_run
    from fusion.simulate import SimParams, simulate_run

    p = dataclasses.replace(SimParams(), seed=seed, clock_ppm=ppm, duration_s=duration_s,
                            encoding="float32", rest0_s=120.0, rest1_s=20.0)
    d = tmp_path / f"run{seed}"
    res = simulate_run(d, p)
    run = read_run(d / "run.json")
    daq = read_daq(d / run.daq_file, encoding=run.daq_encoding, channels=run.daq_channels)
    return res.t0_gps_s, synchronise(daq.channel("time_reference"), run.sample_rate_hz,
                                     run.marker_utc)


@pytest.mark.parametrize(("seed", "ppm"), [(31, 100.0), (32, -95.0), (33, 70.0)])
def test_simulated_runs_with_wraps(tmp_path: Path, seed: int, ppm: float) -> None:
    # 300 s at 70-100 ppm: the rise and fall phases sweep 0.5-0.75 samples (at least one
    # sharp wrap of the rise or the fall): 1 ms / 5 ppm, and the stated sigma is honest
    t0, cs = _sim_sync(tmp_path, seed, ppm, 300.0)
    err_t = cs.t0_gps_s - t0
    err_ppm = cs.clock_ppm - ppm
    assert abs(err_t) < 1e-3 and abs(err_ppm) < 5.0, cs.to_dict()
    assert abs(err_t) < 3.0 * cs.t0_sigma_s + 1e-4
    assert cs.fall_model == "first-order"  # the simulator's falls have an analog tail
    assert abs(cs.pps_width_s - 0.1) < 1e-3
    d = cs.to_dict()
    assert d["t0_sigma_s"] == cs.t0_sigma_s and d["clock_ppm_sigma"] == cs.clock_ppm_sigma


def test_simulated_run_without_wrap_states_its_sigma(tmp_path: Path) -> None:
    # 15 ppm over 300 s sweeps 4.5 ms: no wrap, only the fall's tail is ever on the analog part,
    # so the rise-time prior leaves a tau-vs-rate scale free; the answer must say so
    t0, cs = _sim_sync(tmp_path, 34, 15.0, 300.0)
    err_t = cs.t0_gps_s - t0
    assert abs(err_t) < 3.0 * cs.t0_sigma_s
    assert abs(cs.clock_ppm - 15.0) < 3.0 * cs.clock_ppm_sigma
    if cs.t0_sigma_s > 5e-4:
        assert cs.timing_note is not None and "ms" in cs.timing_note


# --- the sync sweep, a fast subset (scripts/sync_sweep.py, `make sync-sweep`, runs all) -------
#
# Channels of the project's simulator (fusion.simulate.run.simulate_time_reference: the
# time_reference column simulate_run writes); the first sample at a sub-sample phase after an
# integer UTC second. Every point: the error within 2 reported sigma; where the reported 2 sigma
# is within 1 ms / 5 ppm, the error within 1 ms / 5 ppm and no timing note; elsewhere the note
# says so with the number.

SWEEP_START = datetime(1998, 5, 14, 10, 31, 7, tzinfo=UTC)


def _sweep_point(phase: float, seed: int, **case: object) -> tuple[object, object]:
    import dataclasses
    from datetime import timedelta

    from fusion.simulate import SimParams
    from fusion.simulate.run import simulate_time_reference

    rate = float(case["sample_rate_hz"])  # type: ignore[arg-type]
    p = dataclasses.replace(SimParams(), seed=seed, rest0_s=120.0, rest1_s=20.0,
                            start_utc=SWEEP_START + timedelta(seconds=phase / rate), **case)
    tr = simulate_time_reference(p)
    return tr, synchronise(tr.volts, tr.sample_rate_hz, tr.marker_utc)


def _assert_sweep_point(tr: object, cs: object, *, determined: bool | None) -> None:
    err_t = cs.t0_gps_s - tr.t0_gps_s  # type: ignore[attr-defined]
    err_p = cs.clock_ppm - tr.clock_ppm  # type: ignore[attr-defined]
    d = cs.to_dict()  # type: ignore[attr-defined]
    assert abs(err_t) <= 2.0 * cs.t0_sigma_s, (err_t, d)  # type: ignore[attr-defined]
    assert abs(err_p) <= 2.0 * cs.clock_ppm_sigma, (err_p, d)  # type: ignore[attr-defined]
    if determined is not None:
        assert cs.sync_within_1ms == determined, d  # type: ignore[attr-defined]
    if cs.sync_within_1ms:  # type: ignore[attr-defined]
        assert abs(err_t) < 1e-3 and abs(err_p) < 5.0, d
        assert cs.timing_note is None  # type: ignore[attr-defined]
    else:
        note = cs.timing_note  # type: ignore[attr-defined]
        assert note is not None and f"+- {2e3 * cs.t0_sigma_s:.2f} ms" in note, note  # type: ignore[attr-defined]
    assert d["sync_within_1ms"] == cs.sync_within_1ms  # type: ignore[attr-defined]
    assert abs(cs.marker_t_gps_s - tr.marker_start_t_gps_s) < 0.11  # type: ignore[attr-defined]
    json.dumps(d)


@pytest.mark.parametrize(
    ("phase", "seed", "case"),
    [
        # two wraps in 8 min: the data fix the rise time
        (0.375, 41, dict(sample_rate_hz=25.0, clock_ppm=100.0, timeref_tau_s=0.003,
                         duration_s=480.0)),
        # 50 Hz, the marker ends inside the next PPS (a merged 0.55 s pulse)
        (0.125, 42, dict(sample_rate_hz=50.0, clock_ppm=-45.0, timeref_tau_s=0.002,
                         duration_s=480.0, marker_delay_s=0.55)),
        # 100 Hz, a slow rise seen by several samples, 10 missing PPS, marker swallows the next
        (0.375, 43, dict(sample_rate_hz=100.0, clock_ppm=-25.0, timeref_tau_s=0.002,
                         duration_s=480.0, missing_pps=10, marker_delay_s=0.93)),
        # |ppm| < 5 at 100 Hz with a sharp fall: the rise is seen on two samples per edge
        (0.625, 44, dict(sample_rate_hz=100.0, clock_ppm=-4.0, timeref_tau_s=0.003,
                         timeref_fall_tau_s=0.0, duration_s=480.0)),
        # the shared sample's hardware (analog rise, sharp fall), 38 ppm, a sharp fall's wrap
        (0.125, 45, dict(sample_rate_hz=25.0, clock_ppm=38.0, timeref_tau_s=0.003,
                         timeref_fall_tau_s=0.0, duration_s=720.0)),
        # the marker swallows the PPS it overlaps; a 1 ms rise, -60 ppm, a gap of 40 s
        (0.875, 46, dict(sample_rate_hz=25.0, clock_ppm=-60.0, timeref_tau_s=0.001,
                         duration_s=600.0, marker_delay_s=0.05, pps_gaps=((300.0, 340.0),))),
    ],
)
def test_sync_sweep_determined_points(phase: float, seed: int, case: dict[str, object]) -> None:
    tr, cs = _sweep_point(phase, seed, **case)
    _assert_sweep_point(tr, cs, determined=True)


@pytest.mark.parametrize(
    ("phase", "seed", "case"),
    [
        # issue 14: 15 ppm over 24 min sweeps the edge phase by half a sample; the marker
        # begins 0.93 s after a PPS and swallows the next one. The edges pass the 3 ms rise's
        # window once: any rise time of about 0.7-3.1 ms fits (the old fit took 3 ms +- 30 %
        # for given and was 3.4 ms off at -1.4 sigma on every seed)
        (0.375, 51, dict(sample_rate_hz=25.0, clock_ppm=15.0, timeref_tau_s=0.003,
                         duration_s=1440.0, marker_delay_s=0.93)),
        # 25 Hz, a 1 ms rise, -2 ppm over 8 min: no sample on any edge, only the brackets
        (0.125, 52, dict(sample_rate_hz=25.0, clock_ppm=-2.0, timeref_tau_s=0.001,
                         duration_s=480.0)),
        # 50 Hz, a 1 ms rise, +4 ppm (issue 14: 5.7-6.8 ms off before, with no word)
        (0.875, 53, dict(sample_rate_hz=50.0, clock_ppm=4.0, timeref_tau_s=0.001,
                         duration_s=480.0)),
    ],
)
def test_sync_sweep_points_the_data_cannot_fix(phase: float, seed: int,
                                               case: dict[str, object]) -> None:
    tr, cs = _sweep_point(phase, seed, **case)
    _assert_sweep_point(tr, cs, determined=False)


def test_sync_sweep_slow_rise_at_25hz() -> None:
    """Issue 14: a 6 ms rise at 25 Hz, 7 ppm: 1.3 ms off at 2.9 sigma before. The second
    sample after each edge, a fraction of a noise sigma below the high level, holds the rise
    time; the levels are fitted with the model (a plateau median taken in those samples and
    put the rise time 8 % short)."""
    tr, cs = _sweep_point(0.125, 54, sample_rate_hz=25.0, clock_ppm=7.0, timeref_tau_s=0.006,
                          duration_s=720.0)
    _assert_sweep_point(tr, cs, determined=None)
    assert abs(cs.rise_tau_s - 0.006) < 3.0 * cs.rise_tau_sigma_s + 1e-4  # type: ignore[attr-defined]
