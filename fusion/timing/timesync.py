"""DAQ clock -> GPS time from the time-reference channel (paper section II, Fig. 3).

The 8th DAQ channel carries the receiver's PPS (high for 0.1 s from every integer GPS second)
OR-ed with one hand-triggered marker (high for 0.5 s, started inside the UTC second the operator
read off the receiver, ``marker_utc``). This module

1. finds the pulses with sub-sample edge times (``detect_pulses``);
2. classifies them by duration, numbers the PPS edges by their spacing (gaps allowed) and
   estimates the DAQ sample index -> GPS time line (offset and true rate) from every sample
   near every PPS rise and fall, modelling the analog first-order edges (``synchronise``);
3. labels the absolute seconds with the marker: its start lies in
   [marker_utc + leap, marker_utc + leap + 1) on the GPS time scale.

Why the edge model: the DAQ clock is off nominal by tens of ppm, so the phase of the PPS edge
against the sample grid sweeps less than one sample over a run; edges rounded to whole samples
(or a line through mid-level crossings) are biased by up to half a sample (20 ms at 25 Hz)
somewhere in the run. The first sample after an edge reads an intermediate voltage
v = low + (high - low) (1 - exp(-dt / tau)) when dt is a few tau; that value gives dt / tau.
Samples already at a level bound the edge to an interval. The falls are used too: the fall is at
edge + pulse width (0.1 s +- ``pps_width_sigma_s``), sharp or with its own analog tail.

The line, the width and the time constants are estimated as a posterior (``_edge_posterior``,
see its section comment): the rise time is not assumed but estimated with a broad prior, and
where the data leave the time free (one pass of the edge phase through the analog window,
no sample on an edge, ...) the posterior's spread says by how much. ClockSync carries the
1-sigma spreads ``t0_sigma_s`` / ``clock_ppm_sigma`` (with a floor of ``SYNC_FLOOR_S``);
``sync_within_1ms`` is whether 2 sigma is within 1 ms / 5 ppm, and ``timing_note`` says why not
when it is not, with the numbers. docs/sync.md has the sweep over rates, clocks, rise times,
run lengths, markers and missing pulses (``scripts/sync_sweep.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from fusion.errors import ProcessingError
from fusion.timing.timebase import gps_minus_utc_s, t_gps_s_to_week_sow, utc_to_t_gps_s

PPS_DURATION_S = 0.1
MARKER_DURATION_S = 0.5
# Prior range of the time constant of the analog rise (and fall tail) of the time-reference
# edges ("a short analog rise", a few ms), log-uniform: the data decide inside it.
RISE_TAU_RANGE_S = (0.5e-3, 10e-3)

# Timing error per edge below what the pulse model resolves (PPS jitter, DAQ aperture, the
# level estimates): a floor under the reported sigmas (5 us, 1/200 of the 1 ms target)
SYNC_FLOOR_S = 5e-6

# Fraction of (high - low) that separates "still at the level" from "on the edge"; raised to
# 6 noise sigmas when the channel is noisier.
_EDGE_FLOOR_MIN = 0.01
# Largest number of samples an edge may take to get from the floor to mid-level.
_MAX_EDGE_SAMPLES = 4


@dataclass(frozen=True)
class Pulses:
    """High pulses of the time-reference channel, in sample-index units (sample n at n).

    ``rise_idx`` / ``fall_idx`` are sub-sample edge positions (NaN where the pulse was already
    high at the first sample / still high at the last one, see ``rise_seen`` / ``fall_seen``).
    ``duration_samples`` is fall - rise (the visible part for truncated pulses).
    ``rise_sample`` is the first sample of the rise above the low level's noise (the "edge
    sample"), ``rise_fraction`` its (v - low) / (high - low); likewise for the fall
    (``fall_fraction`` = (v - low) / (high - low) of the first sample below the high level).
    """

    rise_idx: NDArray[np.float64]
    fall_idx: NDArray[np.float64]
    duration_samples: NDArray[np.float64]
    rise_sample: NDArray[np.int64]
    rise_fraction: NDArray[np.float64]
    fall_sample: NDArray[np.int64]
    fall_fraction: NDArray[np.float64]
    rise_seen: NDArray[np.bool_]
    fall_seen: NDArray[np.bool_]
    low_V: float  # noqa: N815
    high_V: float  # noqa: N815
    noise_V: float  # noqa: N815
    edge_floor: float
    n_samples: int

    def __len__(self) -> int:
        return int(self.rise_idx.size)


def _levels(v: NDArray[np.float64], high_V: float | None) -> tuple[float, float, float] | None:
    """(low, high, noise sigma) of a two-level signal, or None when there is no second level."""
    if high_V is None:
        lo_p, hi_p = np.percentile(v, [0.5, 99.5])
        mid = 0.5 * (lo_p + hi_p)
    else:
        mid = 0.5 * (float(np.median(v[v < 0.5 * high_V])) if np.any(v < 0.5 * high_V) else 0.0)
        mid += 0.5 * high_V
    below = v[v < mid]
    above = v[v >= mid]
    if below.size == 0 or above.size == 0:
        return None
    low = float(np.median(below))
    high = float(np.median(above)) if high_V is None else float(high_V)
    noise = 1.4826 * float(np.median(np.abs(below - low)))
    if high - low < max(20.0 * noise, 0.5):  # no pulses: only noise around one level
        return None
    # re-estimate the levels on their plateaus only: the samples on a rise or a fall tail are
    # up to 40 % of the high samples at 25 Hz (one of 2-3 per 0.1 s pulse) and pull a plain
    # median off the plateau by a few mV, which the rise-time fit then reads as a shorter rise
    # (2.8 ms of t0 at 50 Hz, -1 ppm, 3 ms rise). Windows: 10 % of the step, then 5 noise sigma
    sd = max(noise, 1e-6)
    for win in (0.1 * (high - low), 5.0 * sd, 5.0 * sd):
        lo_pl = below[np.abs(below - low) < win]
        if lo_pl.size:
            low = float(np.median(lo_pl))
        if high_V is None:
            hi_pl = above[np.abs(above - high) < win]
            if hi_pl.size:
                high = float(np.median(hi_pl))
    return low, high, sd


def detect_pulses(
    time_ref_V: NDArray[np.floating] | list[float],
    *,
    high_V: float | None = None,
    rise_tau_samples: float | None = None,
) -> Pulses:
    """Find the high pulses of the time-reference channel with sub-sample edge times.

    Levels are estimated robustly (medians of the two clusters split at mid-level; ``high_V``
    forces the high level). Without ``rise_tau_samples`` the edge time is the mid-level crossing
    interpolated linearly between the two samples around it (right for sharp edges). With the
    time constant of a first-order analog rise (in samples) the edge start is computed from the
    edge sample's fraction f: dt = -tau ln(1 - f); an edge sample already at the high level only
    bounds the edge to [n - 1, n - tau ln(1/floor)] and the midpoint of that interval is given.
    """
    v = np.asarray(time_ref_V, dtype=np.float64).ravel()
    n = v.size
    empty_f = np.zeros(0, dtype=np.float64)
    empty_i = np.zeros(0, dtype=np.int64)
    empty_b = np.zeros(0, dtype=np.bool_)
    lv = _levels(v, high_V) if n >= 2 and np.all(np.isfinite(v)) else None
    if lv is None:
        return Pulses(empty_f, empty_f, empty_f, empty_i, empty_f, empty_i, empty_f, empty_b,
                      empty_b, float(np.median(v)) if n else 0.0, float("nan"), 0.0, 0.0, n)
    low, high, noise = lv
    span = high - low
    frac = (v - low) / span
    floor = max(_EDGE_FLOOR_MIN, 6.0 * noise / span)
    hi = frac > 0.5
    d = np.diff(hi.astype(np.int8))
    rises = np.flatnonzero(d == 1) + 1  # first sample above mid-level
    falls = np.flatnonzero(d == -1) + 1  # first sample below mid-level
    rise_seen_first = not hi[0]
    if hi[0]:
        rises = np.concatenate([[0], rises])
    if hi[-1]:
        falls = np.concatenate([falls, [n]])
    m = rises.size
    rise_idx = np.full(m, np.nan)
    fall_idx = np.full(m, np.nan)
    rise_sample = np.zeros(m, dtype=np.int64)
    fall_sample = np.zeros(m, dtype=np.int64)
    rise_fraction = np.full(m, np.nan)
    fall_fraction = np.full(m, np.nan)
    rise_seen = np.ones(m, dtype=np.bool_)
    fall_seen = np.ones(m, dtype=np.bool_)
    if not rise_seen_first:
        rise_seen[0] = False
    if hi[-1]:
        fall_seen[-1] = False
    for j in range(m):
        r, f = int(rises[j]), int(falls[j])
        if rise_seen[j]:
            e = r
            while e - 1 >= 0 and r - (e - 1) <= _MAX_EDGE_SAMPLES and frac[e - 1] > floor:
                e -= 1
            rise_sample[j] = e
            rise_fraction[j] = frac[e]
            if rise_tau_samples is None:
                f0, f1 = frac[r - 1], frac[r]
                rise_idx[j] = (r - 1) + (0.5 - f0) / (f1 - f0) if r >= 1 else float(r)
            else:
                fe = float(frac[e])
                if fe < 1.0 - floor:
                    rise_idx[j] = e + rise_tau_samples * math.log1p(-max(fe, 0.0))
                else:
                    hi_b = e - rise_tau_samples * math.log(1.0 / floor)
                    rise_idx[j] = 0.5 * ((e - 1) + max(hi_b, e - 1))
        if fall_seen[j]:
            e = f
            while e - 1 > r and f - (e - 1) <= _MAX_EDGE_SAMPLES and frac[e - 1] < 1.0 - floor:
                e -= 1
            fall_sample[j] = e
            fall_fraction[j] = frac[e]
            if rise_tau_samples is None:
                f0, f1 = frac[f - 1], frac[f]
                fall_idx[j] = (f - 1) + (f0 - 0.5) / (f0 - f1)
            else:
                fe = float(frac[e])
                if fe > floor:
                    fall_idx[j] = e + rise_tau_samples * math.log(min(fe, 1.0))
                else:
                    hi_b = e - rise_tau_samples * math.log(1.0 / floor)
                    fall_idx[j] = 0.5 * ((e - 1) + max(hi_b, e - 1))
    start = np.where(rise_seen, rise_idx, 0.0)
    end = np.where(fall_seen, fall_idx, float(n - 1))
    return Pulses(
        rise_idx=rise_idx,
        fall_idx=fall_idx,
        duration_samples=end - start,
        rise_sample=rise_sample,
        rise_fraction=rise_fraction,
        fall_sample=fall_sample,
        fall_fraction=fall_fraction,
        rise_seen=rise_seen,
        fall_seen=fall_seen,
        low_V=low,
        high_V=high,
        noise_V=noise,
        edge_floor=floor,
        n_samples=n,
    )


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass(frozen=True)
class ClockSync:
    """DAQ sample index -> GPS time: t_gps_s(n) = t0_gps_s + n / rate_hz."""

    t0_gps_s: float
    rate_hz: float
    nominal_rate_hz: float
    clock_ppm: float
    gps_minus_utc_s: int
    pps_rise_idx: NDArray[np.float64]
    pps_t_gps_s: NDArray[np.float64]
    residuals_s: NDArray[np.float64]
    residual_rms_s: float
    marker_rise_idx: float
    marker_t_gps_s: float
    n_pps: int
    n_pps_missing: int
    n_pps_swallowed: int
    n_samples: int = 0
    rise_tau_s: float = float("nan")
    edge_model: str = "first-order"
    n_pulses_ignored: int = 0
    n_edges_on_rise: int = 0
    n_phase_wraps: int = 0
    # 1-sigma uncertainties of t0_gps_s and clock_ppm (posterior spread, see _pulse_fit)
    t0_sigma_s: float = float("nan")
    clock_ppm_sigma: float = float("nan")
    pps_width_s: float = float("nan")  # fitted PPS pulse width (prior: 0.1 s +- tolerance)
    fall_model: str = "sharp"  # "sharp" or "first-order" (analog tail after the fall)
    fall_tau_s: float = float("nan")
    n_edges_on_fall: int = 0  # PPS falls whose first low sample reads an intermediate level
    n_fall_wraps: int = 0  # how often the fall phase crossed a sample over the run

    rise_tau_sigma_s: float = float("nan")
    rise_tau_interval_s: tuple[float, float] = (float("nan"), float("nan"))  # 95 % posterior
    # the data leave the rise (fall) time constant free within its prior range: the time and
    # the rate then rest on that range, and the sigmas say how far
    rise_tau_free: bool = False
    fall_tau_free: bool = False
    phase_sweep_samples: float = float("nan")  # how far the edge phase moves over the run
    n_effective_draws: float = float("nan")
    # squared residuals of the pulse model per sample near an edge, in noise variances: about
    # 1 when the first-order edge model describes the channel
    edge_fit_chi2_per_sample: float = float("nan")

    @property
    def sync_within_1ms(self) -> bool:
        """The channel fixes the first-sample time to 1 ms and the clock to 5 ppm (2 sigma)."""
        if self.edge_model == "mid-level":
            return True
        return bool(2.0 * self.t0_sigma_s <= 1e-3 and 2.0 * self.clock_ppm_sigma <= 5.0)

    @property
    def timing_note(self) -> str | None:
        """A warning when the channel fixes the DAQ time to worse than 1 ms (2 sigma) or the
        clock rate to worse than 5 ppm (2 sigma), with the numbers and the reason."""
        if self.sync_within_1ms:
            return None
        spread = (f"first sample +- {2e3 * self.t0_sigma_s:.2f} ms, clock +- "
                  f"{2.0 * self.clock_ppm_sigma:.1f} ppm (2 sigma)")
        head = (f"the time-reference channel fixes the DAQ time only to {spread}, not to "
                "1 ms / 5 ppm")
        sweep = f"the edge phase moves {self.phase_sweep_samples:.2f} samples over the run"
        if self.n_edges_on_rise == 0 and self.n_edges_on_fall == 0:
            why = ("no PPS edge sample fell on the analog rise (or fall): each edge is known "
                   f"only to the interval cut out by the samples around it ({sweep})")
        elif self.rise_tau_free or self.fall_tau_free:
            lo, hi = self.rise_tau_interval_s
            what = (f"the analog rise time (95 %: {1e3 * lo:.1f}-{1e3 * hi:.1f} ms)"
                    if self.rise_tau_free else "the time constant of the fall's tail")
            why = (f"the data do not fix {what}: the samples fit any value in that range "
                   "about equally well, with the first-sample time and the rate scaled along; "
                   f"{sweep}, so the edges pass the analog window only once")
        else:
            why = sweep
        return f"{head}: {why}"

    def t_gps_s(self, n_samples: int) -> NDArray[np.float64]:
        """GPS time of samples 0 .. n_samples - 1."""
        return self.index_to_t_gps_s(np.arange(int(n_samples), dtype=np.float64))

    def index_to_t_gps_s(self, idx: NDArray[np.floating] | float) -> NDArray[np.float64]:
        """GPS time of (fractional) sample indices."""
        return self.t0_gps_s + np.asarray(idx, dtype=np.float64) / self.rate_hz

    def t_gps_s_to_index(self, t_gps_s: NDArray[np.floating] | float) -> NDArray[np.float64]:
        """Fractional sample index of GPS times (inverse of ``index_to_t_gps_s``)."""
        return (np.asarray(t_gps_s, dtype=np.float64) - self.t0_gps_s) * self.rate_hz

    def to_dict(self) -> dict[str, object]:
        week, sow = t_gps_s_to_week_sow(self.t0_gps_s)
        mweek, msow = t_gps_s_to_week_sow(self.marker_t_gps_s)
        res = self.residuals_s
        return {
            "daq_first_sample_gps_week": int(week),
            "daq_first_sample_gps_sow": float(sow),
            "daq_first_sample_t_gps_s": float(self.t0_gps_s),
            "daq_clock_ppm": float(self.clock_ppm),
            "gps_minus_utc_s": int(self.gps_minus_utc_s),
            "rate_hz": float(self.rate_hz),
            "nominal_rate_hz": float(self.nominal_rate_hz),
            "n_samples": int(self.n_samples),
            "duration_s": float(self.n_samples / self.rate_hz),
            "marker_rise_idx": float(self.marker_rise_idx),
            "marker_t_gps_s": float(self.marker_t_gps_s),
            "marker_gps_week": int(mweek),
            "marker_gps_sow": float(msow),
            "n_pps": int(self.n_pps),
            "n_pps_missing": int(self.n_pps_missing),
            "n_pps_swallowed": int(self.n_pps_swallowed),
            "n_pulses_ignored": int(self.n_pulses_ignored),
            "first_pps_t_gps_s": float(self.pps_t_gps_s[0]),
            "last_pps_t_gps_s": float(self.pps_t_gps_s[-1]),
            "residual_rms_s": float(self.residual_rms_s),
            "residual_max_abs_s": float(np.max(np.abs(res))) if res.size else 0.0,
            "rise_tau_s": None if not math.isfinite(self.rise_tau_s) else float(self.rise_tau_s),
            "edge_model": self.edge_model,
            "n_edges_on_rise": int(self.n_edges_on_rise),
            "n_phase_wraps": int(self.n_phase_wraps),
            "t0_sigma_s": _finite_or_none(self.t0_sigma_s),
            "clock_ppm_sigma": _finite_or_none(self.clock_ppm_sigma),
            "pps_width_s": _finite_or_none(self.pps_width_s),
            "fall_model": self.fall_model,
            "fall_tau_s": _finite_or_none(self.fall_tau_s),
            "n_edges_on_fall": int(self.n_edges_on_fall),
            "n_fall_wraps": int(self.n_fall_wraps),
            "rise_tau_sigma_s": _finite_or_none(self.rise_tau_sigma_s),
            "rise_tau_interval_s": [_finite_or_none(x) for x in self.rise_tau_interval_s],
            "rise_tau_free": bool(self.rise_tau_free),
            "fall_tau_free": bool(self.fall_tau_free),
            "phase_sweep_samples": _finite_or_none(self.phase_sweep_samples),
            "edge_fit_chi2_per_sample": _finite_or_none(self.edge_fit_chi2_per_sample),
            "sync_within_1ms": self.sync_within_1ms,
            "timing_note": self.timing_note,
        }


def _number_pps(rise_idx: NDArray[np.float64], nominal_rate_hz: float) -> NDArray[np.int64]:
    """Consecutive integer seconds of PPS edges from their spacing, gaps allowed."""
    d = np.diff(rise_idx)
    m = np.rint(d / nominal_rate_hz)
    one = m == 1
    rate = float(np.median(d[one])) if np.any(one) else float(np.median(d / np.maximum(m, 1)))
    k = np.concatenate([[0], np.cumsum(np.rint(d / rate))]).astype(np.int64)
    # renumber against a fitted line so that long gaps use the fitted rate
    for _ in range(2):
        b, a = np.polyfit(k.astype(np.float64), rise_idx, 1) if k[-1] > 0 else (rate, rise_idx[0])
        k = np.rint((rise_idx - a) / b).astype(np.int64)
        k -= k[0]
    return k


# --- the edge posterior ----------------------------------------------------------------------
#
# Every PPS pulse k rises at sample position x_k = a + b k (k centred) and falls at
# y_k = x_k + c, c = pulse width in samples (0.1 s * rate). Sample n of the pulse reads the
# fraction (of high - low)
#   0                                              n < x_k
#   1 - exp(-(n - x_k) / tau_r)                    x_k <= n < y_k   (first-order rise; 1 if sharp)
#   (1 - exp(-c / tau_r)) exp(-(n - y_k) / tau_f)  n >= y_k         (analog tail; 0 if sharp)
# with white Gaussian noise of the level's sigma. The posterior of (a, b, c, tau_r, tau_f) is
# computed from this exact likelihood over every sample near every PPS edge (fully low or high
# samples bracket the edges, samples on the rise or tail locate them, and samples a fraction of
# a noise sigma off a level still weigh in), with the low and high levels fitted per draw
# (marginalised: a plateau median taken in samples still settling after a slow edge was a
# tenth of a sigma off and put the rise time 1-8 % short). Priors: flat in (a, b) (the start
# phase and the rate); the pulse width c ~ N(0.1 s, ``pps_width_sigma_s``) (the documented
# PPS); the time constants log-uniform over a broad range (``rise_tau_range_s``, 0.5-10 ms:
# "a short analog rise"), so that the data, not an assumed rise time, decide wherever they can.
# A side (rise or fall) with fewer than _MIN_ANALOG samples on its analog part is modelled as
# sharp: its samples then only bracket the edges.
#
# Why a posterior and not a least-squares fit: at 25 Hz only the first sample after an edge
# reads an intermediate level, and it gives (n - x_k) / tau, a ratio. Scaling tau and every
# edge's distance to its sample together (tau -> l tau, and with them the clock rate and t0)
# leaves those samples unchanged; only a second pass of the edge phase through the analog
# window (two visible runs of edges on either side of a wrap), several samples on one edge
# (high rates, slow edges), or a bracket that binds (a wrap of the sharp rise or fall, with
# the width prior) break that scaling. Where nothing does, the data fix only a range of (tau,
# t0, rate) - on the shared sample rise times of 1.4-3.3 ms (95 %) fit about equally well -
# and the posterior's spread says how wide it is: that spread is ``t0_sigma_s`` /
# ``clock_ppm_sigma``. Within such a range the flat prior on the line leans the estimate
# towards the longest rise time the brackets allow (a longer rise admits more lines for the
# same samples); the spread covers the rest.
#
# Computation: conditional on (tau_r, tau_f), the samples on the analog parts are linear in
# (a, b, c) after the transform L = -ln(1 - f) (rise) or -ln f (tail): L = (n - x_k) / tau. Their
# moments give a Gaussian in (a, b, c) for every (tau_r, tau_f) in O(1) (first from the samples
# clear of the levels, then linearised at the model of a first draw). That Gaussian, the same
# times a Gaussian of the bracket polytope, and a uniform box around the polytope are the
# proposal of an importance sampler stratified over ln tau (64 cells, allotted by the mass
# found; with both sides analog, the second coordinate ln tau_f - ln tau_r follows the ridge);
# the weights are the exact posterior (numba). Where those draws are weak, adaptive rounds of a
# Student-t proposal from the posterior's mode (population Monte Carlo) replace them if they
# find no less of the posterior. Posterior means are the estimates, standard deviations the
# sigmas; draws are seeded, so a recording always gives the same answer.

# samples closer than this many noise sigmas to a level are not used in the L-space moments
# (the exact likelihood still uses them)
_Q_SIGMAS = 8.0
# samples after the rise / fall sample in every pulse's window
_WIN_AFTER = 4
# analog samples a side (rise or fall) needs to be modelled with a time constant
_MIN_ANALOG = 3
# importance draws: no free time constant / one / two
_N_DRAWS = (6000, 8000, 10000)


@dataclass(frozen=True)
class _Edges:
    kf: NDArray[np.float64]  # (K,) centred PPS numbers
    n: NDArray[np.float64]  # (K, M) sample indices from the sample before the rise sample
    f: NDArray[np.float64]  # (K, M) measured fractions
    w: NDArray[np.float64]  # (K, M) 1 for a used sample, 0 for padding
    e: NDArray[np.float64]  # (K,) rise sample (first above the low level's noise)
    fs: NDArray[np.float64]  # (K,) fall sample (first below the high level's noise)
    sig_f: float
    floor: float


def _edge_windows(frac: NDArray[np.float64], kf: NDArray[np.float64], e: NDArray[np.int64],
                  fs: NDArray[np.int64], lo_lim: NDArray[np.int64], hi_lim: NDArray[np.int64],
                  sig_f: float, floor: float) -> _Edges:
    """The samples of every pulse that can carry edge information: from the last low sample
    before the rise to one past the first sample at the high level (within 2 noise sigmas),
    and from the last high sample before the fall to one past the first low one, at most
    _WIN_AFTER past the rise / fall sample, within [lo_lim, hi_lim] (the neighbouring pulses)."""
    m = int(np.max(fs - e)) + _WIN_AFTER + 2
    n = (e - 1)[:, None] + np.arange(m)[None, :]
    nc = np.clip(n, 0, frac.size - 1)
    fv = frac[nc]
    col = np.arange(m)[None, :]
    rel_e = n - e[:, None]
    rel_f = n - fs[:, None]
    at_high = (fv > 1.0 - 2.0 * sig_f) & (rel_e >= 0)
    r_end = np.where(at_high.any(axis=1), np.argmax(at_high, axis=1), m - 1) + 1
    at_low = (fv < 2.0 * sig_f) & (rel_f >= 0)
    f_end = np.where(at_low.any(axis=1), np.argmax(at_low, axis=1), m - 1) + 1
    in_rise = (rel_e >= -1) & (rel_e <= _WIN_AFTER) & (col <= r_end[:, None])
    in_fall = (rel_f >= -1) & (rel_f <= _WIN_AFTER) & (col <= f_end[:, None])
    w = ((in_rise | in_fall) & (n >= lo_lim[:, None]) & (n <= hi_lim[:, None]) & (n >= 0)
         & (n < frac.size))
    # pack the used samples to the left
    order = np.argsort(~w, axis=1, kind="stable")
    cnt = int(w.sum(axis=1).max())
    n = np.take_along_axis(n, order, axis=1)[:, :cnt]
    fv = np.take_along_axis(fv, order, axis=1)[:, :cnt]
    w = np.take_along_axis(w, order, axis=1)[:, :cnt]
    return _Edges(kf, n.astype(np.float64), fv, w.astype(np.float64),
                  e.astype(np.float64), fs.astype(np.float64), sig_f, floor)


@njit(cache=True)
def _chi2_rows(th: NDArray[np.float64], k_s: NDArray[np.float64], n_s: NDArray[np.float64],
                f_s: NDArray[np.float64], w_s: NDArray[np.float64], sharp_rise: bool,
                tail: bool, sig2: float) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """-2 log likelihood (times sigma^2, up to a constant) of the pulse model for every draw,
    the low and high levels marginalised: f = low + gain * model, (low, gain) fitted by least
    squares per draw (flat priors), plus sigma^2 log det of that 2x2 normal matrix.

    th: (N, 5) draws of (a, b, c, tau_r, tau_f) (samples); k_s (K,), n_s, f_s, w_s (K, M),
    every row's used samples first and in increasing order (``_edge_windows``).

    The sums of the samples alone (count, sum f, sum f^2) are the same for every draw; per draw
    only the samples where the model is not 0 are visited (a row ends at its first padding
    sample or past the edge's reach). The rise is 1 - exp(-dx / tau) rather than
    -expm1(-dx / tau): numba inlines exp and calls the library for expm1, several times
    slower, and the difference in the model is below 2e-16 in absolute terms (the sums differ
    by about 1e-15 of their range). Along a run of consecutive samples of one side the
    exponential is carried by one multiplication (exp(-1/tau) per draw)."""
    nd = th.shape[0]
    out = np.zeros(nd)
    n_rows = n_s.shape[0]
    n_cols = n_s.shape[1]
    s1 = 0.0
    sf = 0.0
    sff = 0.0
    for r in range(n_rows):
        for j in range(n_cols):
            if w_s[r, j] != 0.0:
                fv = f_s[r, j]
                s1 += 1.0
                sf += fv
                sff += fv * fv
    for i in range(nd):
        a, b, c, tr, tf = th[i, 0], th[i, 1], th[i, 2], th[i, 3], th[i, 4]
        lev = 1.0 if sharp_rise else -math.expm1(-c / tr)
        q_r = 0.0 if sharp_rise else math.exp(-1.0 / tr)
        q_f = math.exp(-1.0 / tf) if tail else 0.0
        sm = 0.0
        smm = 0.0
        sfm = 0.0
        for r in range(n_rows):
            x = a + b * k_s[r]
            y = x + c
            last_r = -1.0e300  # the previous rise sample and its exp(-dx / tau_r)
            e_r = 0.0
            last_f = -1.0e300  # the previous tail sample and its exp(-(n - y) / tau_f)
            e_f = 0.0
            for j in range(n_cols):
                if w_s[r, j] == 0.0:
                    break  # padding: the row's used samples are done
                nn = n_s[r, j]
                if nn < x:
                    continue  # model 0
                if nn < y:
                    dx = nn - x
                    if sharp_rise or dx > 40.0 * tr:
                        m = 1.0
                    elif nn == last_r + 1.0:
                        e_r *= q_r
                        m = 1.0 - e_r
                    else:
                        e_r = math.exp(-dx / tr)
                        m = 1.0 - e_r
                    last_r = nn
                elif tail and nn - y < 40.0 * tf:
                    if nn == last_f + 1.0:
                        e_f *= q_f
                    else:
                        e_f = math.exp(-(nn - y) / tf)
                    last_f = nn
                    m = lev * e_f
                else:
                    break  # past the fall (and its tail): model 0 from here on
                fv = f_s[r, j]
                sm += m
                smm += m * m
                sfm += fv * m
        det = s1 * smm - sm * sm
        if det <= 1e-12:
            out[i] = sff - sf * sf / max(s1, 1.0)
            continue
        # min over (low, gain) of sum (f - low - gain m)^2
        q = (smm * sf * sf - 2.0 * sm * sf * sfm + s1 * sfm * sfm) / det
        out[i] = sff - q + sig2 * math.log(det)
    return out


@njit(cache=True, parallel=True)
def _chi2_exact(th: NDArray[np.float64], k_s: NDArray[np.float64], n_s: NDArray[np.float64],
              f_s: NDArray[np.float64], w_s: NDArray[np.float64], sharp_rise: bool,
              tail: bool, sig2: float) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """``_chi2_rows`` over the draws in parallel (in blocks)."""
    nd = th.shape[0]
    out = np.zeros(nd)
    nb = (nd + 63) // 64
    for blk in prange(nb):
        i0 = blk * 64
        i1 = min(nd, i0 + 64)
        out[i0:i1] = _chi2_rows(th[i0:i1], k_s, n_s, f_s, w_s, sharp_rise, tail, sig2)
    return out


def _chi2(th: NDArray[np.float64], k_s: NDArray[np.float64], n_s: NDArray[np.float64],
          f_s: NDArray[np.float64], w_s: NDArray[np.float64], sharp_rise: bool,
          tail: bool, sig2: float) -> NDArray[np.float64]:
    """-2 log likelihood (times sigma^2) of the pulse model per draw (see ``_chi2_rows``):
    serial for a few draws (a parallel launch costs milliseconds), else in parallel."""
    th = np.ascontiguousarray(th, dtype=np.float64)
    if th.shape[0] < 128:
        return _chi2_rows(th, k_s, n_s, f_s, w_s, sharp_rise, tail, sig2)
    return _chi2_exact(th, k_s, n_s, f_s, w_s, sharp_rise, tail, sig2)


@dataclass(frozen=True)
class _Moments:
    """Weighted sums of an analog side's samples: L = u (d - da - db k [- dc])."""

    sw: float
    sk: float
    skk: float
    sd: float
    sdk: float
    sdd: float
    sl: float
    slk: float
    sld: float
    sll: float
    count: int

    @classmethod
    def of(cls, k: NDArray[np.float64], d: NDArray[np.float64], lv: NDArray[np.float64],
           w: NDArray[np.float64]) -> _Moments:
        return cls(float(w.sum()), float(w @ k), float(w @ (k * k)), float(w @ d),
                   float(w @ (d * k)), float(w @ (d * d)), float(w @ lv), float(w @ (lv * k)),
                   float(w @ (lv * d)), float(w @ (lv * lv)), int(k.size))


@dataclass(frozen=True)
class _FitResult:
    a: float
    b: float
    c: float  # samples
    tau_r: float  # samples (0: sharp rise)
    tau_f: float  # samples (0: sharp fall)
    s0_sigma: float  # sigma of kc - a / b (seconds)
    b_sigma: float  # samples per second
    tau_r_sigma: float
    tau_f_sigma: float
    tau_r_interval: tuple[float, float]  # 2.5 / 97.5 % posterior quantiles (samples)
    tau_r_free: bool  # the data leave the rise time's scale free (prior-bounded)
    tau_f_free: bool
    n_effective: float
    fit_chi2_per_sample: float  # sum of squared residuals / sigma^2 / samples, at the means


def _analog_samples(ed: _Edges, q: float) -> tuple[tuple[NDArray[np.float64], ...],
                                                   tuple[NDArray[np.float64], ...]]:
    """(k, n, f) of the samples on the rises and on the falls' tails, at least q from a level."""
    kk = np.broadcast_to(ed.kf[:, None], ed.n.shape)
    used = ed.w > 0
    rel_r = ed.n - ed.e[:, None]
    fall_part = ed.n >= ed.fs[:, None]
    # rise: from the rise sample on while below 1 - q (a saturated sample ends the rise)
    on_r = used & (rel_r >= 0) & ~fall_part & (ed.f <= 1.0 - q) & (ed.f > ed.floor)
    sat_r = used & (rel_r >= 0) & ~fall_part & (ed.f > 1.0 - q)
    first_sat = np.where(sat_r.any(axis=1), np.argmax(sat_r, axis=1), ed.n.shape[1])
    on_r &= np.arange(ed.n.shape[1])[None, :] < first_sat[:, None]
    # fall: from the fall sample on while above q
    on_f = used & fall_part & (ed.f >= q) & (ed.f < 1.0 - ed.floor)
    low_f = used & fall_part & (ed.f < q)
    first_low = np.where(low_f.any(axis=1), np.argmax(low_f, axis=1), ed.n.shape[1])
    on_f &= np.arange(ed.n.shape[1])[None, :] < first_low[:, None]
    rise = (kk[on_r], ed.n[on_r], ed.f[on_r])
    fall = (kk[on_f], ed.n[on_f], ed.f[on_f])
    return rise, fall


def _levels_against_model(ed: _Edges, th: NDArray[np.float64], sharp_rise: bool, tail: bool
                          ) -> tuple[float, float]:
    """(low, gain) of the least-squares fit f = low + gain m of the window samples' fractions
    to the pulse model m at th = (a, b, c, tau_r, tau_f)."""
    a, b, c, tr, tf = (float(v) for v in th)
    x = a + b * ed.kf[:, None]
    y = x + c
    nn = ed.n
    if sharp_rise or tr <= 0:
        rise = np.ones_like(nn)
        lev = 1.0
    else:
        rise = -np.expm1(-np.clip(nn - x, 0.0, None) / tr)
        lev = -math.expm1(-c / tr)
    fall = (lev * np.exp(-np.clip(nn - y, 0.0, None) / tf) if (tail and tf > 0)
            else np.zeros_like(nn))
    m = np.where(nn < x, 0.0, np.where(nn < y, rise, fall))
    used = ed.w > 0
    design = np.column_stack([np.ones(int(used.sum())), m[used]])
    (low, gain), *_ = np.linalg.lstsq(design, ed.f[used], rcond=None)
    return float(low), float(gain)


def _pmc_refine(th: NDArray[np.float64], lw: NDArray[np.float64], free: tuple[bool, bool],
                a0: float, b0: float, c0: float, ks: float, logpost: Any, lin_taus: Any,
                rng: np.random.Generator, n_draws: int
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Adaptive importance rounds (population Monte Carlo) where the grid's draws are weak.

    Coordinates phi = (the free time constants, linear, then theta3): the scaling the data
    cannot see moves the time constants and the line together along a straight line in
    these coordinates, which a Student-t proposal with a full covariance follows. Start: the
    mode of the exact posterior (Nelder-Mead from the best draw) and its Hessian (finite
    differences), or the grid's weighted spread where that is not positive. The rounds'
    draws replace the grid's when their estimate of the evidence (mean importance weight) is
    larger: a proposal that misses part of the posterior estimates less of it."""
    from scipy.optimize import minimize

    def ess_of(lw_: NDArray[np.float64]) -> float:
        w = np.exp(lw_ - np.max(lw_))
        return float(w.sum() ** 2 / np.sum(w**2))

    def log_z(lw_: NDArray[np.float64]) -> float:
        return _logsumexp(lw_) - math.log(lw_.size)

    nt = int(free[0]) + int(free[1])
    if nt == 0 or ess_of(lw) >= max(200.0, 0.05 * lw.size):
        return th, lw

    def to_phi(th_: NDArray[np.float64]) -> NDArray[np.float64]:
        cols = ([th_[:, 3]] if free[0] else []) + ([th_[:, 4]] if free[1] else [])
        return np.column_stack(cols + [th_[:, 0] - a0, (th_[:, 1] - b0) * ks, th_[:, 2] - c0])

    def lp(phi: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        tr, tf, inside, log_jac = lin_taus(phi[:, :nt])
        th_, logp = logpost(phi[:, nt:], tr, tf, inside)
        return th_, logp + log_jac

    phi_all = to_phi(th)
    wts = np.exp(lw - np.max(lw))
    wts /= wts.sum()
    dim = phi_all.shape[1]
    mu0 = wts @ phi_all
    cov0 = ((phi_all - mu0) * wts[:, None]).T @ (phi_all - mu0)
    top = phi_all[np.argsort(lw)[::-1][: max(20, lw.size // 20)]]
    sd0 = np.sqrt(np.maximum(np.diag(cov0), np.var(top, axis=0) * 1e-2))
    sd0 = np.maximum(sd0, 1e-9)
    start = phi_all[int(np.argmax(lw))]

    def neg(xs: NDArray[np.float64]) -> float:
        val = float(lp((start + xs * sd0)[None, :])[1][0])
        return -val if math.isfinite(val) else 1e30

    opt = minimize(neg, np.zeros(dim), method="Nelder-Mead",
                   options={"xatol": 1e-4, "fatol": 1e-3, "maxiter": 2500, "maxfev": 2500})
    xm = opt.x
    f0 = -float(opt.fun)
    hstep = 0.05
    ev: dict[tuple[int, ...], float] = {}

    def fval(d: tuple[int, ...]) -> float:
        if d not in ev:
            ev[d] = -neg(xm + np.array(d, dtype=float) * hstep)
        return ev[d]

    def unit(*pairs: tuple[int, int]) -> tuple[int, ...]:
        v = [0] * dim
        for i, sgn in pairs:
            v[i] += sgn
        return tuple(v)

    hess = np.zeros((dim, dim))
    for i in range(dim):
        hess[i, i] = (fval(unit((i, 1))) - 2.0 * f0 + fval(unit((i, -1)))) / hstep**2
        for j in range(i):
            hess[i, j] = hess[j, i] = (fval(unit((i, 1), (j, 1))) - fval(unit((i, 1), (j, -1)))
                                       - fval(unit((i, -1), (j, 1)))
                                       + fval(unit((i, -1), (j, -1)))) / (4.0 * hstep**2)
    evals, evecs = np.linalg.eigh(-0.5 * (hess + hess.T))
    # where the curvature is not positive (a wall, a ridge): at least the draws' spread
    evals = np.maximum(evals, 1e-2)
    mu = start + xm * sd0
    cov = (evecs / evals) @ evecs.T * np.outer(sd0, sd0)
    nu = 4.0
    lgam = (math.lgamma(0.5 * (nu + dim)) - math.lgamma(0.5 * nu)
            - 0.5 * dim * math.log(nu * math.pi))
    grid_ess, grid_z = ess_of(lw), log_z(lw)
    best_th, best_lw, best_z, best_e = th, lw, -np.inf, 0.0
    n = n_draws // 2
    for _ in range(8):
        try:
            chol = np.linalg.cholesky(cov * 1.5**2)
        except np.linalg.LinAlgError:
            break
        wide = rng.random(n) < 0.2
        z = rng.standard_normal((n, dim))
        g = rng.chisquare(nu, n) / nu
        x = mu + (z @ chol.T) * np.where(wide, 3.0, 1.0)[:, None] / np.sqrt(g)[:, None]
        sol = np.linalg.solve(chol, (x - mu).T).T
        maha = np.sum(sol * sol, axis=1)
        ld = float(np.sum(np.log(np.diag(chol))))
        q1 = lgam - 0.5 * (nu + dim) * np.log1p(maha / nu) - ld
        q3 = lgam - 0.5 * (nu + dim) * np.log1p(maha / 9.0 / nu) - ld - dim * math.log(3.0)
        logq = np.logaddexp(math.log(0.8) + q1, math.log(0.2) + q3)
        th_new, logp = lp(x)
        lw_new = logp - logq
        if not np.any(np.isfinite(lw_new)):
            break
        e = ess_of(lw_new)
        zz = log_z(lw_new)
        if e >= 20.0 and zz > best_z:
            best_th, best_lw, best_z, best_e = th_new, lw_new, zz, e
        if e >= 0.25 * n:
            break
        w = np.exp(lw_new - np.max(lw_new))
        w /= w.sum()
        mu_w = w @ x
        cov_w = ((x - mu_w) * w[:, None]).T @ (x - mu_w)
        if e >= 5.0:
            mu, cov = mu_w, cov_w + 1e-12 * np.eye(dim)
        else:
            mu = x[int(np.argmax(lw_new))]
            cov = 0.5 * cov
    # the rounds replace the grid's draws when they are better draws of no less of the
    # posterior (evidence within its Monte Carlo noise, a few hundredths)
    if best_e > grid_ess and best_z > grid_z - 0.05:
        return best_th, best_lw
    return th, lw


def _logsumexp(x: NDArray[np.float64]) -> float:
    m = float(np.max(x)) if x.size else -np.inf
    if not math.isfinite(m):
        return -np.inf
    return m + math.log(float(np.sum(np.exp(x - m))))


@dataclass(frozen=True)
class _Box:
    """A box in whitened coordinates xi around the bracket polytope: theta3 = centre + m xi."""

    centre: NDArray[np.float64]
    m: NDArray[np.float64]  # theta3 offset = m @ xi
    m_inv: NDArray[np.float64]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    log_density: float  # of the uniform distribution on the box, in theta3
    poly_mean: NDArray[np.float64]  # mean and covariance of the uniform distribution on the
    poly_cov: NDArray[np.float64]  # polytope (theta3)


def _hull(k: NDArray[np.float64], v: NDArray[np.float64], upper: bool) -> list[int]:
    """Indices of the upper / lower convex hull of points (k, v), k ascending (monotone chain).

    Of the constraints a + b k_j <= v_j (lower hull) or a + b k_j >= v_j (upper hull) only
    those of the hull's vertices can bind in (a, b)."""
    s = 1.0 if upper else -1.0
    out: list[int] = []
    for i in range(k.size):
        while len(out) >= 2:
            i0, i1 = out[-2], out[-1]
            cross = (k[i1] - k[i0]) * (v[i] - v[i0]) - (v[i1] - v[i0]) * (k[i] - k[i0])
            if s * cross >= 0.0:
                out.pop()
            else:
                break
        out.append(i)
    return out


def _bracket_box(ed: _Edges, a0: float, b0: float, c0: float, ks: float, rise_sharp: bool,
                 tail: bool, sigma_c: float) -> _Box | None:
    """A box around the polytope of the edge brackets in theta3 = (da, db * ks, dc) (relative
    to the reference line a0 + b0 k and width c0): every rise after its last low sample, a
    sharp rise at or before its first high sample; the same for the falls. The box is taken in
    the coordinates that make the polytope round (whitened by the log-barrier Hessian at its
    analytic centre), so that a uniform draw in it lands in the polytope often. None when the
    linear programmes fail."""
    from scipy.optimize import linprog

    kq = ed.kf / ks
    x0 = a0 + b0 * ed.kf
    # margins: a sharp edge is exactly bracketed; before an analog edge the last "low" sample
    # can sit on its first 1 % (floor), a fraction of tau_max (<= 1 sample) after the edge
    m_r = 1e-4 if rise_sharp else 0.02
    m_f = 1e-4 if not tail else 0.02
    rows: list[NDArray[np.float64]] = []
    rhs: list[NDArray[np.float64]] = []

    def group(sign: float, dc: float, bound: NDArray[np.float64]) -> None:
        """sign * (da + th1 k + dc * dc_coef) <= bound for every pulse: only the vertices of
        the lower convex hull of (k, bound) can bind (for either sign)."""
        idx = np.asarray(_hull(kq, bound, upper=False), dtype=np.int64)
        rows.append(sign * np.column_stack([np.ones(idx.size), kq[idx], np.full(idx.size, dc)]))
        rhs.append(bound[idx])

    group(-1.0, 0.0, -(ed.e - 1.0 - x0) + m_r)  # the rise after its last low sample
    if rise_sharp:
        group(1.0, 0.0, ed.e - x0 + 1e-4)  # ... and at or before its first high one
    group(-1.0, 1.0, -(ed.fs - 1.0 - x0 - c0) + m_f)
    if not tail:
        group(1.0, 1.0, ed.fs - x0 - c0 + 1e-4)
    lim = np.array([3.0, 3.0, 5.0 * sigma_c])
    rows.append(np.vstack([np.eye(3), -np.eye(3)]))
    rhs.append(np.concatenate([lim, lim]))
    a_ub = np.vstack(rows)
    b_ub = np.concatenate(rhs)
    # an interior point: the Chebyshev centre
    norms = np.linalg.norm(a_ub, axis=1)
    res = linprog(np.array([0.0, 0.0, 0.0, -1.0]), A_ub=np.column_stack([a_ub, norms]),
                  b_ub=b_ub, bounds=[(None, None)] * 3 + [(0.0, None)], method="highs")
    if res.status != 0 or res.x[3] <= 0.0:
        return None
    th = np.asarray(res.x[:3], dtype=np.float64)
    # the analytic centre (Newton on -sum log slack) and its Hessian
    hess = np.eye(3)
    for _ in range(50):
        slack = b_ub - a_ub @ th
        g = a_ub.T @ (1.0 / slack)
        hess = (a_ub / slack[:, None] ** 2).T @ a_ub
        step = -np.linalg.solve(hess, g)
        dec = float(-g @ step)
        t = 1.0
        while np.any(b_ub - a_ub @ (th + t * step) <= 0.0):
            t *= 0.5
        th = th + t * step
        if dec < 1e-10:
            break
    slack = b_ub - a_ub @ th
    hess = (a_ub / slack[:, None] ** 2).T @ a_ub
    chol = np.linalg.cholesky(hess)
    m = np.asarray(np.linalg.inv(chol.T), dtype=np.float64)  # theta3 - centre = m xi
    a_xi = a_ub @ m
    b_xi = b_ub - a_ub @ th
    lo = np.zeros(3)
    hi = np.zeros(3)
    for i in range(3):
        obj = np.zeros(3)
        obj[i] = 1.0
        for sign, out in ((1.0, lo), (-1.0, hi)):
            r = linprog(sign * obj, A_ub=a_xi, b_ub=b_xi, bounds=[(None, None)] * 3,
                        method="highs")
            if r.status != 0:
                return None
            out[i] = sign * r.fun
    pad = 0.02 * (hi - lo) + 1e-9
    lo, hi = lo - pad, hi + pad
    log_density = -float(np.sum(np.log(hi - lo))) + float(np.sum(np.log(np.diag(chol))))
    # moments of the polytope from uniform draws in the box
    rng = np.random.default_rng(7)
    pts = np.zeros((0, 3))
    for _ in range(8):
        xi = lo + rng.random((4000, 3)) * (hi - lo)
        inside = np.all(xi @ a_xi.T <= b_xi, axis=1)
        pts = np.vstack([pts, xi[inside]])
        if pts.shape[0] >= 400:
            break
    if pts.shape[0] < 20:
        return None
    t3 = th + pts @ m.T
    return _Box(th, m, np.asarray(chol.T, dtype=np.float64), lo, hi, log_density,
                t3.mean(axis=0), np.asarray(np.cov(t3.T), dtype=np.float64))


def _edge_posterior(
    ed: _Edges,
    kc: float,
    nominal: float,
    width_s: float,
    width_sigma_s: float,
    tau_range: tuple[float, float],
    tau_r_fixed: float | None,
    seed: int = 20240501,
) -> _FitResult:
    """Posterior means and spreads of the pulse model (see the section comment)."""
    sig_f = max(ed.sig_f, 1e-4)
    q = _Q_SIGMAS * sig_f
    rng = np.random.default_rng(seed)
    nk = ed.kf.size
    ks = max(float(np.max(np.abs(ed.kf))), 1.0)  # slope scale: theta[1] = db * ks
    (kr, nr, fr), (kf_, nf, ff) = _analog_samples(ed, q)
    rise_free = tau_r_fixed is None and kr.size >= _MIN_ANALOG
    rise_sharp = (tau_r_fixed is None and not rise_free) or (tau_r_fixed is not None
                                                             and tau_r_fixed <= 0)
    tail = kf_.size >= _MIN_ANALOG
    # reference line: the middle of each edge's bracket (rise [e - 1, e], fall [fs - 1, fs]
    # minus the nominal width), a weighted line through them
    c0_guess = width_s * nominal
    lo_x = np.maximum(ed.e - 1.0, ed.fs - 1.0 - c0_guess)
    hi_x = np.minimum(ed.e, ed.fs - c0_guess)
    ok = lo_x < hi_x
    x_i = np.where(ok, 0.5 * (lo_x + hi_x), ed.e - 0.5)
    w_i = np.where(ok, 1.0 / np.maximum(hi_x - lo_x, 0.05), 1.0)
    if nk >= 2:
        b0, a0 = (float(v) for v in np.polyfit(ed.kf, x_i, 1, w=w_i))
    else:
        b0, a0 = nominal, float(x_i[0])
    c0 = width_s * b0
    # L-space moments: d = n - reference edge position; the fractions can be corrected for
    # the levels (f -> (f - low) / gain) once a first fit knows the model
    moms: dict[str, _Moments | None] = {"r": None, "f": None}

    def set_moments(low: float, gain: float) -> None:
        if rise_free or (tau_r_fixed is not None and tau_r_fixed > 0):
            f1 = np.clip((fr - low) / gain, 1e-9, 1.0 - 1e-9)
            moms["r"] = _Moments.of(kr / ks, nr - a0 - b0 * kr, -np.log1p(-f1),
                                    ((1.0 - f1) / sig_f) ** 2)
        if tail:
            f1 = np.clip((ff - low) / gain, 1e-9, 1.0)
            moms["f"] = _Moments.of(kf_ / ks, nf - a0 - c0 - b0 * kf_, -np.log(f1),
                                    (f1 / sig_f) ** 2)

    set_moments(0.0, 1.0)

    def set_moments_model(th_ref: NDArray[np.float64], low: float, gain: float) -> None:
        """The L-space moments again, the samples chosen and linearised at the model of a
        reference draw (one Gauss-Newton step written in L): every sample the model puts on
        the analog rise or tail at least 2 noise sigmas from a level, L = L_model + (f -
        f_model) / (1 - f_model) (rise) or - (f - f_model) / f_model (tail), weight from the
        model. Unlike a cut on the measured fraction, this takes no noise-selected subset (a
        cut at 8 sigma dropped the samples whose noise pushed them to the level and biased the
        rest by several of their sigmas). Along the scaling the data cannot see, the model's
        fractions do not change, so any reference on it gives the same moments."""
        a_, b_, c_, tr_, tf_ = (float(v) for v in th_ref)
        x = a_ + b_ * ed.kf[:, None]
        y = x + c_
        nn = ed.n
        used = ed.w > 0
        fv = (ed.f - low) / gain
        kk = np.broadcast_to(ed.kf[:, None], nn.shape)
        if moms["r"] is not None and tr_ > 0:
            on = used & (nn >= x) & (nn < y)
            fp = -np.expm1(-np.clip(nn - x, 0.0, None) / tr_)
            on &= (1.0 - fp) >= 2.0 * sig_f
            lv = -np.log1p(-fp[on]) + (fv[on] - fp[on]) / (1.0 - fp[on])
            moms["r"] = _Moments.of(kk[on] / ks, nn[on] - a0 - b0 * kk[on], lv,
                                    ((1.0 - fp[on]) / sig_f) ** 2)
        if moms["f"] is not None and tf_ > 0:
            on = used & (nn >= y)
            fp = np.exp(-np.clip(nn - y, 0.0, None) / tf_)
            on &= fp >= 2.0 * sig_f
            lv = -np.log(fp[on]) - (fv[on] - fp[on]) / fp[on]
            moms["f"] = _Moments.of(kk[on] / ks, nn[on] - a0 - c0 - b0 * kk[on], lv,
                                    (fp[on] / sig_f) ** 2)
    # width prior row (theta = (da, db * ks, dc)): r_c = (dc - width_s db) / (sigma_w b0)
    vw = np.array([0.0, -width_s / ks, 1.0]) / (width_sigma_s * b0)
    # weak proposal-only regulariser: half a sample in the offset and over the run
    reg = np.diag([1.0 / 0.5**2, 1.0 / 0.5**2, 1e-6])

    def conditional(ur: NDArray[np.float64], uf: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Q(theta) = C + 2 theta.G + theta' P theta of the L-space samples and the width prior."""
        nd = ur.size
        p = np.broadcast_to(np.outer(vw, vw), (nd, 3, 3)).copy()
        g = np.zeros((nd, 3))
        cc = np.zeros(nd)
        for mom, u, fall in ((moms["r"], ur, False), (moms["f"], uf, True)):
            if mom is None:
                continue
            cc += mom.sll - 2.0 * u * mom.sld + u * u * mom.sdd
            s1 = mom.sl - u * mom.sd
            s2 = mom.slk - u * mom.sdk
            g[:, 0] += u * s1
            g[:, 1] += u * s2
            u2 = u * u
            p[:, 0, 0] += u2 * mom.sw
            p[:, 0, 1] += u2 * mom.sk
            p[:, 1, 0] += u2 * mom.sk
            p[:, 1, 1] += u2 * mom.skk
            if fall:
                g[:, 2] += u * s1
                p[:, 0, 2] += u2 * mom.sw
                p[:, 2, 0] += u2 * mom.sw
                p[:, 1, 2] += u2 * mom.sk
                p[:, 2, 1] += u2 * mom.sk
                p[:, 2, 2] += u2 * mom.sw
        return cc, g, p

    # the free log tau dimensions and their prior range (samples)
    lt_lo, lt_hi = math.log(tau_range[0] * nominal), math.log(tau_range[1] * nominal)
    dims = (["r"] if rise_free else []) + (["f"] if tail else [])
    tau_r_const = 0.0 if rise_sharp else (float(tau_r_fixed) if tau_r_fixed else float("nan"))
    # grid coordinates: ln tau of the free side; with both free (ln tau_r, ln tau_f - ln tau_r),
    # since the scaling that the data cannot see moves both time constants together
    span = lt_hi - lt_lo
    box_lo = [lt_lo] if len(dims) < 2 else [lt_lo, -span]
    box_hi = [lt_hi] if len(dims) < 2 else [lt_hi, span]

    def taus(lt: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """(tau_r, tau_f, inside the prior's support) of grid coordinates."""
        nd = lt.shape[0]
        tr = np.full(nd, tau_r_const)
        tf = np.zeros(nd)
        inside = np.ones(nd, dtype=bool)
        if len(dims) == 2:
            tr = np.exp(lt[:, 0])
            ltf = lt[:, 0] + lt[:, 1]
            inside = (ltf >= lt_lo) & (ltf <= lt_hi)
            tf = np.exp(np.clip(ltf, lt_lo, lt_hi))
        elif dims == ["r"]:
            tr = np.exp(lt[:, 0])
        elif dims == ["f"]:
            tf = np.exp(lt[:, 0])
        return tr, tf, inside

    def inv(t: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.where(t > 0, 1.0 / np.where(t > 0, t, 1.0), 0.0)

    def lin_taus(tv: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                   NDArray[np.bool_], NDArray[np.float64]]:
        """(tau_r, tau_f, inside the prior, log of the prior density in tau) of the free time
        constants given linearly (in dims order)."""
        nd_ = tv.shape[0]
        tr = np.full(nd_, tau_r_const)
        tf = np.zeros(nd_)
        inside = np.ones(nd_, dtype=bool)
        log_jac = np.zeros(nd_)
        for i, dm in enumerate(dims):
            v = tv[:, i]
            ok_v = (v >= math.exp(lt_lo)) & (v <= math.exp(lt_hi))
            inside &= ok_v
            vv = np.where(ok_v, v, math.exp(lt_lo))
            log_jac -= np.log(vv)
            if dm == "r":
                tr = vv
            else:
                tf = vv
        return tr, tf, inside, log_jac

    def profile(lt: NDArray[np.float64]) -> NDArray[np.float64]:
        """log of the L-space likelihood integrated over (a, b, c), per grid point."""
        tr, tf, inside = taus(lt)
        cc, g, p = conditional(inv(tr), inv(tf))
        p = p + reg * 1e-6
        sol = np.linalg.solve(p, g[..., None])[..., 0]
        qmin = cc - np.einsum("ni,ni->n", g, sol)
        _, logdet = np.linalg.slogdet(p)
        return np.where(inside, -0.5 * qmin - 0.5 * logdet, -np.inf)

    k_s = np.ascontiguousarray(ed.kf)
    n_s, f_s, w_s = (np.ascontiguousarray(x) for x in (ed.n, ed.f, ed.w))
    infl = 1.5
    # the polytope the brackets of the edges cut out (sharp sides: both ends; analog sides:
    # the sample before the edge), as a box in (line at the first PPS, at the last, dc): a
    # second proposal component, uniform in that box, for the directions the analog samples
    # leave to the brackets
    box = _bracket_box(ed, a0, b0, c0, ks, rise_sharp, tail, width_sigma_s * b0)
    # the proposal is the L-space Gaussian times a Gaussian of the polytope's moments (or, with
    # no polytope, the weak regulariser), mixed with the uniform box
    if box is not None:
        prec_extra = np.linalg.inv(box.poly_cov * infl**2)
        lin_extra = prec_extra @ box.poly_mean
    else:
        prec_extra, lin_extra = reg, np.zeros(3)

    def draw(lt: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Draws of (a, b, c, tau_r, tau_f) at the given grid coordinates and their log
        weights (up to the density of the grid coordinates' proposal)."""
        nd = lt.shape[0]
        tr, tf, inside = taus(lt)
        cc, g, p = conditional(inv(tr), inv(tf))
        # components: the L-space Gaussian (weakly regularised); the same times the polytope's
        # Gaussian; the uniform box. Each draw from one, its density from all
        comps = [(p + reg, -g)]
        if box is not None:
            comps.append((p + prec_extra, lin_extra - g))
        share = ([1.0] if box is None else [0.45, 0.45]) if dims else ([1.0] if box is None
                                                                         else [0.2, 0.5])
        if box is not None:
            share.append(1.0 - sum(share))
        pick = np.asarray(rng.choice(len(share), size=nd, p=np.array(share) / sum(share)))
        z = rng.standard_normal((nd, 3))
        th3 = np.zeros((nd, 3))
        gauss = []
        for ci, (pp, lin) in enumerate(comps):
            chol = np.linalg.cholesky(pp)
            mean = np.linalg.solve(pp, lin[..., None])[..., 0]
            cand = mean + np.linalg.solve(np.swapaxes(chol, 1, 2), z[..., None])[..., 0] * infl
            th3 = np.where((pick == ci)[:, None], cand, th3)
            logdiag = np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
            gauss.append((chol, mean, logdiag - 3.0 * math.log(infl)
                          - 1.5 * math.log(2.0 * math.pi)))
        if box is not None:
            xi = box.lo + rng.random((nd, 3)) * (box.hi - box.lo)
            th3 = np.where((pick == len(comps))[:, None], box.centre + xi @ box.m.T, th3)
        logq = np.full(nd, -np.inf)
        for ci, (chol, mean, lnorm) in enumerate(gauss):
            zz = np.einsum("nji,nj->ni", chol, th3 - mean) / infl  # z = L' (theta - m) / infl
            logq = np.logaddexp(logq, math.log(share[ci]) - 0.5 * np.sum(zz * zz, axis=1)
                                + lnorm)
        if box is not None:
            xi_all = (th3 - box.centre) @ box.m_inv.T
            in_box = np.all((xi_all >= box.lo) & (xi_all <= box.hi), axis=1)
            logq = np.logaddexp(logq, np.where(in_box, math.log(share[-1]) + box.log_density,
                                               -np.inf))
        th, logp = logpost(th3, tr, tf, inside)
        return th, logp - logq

    def logpost(th3: NDArray[np.float64], tr: NDArray[np.float64], tf: NDArray[np.float64],
                inside: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(a, b, c, tau_r, tau_f) and the exact log posterior (up to a constant)."""
        th = np.empty((th3.shape[0], 5))
        th[:, 0] = a0 + th3[:, 0]
        th[:, 1] = b0 + th3[:, 1] / ks
        th[:, 2] = c0 + th3[:, 2]
        th[:, 3] = np.where(tr > 0, tr, 1.0)
        th[:, 4] = np.where(tf > 0, tf, 1.0)
        chi = _chi2(th, k_s, n_s, f_s, w_s, rise_sharp, tail, sig_f**2) / sig_f**2
        r_c = th3 @ vw
        logp = np.where(inside, -0.5 * (chi + r_c * r_c), -np.inf)
        th[:, 3] = tr
        th[:, 4] = tf
        return th, logp

    # --- the draws: stratified in s = ln tau of the first free side (cells), with t = ln
    # tau_f - ln tau_r (both sides free) from a per-cell Gaussian that follows the ridge the
    # guide shows, mixed with a uniform over the t range
    nd = len(dims)
    cells = 64
    t_even = 0.15

    def grid_draws(lo: list[float], hi: list[float], counts: NDArray[np.int64],
                   mu_t: NDArray[np.float64], sd_t: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64],
                              NDArray[np.float64]]:
        """counts[i] draws in s-cell i over [lo[0], hi[0]]; log weights include the proposal
        density of the grid coordinates. Also returns the draws' t (both sides free)."""
        if nd == 0:
            th, lw = draw(np.zeros((int(counts.sum()), 0)))
            return th, lw, np.zeros(lw.size, dtype=np.int64), np.zeros(lw.size)
        wdt = (hi[0] - lo[0]) / cells
        cell_id = np.repeat(np.arange(cells), counts)
        nd_draws = cell_id.size
        lt = np.empty((nd_draws, nd))
        lt[:, 0] = lo[0] + (cell_id + rng.random(nd_draws)) * wdt
        share = counts[cell_id] / float(counts.sum())
        logq = np.log(share / wdt)
        if nd == 2:
            t_rng = hi[1] - lo[1]
            gauss = rng.random(nd_draws) >= t_even
            m_c, s_c = mu_t[cell_id], sd_t[cell_id]
            lt[:, 1] = np.where(gauss, m_c + s_c * rng.standard_normal(nd_draws),
                                lo[1] + rng.random(nd_draws) * t_rng)
            zt = (lt[:, 1] - m_c) / s_c
            q_t = (1.0 - t_even) * np.exp(-0.5 * zt * zt) / (s_c * math.sqrt(2.0 * math.pi))
            q_t += np.where((lt[:, 1] >= lo[1]) & (lt[:, 1] <= hi[1]), t_even / t_rng, 0.0)
            logq += np.log(q_t)
        th, lw = draw(lt)
        return th, lw - logq, cell_id, lt[:, 1] if nd == 2 else np.zeros(nd_draws)

    def cell_masses(lw: NDArray[np.float64], cell: NDArray[np.int64]) -> NDArray[np.float64]:
        lm = np.full(cells, -np.inf)
        for ci in np.unique(cell):
            sel_c = lw[cell == ci]
            lm[ci] = _logsumexp(sel_c) - math.log(sel_c.size)
        return lm

    def guide() -> tuple[list[float], list[float], NDArray[np.float64], NDArray[np.float64],
                         NDArray[np.float64]]:
        """Where the L-space likelihood has its mass (brackets only cut it down, samples near a
        level add a little), zoomed until resolved: the range, the mass per s-cell and (both
        sides free) the mean and spread of t in every s-cell."""
        lo_g, hi_g = list(box_lo), list(box_hi)
        gpts = 1200 if nd == 1 else 120
        for _ in range(5):
            axes = [np.linspace(lo_g[i], hi_g[i], gpts) for i in range(nd)]
            mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, nd)
            prof = profile(mesh).reshape((gpts,) * nd)
            good = prof > np.max(prof) - 40.0
            shrunk = False
            for i in range(nd):
                other = tuple(j for j in range(nd) if j != i)
                sel = np.flatnonzero(good.any(axis=other) if other else good)
                step = axes[i][1] - axes[i][0]
                lo_i = max(box_lo[i], axes[i][sel[0]] - 3 * step)
                hi_i = min(box_hi[i], axes[i][sel[-1]] + 3 * step)
                shrunk |= (hi_i - lo_i) < 0.5 * (hi_g[i] - lo_g[i])
                lo_g[i], hi_g[i] = lo_i, hi_i
            if not shrunk:
                break
        sub = 4  # profile at 4 points per s-cell
        s_ax = lo_g[0] + (np.arange(cells * sub) + 0.5) * (hi_g[0] - lo_g[0]) / (cells * sub)
        if nd == 1:
            prof = profile(s_ax[:, None]).reshape(cells, sub)
            return lo_g, hi_g, np.logaddexp.reduce(prof, axis=1), np.zeros(cells), np.ones(cells)
        t_ax = np.linspace(lo_g[1], hi_g[1], 300)
        mesh = np.stack(np.meshgrid(s_ax, t_ax, indexing="ij"), -1).reshape(-1, 2)
        prof = profile(mesh).reshape(cells, sub, t_ax.size)
        pt = np.logaddexp.reduce(prof, axis=1)  # (cells, t)
        gm = np.logaddexp.reduce(pt, axis=1)
        wt = np.exp(pt - np.where(np.isfinite(gm), gm, 0.0)[:, None])
        wt = np.where(np.isfinite(wt), wt, 0.0)
        tot = np.maximum(wt.sum(axis=1), 1e-300)
        mu = (wt @ t_ax) / tot
        sd = np.sqrt(np.maximum((wt @ t_ax**2) / tot - mu**2, 0.0))
        return lo_g, hi_g, gm, mu, 1.5 * np.maximum(sd, t_ax[1] - t_ax[0])

    def ess_of(lw_: NDArray[np.float64]) -> float:
        wv = np.exp(lw_ - np.max(lw_))
        return float(wv.sum() ** 2 / np.sum(wv**2))

    def allot(lmass: NDArray[np.float64], total: int, even: float) -> NDArray[np.int64]:
        m = np.exp(lmass - np.max(lmass))
        m = np.where(np.isfinite(m), m, 0.0)
        share = (1.0 - even) * m / m.sum() + even / m.size
        return np.maximum(np.rint(share * total).astype(np.int64), 1)

    def t_from_draws(lw: NDArray[np.float64], cell: NDArray[np.int64], tt: NDArray[np.float64],
                     mu: NDArray[np.float64], sd: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per s-cell mean and spread of t from weighted draws (where they say enough)."""
        mu, sd = mu.copy(), sd.copy()
        for ci in np.unique(cell):
            sel_c = cell == ci
            wv = np.exp(lw[sel_c] - np.max(lw[sel_c]))
            if not np.all(np.isfinite(wv)) or wv.sum() <= 0:
                continue
            wv /= wv.sum()
            if 1.0 / np.sum(wv**2) < 4.0:
                continue
            m_c = float(wv @ tt[sel_c])
            s_c = math.sqrt(max(float(wv @ (tt[sel_c] - m_c) ** 2), 0.0))
            mu[ci], sd[ci] = m_c, max(1.5 * s_c, 0.25 * sd[ci])
        return mu, sd

    lo, hi = list(box_lo), list(box_hi)
    if nd == 0:
        th, lw, cell, _ = grid_draws(lo, hi, np.array([_N_DRAWS[0]]), np.zeros(1), np.ones(1))
    else:
        lo, hi, gm, mu_t, sd_t = guide()
        # draws allotted by the guide; the levels against the model of those draws (the exact
        # likelihood fits them; the L-space moments take them as given): when they are off by
        # more than a few hundredths of the noise, the moments and the guide again
        counts = allot(gm, _N_DRAWS[nd] // 3, 0.3)
        th, lw, cell, tt = grid_draws(lo, hi, counts, mu_t, sd_t)
        # the levels against the model of the best draw, and the moments linearised there
        # (see set_moments_model); the guide and the draws again
        th_best = th[int(np.argmax(lw))]
        low, gain = _levels_against_model(ed, th_best, rise_sharp, tail)
        set_moments_model(th_best, low, gain)
        lo, hi, gm, mu_t, sd_t = guide()
        counts = allot(gm, _N_DRAWS[nd] // 3, 0.3)
        th, lw, cell, tt = grid_draws(lo, hi, counts, mu_t, sd_t)

        if nd == 2:
            # t along the ridge: a weighted line t(s) through the draws, a few times while the
            # draws find more (the L-space guide of t can be far wider than the exact one)
            cur = ess_of(lw)
            for _ in range(2):
                wt = np.exp(lw - np.max(lw))
                wt /= wt.sum()
                sv = np.log(th[:, 3])
                sm_, tm_ = float(wt @ sv), float(wt @ tt)
                vs = float(wt @ (sv - sm_) ** 2)
                slope = float(wt @ ((sv - sm_) * (tt - tm_))) / vs if vs > 0 else 0.0
                res = tt - tm_ - slope * (sv - sm_)
                rsd = math.sqrt(max(float(wt @ res**2), 0.0))
                centres = lo[0] + (np.arange(cells) + 0.5) * (hi[0] - lo[0]) / cells
                mu_n = tm_ + slope * (centres - sm_)
                sd_n = np.full(cells, max(2.0 * rsd, 1e-3))
                th2, lw2, cell2, tt2 = grid_draws(lo, hi, counts, mu_n, sd_n)
                e2 = ess_of(lw2)
                if e2 <= cur:
                    break
                th, lw, cell, tt, mu_t, sd_t, cur = th2, lw2, cell2, tt2, mu_n, sd_n, e2
        # where the exact mass sits in a part of the s range, zoom to it and draw again; then
        # the final draws allotted by the exact cell masses (t: as the draws found it)
        for it in range(3):
            lm = cell_masses(lw, cell)
            if nd == 2:
                mu_t, sd_t = t_from_draws(lw, cell, tt, mu_t, sd_t)
            # the cells holding all but 1e-6 of the mass; zoom only on enough draws
            mass = np.exp(lm - np.max(lm))
            mass = np.where(np.isfinite(mass), mass, 0.0)
            cum = np.cumsum(mass) / mass.sum()
            i0 = int(np.searchsorted(cum, 1e-6)) - 1
            i1 = int(np.searchsorted(cum, 1.0 - 1e-6)) + 2
            if it == 2 or i1 - i0 >= cells // 3 or ess_of(lw) < 30.0:
                break
            wdt = (hi[0] - lo[0]) / cells
            new_lo = max(box_lo[0], lo[0] + i0 * wdt)
            new_hi = min(box_hi[0], lo[0] + i1 * wdt)
            # carry t's mean and spread over to the new cells
            old_c = lo[0] + (np.arange(cells) + 0.5) * wdt
            new_c = new_lo + (np.arange(cells) + 0.5) * (new_hi - new_lo) / cells
            mu_t = np.interp(new_c, old_c, mu_t)
            sd_t = np.interp(new_c, old_c, sd_t)
            lo[0], hi[0] = new_lo, new_hi
            counts = np.full(cells, max(_N_DRAWS[nd] // (3 * cells), 2))
            th, lw, cell, tt = grid_draws(lo, hi, counts, mu_t, sd_t)
        counts = allot(lm, _N_DRAWS[nd], 0.2)
        th, lw, cell, tt = grid_draws(lo, hi, counts, mu_t, sd_t)
        # where the samples near a level pin the posterior much tighter than the L-space
        # moments (slow edges: the second sample after an edge, a fraction of a noise sigma
        # from the level, holds the rise time), the grid's draws are few where it matters:
        # then adaptive rounds of a Student-t proposal in (grid coordinates, theta3) fitted to
        # the weighted draws (population Monte Carlo), kept when they do better
        th, lw = _pmc_refine(th, lw, ("r" in dims, "f" in dims), a0, b0, c0, ks, logpost,
                             lin_taus, rng, _N_DRAWS[nd])
    ok_w = np.isfinite(lw)
    lw = np.where(ok_w, lw, -np.inf)
    wts = np.exp(lw - np.max(lw))
    wts /= wts.sum()
    ess = float(1.0 / np.sum(wts**2))
    s0 = kc - th[:, 0] / th[:, 1]

    def mean_sd(x: NDArray[np.float64]) -> tuple[float, float]:
        m = float(wts @ x)
        return m, float(math.sqrt(max(float(wts @ (x - m) ** 2), 0.0)))

    s0_m, s0_sd = mean_sd(s0)
    b_m, b_sd = mean_sd(th[:, 1])
    c_m, _ = mean_sd(th[:, 2])
    tr_m, tr_sd = mean_sd(th[:, 3]) if not rise_sharp else (0.0, 0.0)
    tf_m, tf_sd = mean_sd(th[:, 4]) if tail else (0.0, 0.0)
    if rise_free:
        order = np.argsort(th[:, 3])
        cw = np.cumsum(wts[order])
        tr_lo = float(th[order, 3][np.searchsorted(cw, 0.025)])
        tr_hi = float(th[order, 3][min(np.searchsorted(cw, 0.975), cw.size - 1)])
    else:
        tr_lo = tr_hi = tr_m
    # the data leave a time constant's scale free when its 95 % interval spans more than a
    # factor 1.5 (the prior's spans 20)
    def free(col: int) -> bool:
        order = np.argsort(th[:, col])
        cw = np.cumsum(wts[order])
        q_lo = float(th[order, col][np.searchsorted(cw, 0.025)])
        q_hi = float(th[order, col][min(np.searchsorted(cw, 0.975), cw.size - 1)])
        return q_lo > 0 and q_hi / q_lo > 1.5

    # how well the pulse model fits at the estimate (about 1 when it describes the channel)
    th_m = np.array([[b_m * (kc - s0_m), b_m, c_m, tr_m if tr_m > 0 else 1.0,
                      tf_m if tf_m > 0 else 1.0]])
    n_used = float(np.sum(w_s))
    chi_m = float(_chi2(th_m, k_s, n_s, f_s, w_s, rise_sharp, tail, sig_f**2)[0])
    fit_chi2 = chi_m / sig_f**2 / max(n_used, 1.0)
    return _FitResult(
        fit_chi2_per_sample=fit_chi2,
        a=b_m * (kc - s0_m), b=b_m, c=c_m, tau_r=tr_m, tau_f=tf_m, s0_sigma=s0_sd,
        b_sigma=b_sd, tau_r_sigma=tr_sd, tau_f_sigma=tf_sd, tau_r_interval=(tr_lo, tr_hi),
        tau_r_free=rise_free and free(3), tau_f_free=tail and free(4), n_effective=ess,
    )


def _edge_residuals(
    x_line: NDArray[np.float64],
    e: NDArray[np.float64],
    fr: NDArray[np.float64],
    floor: float,
    tau: float,
) -> NDArray[np.float64]:
    """Per-edge (estimate - line) in samples; saturated edges: distance to their interval."""
    inter = fr < 1.0 - floor
    out = np.empty_like(x_line)
    out[inter] = e[inter] + tau * np.log1p(-np.clip(fr[inter], 0.0, 1.0 - floor)) - x_line[inter]
    lo = e[~inter] - 1.0
    hi = np.maximum(e[~inter] - tau * math.log(1.0 / floor), lo)
    xs = x_line[~inter]
    out[~inter] = np.clip(xs, lo, hi) - xs
    return out


def _rise_is_pps_edge(
    pulses: Pulses, j: int, x_pps: float, tau: float, noise_frac: float
) -> bool:
    """Is the rise of pulse j the edge of the PPS predicted at sample position x_pps?"""
    e = float(pulses.rise_sample[j])
    if not math.isfinite(tau):  # mid-level edges: within half a sample
        return abs(float(pulses.rise_idx[j]) - x_pps) < 0.5
    lnf = -math.log1p(-pulses.edge_floor)
    if not (e - 1.0 - tau * lnf - 0.05 < x_pps < e - tau * lnf + 0.05):
        return False
    f_pred = -math.expm1(-max(e - x_pps, 0.0) / tau)
    return abs(float(pulses.rise_fraction[j]) - f_pred) < 8.0 * noise_frac + 0.02


def _marker_utc_second(marker_utc: datetime | str) -> datetime:
    if isinstance(marker_utc, str):
        marker_utc = datetime.fromisoformat(marker_utc.replace("Z", "+00:00"))
    if marker_utc.tzinfo is None:
        marker_utc = marker_utc.replace(tzinfo=UTC)
    return marker_utc.astimezone(UTC).replace(microsecond=0)


def synchronise(
    time_ref_V: NDArray[np.floating] | list[float],
    sample_rate_hz: float,
    marker_utc: datetime | str,
    *,
    high_V: float | None = None,
    pps_duration_s: float = PPS_DURATION_S,
    marker_duration_s: float = MARKER_DURATION_S,
    rise_tau_s: float | None = None,
    rise_tau_range_s: tuple[float, float] = RISE_TAU_RANGE_S,
    pps_width_sigma_s: float = 0.5e-3,
    file: str | None = None,
) -> ClockSync:
    """Fit DAQ sample index -> GPS time from the PPS/marker channel (paper section II).

    ``sample_rate_hz`` is the nominal rate; the true rate is fitted. ``marker_utc`` is the UTC
    second the operator read when starting the marker (fractions are dropped). ``file`` names
    the DAQ file in error messages.

    The analog rise (and fall tail) of the edges is modelled as first order, its time constant
    estimated from the data with a log-uniform prior over ``rise_tau_range_s``, or fixed to
    ``rise_tau_s`` when the hardware's value is known (0: mid-level crossings, sharp edges).
    The PPS width is 0.1 s +- ``pps_width_sigma_s``. Where the data leave the time free (see the
    section comment of ``_edge_posterior``), ``t0_sigma_s`` says by how much and
    ``timing_note`` says so.
    """
    v = np.asarray(time_ref_V, dtype=np.float64).ravel()
    nominal = float(sample_rate_hz)
    if not (nominal > 0 and math.isfinite(nominal)):
        raise ProcessingError(f"sample rate must be positive, got {sample_rate_hz!r}", file=file)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ProcessingError("time-reference channel is empty or holds NaN/inf", file=file)
    marker_sec = _marker_utc_second(marker_utc)
    leap = gps_minus_utc_s(marker_sec)
    marker_gps_second = utc_to_t_gps_s(marker_sec)  # integer: start of the marker's GPS second

    p0 = detect_pulses(v, high_V=high_V)
    if len(p0) == 0:
        raise ProcessingError(
            "no PPS pulses on the time-reference channel (no second signal level found)",
            file=file)
    dur_s = p0.duration_samples / nominal
    both = p0.rise_seen & p0.fall_seen
    split = math.sqrt(pps_duration_s * marker_duration_s)  # 0.22 s between the two durations
    is_pps = both & (dur_s >= 0.2 * pps_duration_s) & (dur_s < split)
    marker_max = marker_duration_s + pps_duration_s + 0.3 * marker_duration_s
    is_marker = p0.rise_seen & (dur_s >= split) & ((dur_s <= marker_max) | ~p0.fall_seen)
    starts_in_marker = (~p0.rise_seen) & (dur_s >= split)
    n_ignored = int(len(p0) - np.count_nonzero(is_pps) - np.count_nonzero(is_marker))
    if np.count_nonzero(is_pps) < 2:
        raise ProcessingError(
            f"found {np.count_nonzero(is_pps)} PPS pulse(s) (high for about {pps_duration_s} s) "
            f"among {len(p0)} pulses on the time-reference channel; at least 2 are needed to "
            "fit the DAQ clock", file=file)
    if not np.any(is_marker):
        if np.any(starts_in_marker):
            raise ProcessingError(
                "the marker pulse begins before the first sample (the recording starts while it "
                "is high), so its start time is unknown", file=file)
        raise ProcessingError(
            f"no marker pulse (high for about {marker_duration_s} s) on the time-reference "
            f"channel among {len(p0)} pulses (was it pressed before or after the recording?); "
            "the absolute GPS second cannot be labelled",
            file=file)

    # --- number the PPS edges and fit the clock -------------------------------------------
    pps_j = np.flatnonzero(is_pps)
    crude = p0.rise_idx[pps_j]
    k = _number_pps(crude, nominal)
    # drop spurious pulses: more than 50 ms off the line or a second used twice
    b_c, a_c = np.polyfit(k.astype(np.float64), crude, 1)
    off = np.abs(crude - (a_c + b_c * k)) / b_c
    keep = off < 0.05
    _, first = np.unique(k[keep], return_index=True)
    kept = np.flatnonzero(keep)[first]
    n_ignored += int(pps_j.size - kept.size)
    pps_j, k = pps_j[kept], k[kept]
    if pps_j.size < 2:
        raise ProcessingError("fewer than 2 consistent PPS pulses on the time-reference channel",
                              file=file)
    kc = float(np.mean(k))
    kf = k.astype(np.float64) - kc
    b0, a0 = np.polyfit(kf, p0.rise_idx[pps_j], 1)
    e = p0.rise_sample[pps_j].astype(np.float64)
    fr = p0.rise_fraction[pps_j]
    floor = p0.edge_floor
    noise_frac = p0.noise_V / (p0.high_V - p0.low_V)
    n_on_rise = int(np.count_nonzero(fr < 1.0 - floor))
    edge_model = "mid-level"
    tau_s = float("nan")
    a, b = float(a0), float(b0)
    tail = False
    fit: _FitResult | None = None
    if rise_tau_s is None or rise_tau_s > 0:
        # window limits: the neighbouring pulses (a marker can follow a PPS closely)
        nxt = np.minimum(pps_j + 1, len(p0) - 1)
        prv = np.maximum(pps_j - 1, 0)
        hi_lim = np.where(pps_j + 1 < len(p0), p0.rise_sample[nxt] - 1, v.size - 1)
        prev_end = np.where(p0.fall_seen[prv], p0.fall_sample[prv] + _WIN_AFTER, 0)
        lo_lim = np.where(pps_j > 0, prev_end + 1, 0)
        tau_fixed = None if rise_tau_s is None else float(rise_tau_s) * nominal
        span = p0.high_V - p0.low_V
        data = _edge_windows((v - p0.low_V) / span, kf, p0.rise_sample[pps_j],
                             p0.fall_sample[pps_j], lo_lim.astype(np.int64),
                             hi_lim.astype(np.int64), p0.noise_V / span, floor)
        fit = _edge_posterior(data, kc, nominal, float(pps_duration_s),
                              float(pps_width_sigma_s), rise_tau_range_s, tau_fixed)
        a, b, tau_s = fit.a, fit.b, fit.tau_r
        tail = fit.tau_f > 0
        edge_model = "first-order" if tau_s > 0 else "sharp"
    # how often the edge phase against the sample grid wraps over the run: with two or more
    # wraps the data fix the rise time and the clock rate
    phi0 = float((a + b * kf[0]) % 1.0)
    sweep = (b - nominal) * float(kf[-1] - kf[0])
    n_wraps = abs(math.floor(phi0 + sweep) - math.floor(phi0))
    c_w = fit.c if fit is not None else float(pps_duration_s) * b
    psi0 = float((a + b * kf[0] + c_w) % 1.0)
    n_fall_wraps = abs(math.floor(psi0 + sweep) - math.floor(psi0))
    ffr_all = p0.fall_fraction[pps_j]
    n_on_fall = int(np.count_nonzero((ffr_all > floor) & (ffr_all < 1.0 - floor)))
    if fit is not None:
        # plus a floor for what the model does not resolve (PPS jitter, DAQ aperture, the
        # levels), as a timing error of SYNC_FLOOR_S at the first sample and at both ends
        span_s = max(float(kf[-1] - kf[0]), 1.0)
        t0_sig = math.hypot(fit.s0_sigma, SYNC_FLOOR_S)
        ppm_sig = math.hypot(fit.b_sigma / nominal * 1e6, 2.0 * SYNC_FLOOR_S / span_s * 1e6)
    else:  # mid-level edges: least-squares spread of the line
        _, cv = np.polyfit(kf, p0.rise_idx[pps_j], 1, cov=True)
        t0_sig = math.sqrt(max(cv[1, 1], 0.0) + (a / b) ** 2 * max(cv[0, 0], 0.0)) / b
        ppm_sig = math.sqrt(max(cv[0, 0], 0.0)) / nominal * 1e6
    if edge_model != "mid-level":
        pulses = detect_pulses(v, high_V=high_V, rise_tau_samples=tau_s)
        res_samples = _edge_residuals(a + b * kf, e, fr, floor, tau_s)
    else:
        pulses = p0
        res_samples = p0.rise_idx[pps_j] - (a + b * kf)
    rate = b  # samples per GPS second

    # --- the marker: start time in seconds relative to PPS number 0 -----------------------
    def rel_s(idx: NDArray[np.float64] | float) -> NDArray[np.float64]:
        return (np.asarray(idx, dtype=np.float64) - a) / b + kc

    mk = np.flatnonzero(is_marker)
    pps_slots = set(k.tolist())
    on_pps = np.zeros(mk.size, dtype=bool)
    starts_rel = []
    for i, j in enumerate(mk):
        r = float(rel_s(pulses.rise_idx[j]))
        slot = round(r)
        on_pps[i] = slot not in pps_slots and _rise_is_pps_edge(
            pulses, int(j), a + b * (slot - kc), tau_s if tau_s > 0 else math.nan,
            noise_frac)
        s = r
        if on_pps[i] and pulses.fall_seen[j]:
            # the merged pulse rises on the PPS edge: the marker started while that PPS was
            # high; take its start from its end, within the PPS's 0.1 s.
            f_rel = float(rel_s(pulses.fall_idx[j])) - marker_duration_s
            s = min(max(f_rel, slot + 1e-6), slot + pps_duration_s)
        elif on_pps[i]:
            s = slot + 1e-6
        starts_rel.append(s)
    starts = np.asarray(starts_rel)
    # GPS second of relative PPS 0: marker start in [M, M + 1)  ->  T0 = ceil(M - s)
    offsets = np.ceil(marker_gps_second - starts).astype(np.int64)
    if np.unique(offsets).size > 1:
        at = ", ".join(f"sample {pulses.rise_idx[j]:.1f}" for j in mk)
        raise ProcessingError(
            f"{mk.size} marker pulses ({at}) that disagree about the GPS second: only one "
            f"marker may be started in the UTC second {marker_sec.isoformat()}", file=file)
    T0 = int(offsets[0])
    i_first = int(np.argmin(starts))
    marker_rise_idx = float(pulses.rise_idx[mk[i_first]])
    marker_t = float(T0 + starts[i_first])
    if marker_rise_idx < 0 or marker_rise_idx > v.size - 1:
        raise ProcessingError("the marker lies outside the recording", file=file)

    # --- bookkeeping ----------------------------------------------------------------------
    slots = np.arange(int(k[0]), int(k[-1]) + 1)
    absent = np.setdiff1d(slots, k)
    swallowed = 0
    for i, j in enumerate(mk):
        r0 = round(float(rel_s(pulses.rise_idx[j]))) if on_pps[i] else float(starts[i])
        r1 = float(rel_s(pulses.fall_idx[j])) if pulses.fall_seen[j] else math.inf
        swallowed += int(np.count_nonzero((absent >= r0) & (absent <= r1)))
    pps_rise = pulses.rise_idx[pps_j] if edge_model == "first-order" else p0.rise_idx[pps_j]
    t0_gps = T0 + kc - a / b
    res_s = res_samples / rate
    return ClockSync(
        t0_gps_s=float(t0_gps),
        rate_hz=float(rate),
        nominal_rate_hz=nominal,
        clock_ppm=float((rate / nominal - 1.0) * 1e6),
        gps_minus_utc_s=int(leap),
        pps_rise_idx=np.asarray(pps_rise, dtype=np.float64),
        pps_t_gps_s=(T0 + k).astype(np.float64),
        residuals_s=res_s,
        residual_rms_s=float(np.sqrt(np.mean(res_s**2))),
        marker_rise_idx=marker_rise_idx,
        marker_t_gps_s=marker_t,
        n_pps=int(k.size),
        n_pps_missing=int(absent.size - swallowed),
        n_pps_swallowed=int(swallowed),
        n_samples=int(v.size),
        rise_tau_s=float(tau_s / nominal) if math.isfinite(tau_s) else float("nan"),
        edge_model=edge_model,
        n_pulses_ignored=n_ignored,
        n_edges_on_rise=n_on_rise,
        n_phase_wraps=n_wraps,
        t0_sigma_s=float(t0_sig),
        clock_ppm_sigma=float(ppm_sig),
        pps_width_s=float(c_w / b),
        fall_model="first-order" if tail else "sharp",
        fall_tau_s=(fit.tau_f / nominal) if (fit is not None and tail) else float("nan"),
        n_edges_on_fall=n_on_fall,
        n_fall_wraps=int(n_fall_wraps),
        rise_tau_sigma_s=(fit.tau_r_sigma / nominal) if fit is not None else float("nan"),
        rise_tau_interval_s=((fit.tau_r_interval[0] / nominal, fit.tau_r_interval[1] / nominal)
                             if fit is not None else (float("nan"), float("nan"))),
        rise_tau_free=bool(fit.tau_r_free) if fit is not None else False,
        fall_tau_free=bool(fit.tau_f_free) if fit is not None else False,
        phase_sweep_samples=float(abs(sweep)),
        n_effective_draws=fit.n_effective if fit is not None else float("nan"),
        edge_fit_chi2_per_sample=(fit.fit_chi2_per_sample if fit is not None
                                  else float("nan")),
    )
