"""DAQ clock -> GPS time from the time-reference channel (paper section II, Fig. 3).

The 8th DAQ channel carries the receiver's PPS (high for 0.1 s from every integer GPS second)
OR-ed with one hand-triggered marker (high for 0.5 s, started inside the UTC second the operator
read off the receiver, ``marker_utc``). This module

1. finds the pulses with sub-sample edge times (``detect_pulses``);
2. classifies them by duration, numbers the PPS edges by their spacing (gaps allowed) and fits
   the DAQ sample index -> GPS time line (offset and true rate) by least squares over all PPS
   rising edges, modelling the analog first-order rise of the edge (``synchronise``);
3. labels the absolute seconds with the marker: its start lies in
   [marker_utc + leap, marker_utc + leap + 1) on the GPS time scale.

Why the edge model: the DAQ clock is off nominal by tens of ppm, so the phase of the PPS edge
against the sample grid sweeps less than one sample over a run; edges rounded to whole samples
(or a line through mid-level crossings) are biased by up to half a sample (20 ms at 25 Hz)
somewhere in the run. The first sample after an edge reads an intermediate voltage
v = low + (high - low) (1 - exp(-dt / tau)) when dt is a few tau; that value gives dt. Samples
that are already fully high only bound the edge to an interval, which enters the fit as a
one-sided (hinge) residual. tau is fitted together with the line.

The falls are used too (``_pulse_fit``): the fall is at edge + pulse width (0.1 s, fitted with
a ``pps_width_sigma_s`` prior), sharp or with its own first-order tail (chosen from the data);
its phase is the rise's + half a sample at 25 Hz, so its brackets and its wrap are a second
sharp reference. Where the analog samples leave a direction free, the estimate is the centre
of the feasible region (posterior mean by importance sampling), and ClockSync carries the
1-sigma spreads ``t0_sigma_s`` / ``clock_ppm_sigma``; ``timing_note`` warns beyond 0.5 ms / 2.5 ppm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.optimize import least_squares

from fusion.errors import ProcessingError
from fusion.timing.timebase import gps_minus_utc_s, t_gps_s_to_week_sow, utc_to_t_gps_s

PPS_DURATION_S = 0.1
MARKER_DURATION_S = 0.5
# Time constant of the analog rise of the time-reference edges ("a few ms"): the prior of the
# fit, which decides only when the data cannot (one wrap of the edge phase over the run).
RISE_TAU_PRIOR_S = 0.003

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

    @property
    def timing_note(self) -> str | None:
        """A warning when the channel fixes the DAQ time to worse than 1 ms (2 sigma) or the
        clock rate to worse than 5 ppm (2 sigma), with the reason."""
        if self.edge_model != "first-order":
            return None
        sig_ms = self.t0_sigma_s * 1e3
        sig_ppm = self.clock_ppm_sigma
        bad_t = not (sig_ms <= 0.5)
        bad_r = not (sig_ppm <= 2.5)
        spread = f"t0 +- {sig_ms:.2f} ms, clock +- {sig_ppm:.1f} ppm (1 sigma)"
        if self.n_edges_on_rise == 0 and self.n_edges_on_fall == 0 and (bad_t or bad_r):
            return ("no PPS edge sample fell on the analog rise (or fall): the edge phase is "
                    "known only to an interval cut out by the brackets of the rises and falls; "
                    + spread)
        if bad_t or bad_r:
            why = ("the edge phase crossed a sample fewer than twice (rises and falls "
                   f"together: {self.n_phase_wraps + self.n_fall_wraps}), so the clock rate "
                   "rests partly on the assumed rise time and pulse width")
            return f"the time-reference channel fixes the DAQ clock only to {spread}: {why}"
        return None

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


# --- the joint pulse model -------------------------------------------------------------------
#
# Every PPS pulse k rises at sample position x_k = a + b k (k centred) and falls at
# y_k = x_k + c, c = pulse width in samples (0.1 s * rate). Sample n of the pulse reads the
# fraction (of high - low)
#   0                                            n < x_k
#   1 - exp(-(n - x_k) / tau_r)                  x_k <= n < y_k        (first-order rise)
#   (1 - exp(-c / tau_r)) exp(-(n - y_k) / tau_f) n >= y_k             (tail; 0 if sharp)
# with Gaussian noise of known sigma. Samples at a level (fully low or high) bracket the edges
# (the last low and first high sample of the rise, the last high and first low of the fall);
# samples on the analog rise or tail locate them. The rise and fall phases against the sample
# grid differ by c mod 1 (half a sample at 25 Hz), so the falls add a second sharp reference.


@dataclass(frozen=True)
class _PulseData:
    kf: NDArray[np.float64]  # (K,) centred PPS numbers
    n: NDArray[np.float64]  # (K, M) sample indices from the sample before the rise sample ...
    f: NDArray[np.float64]  # (K, M) measured fractions
    w: NDArray[np.float64]  # (K, M) 1 for a used sample, 0 for padding
    e: NDArray[np.float64]  # (K,) rise sample (first above the low level's noise)
    fs: NDArray[np.float64]  # (K,) fall sample (first below the high level's noise)
    sig_f: float
    floor: float


def _pulse_data(frac: NDArray[np.float64], kf: NDArray[np.float64], e: NDArray[np.int64],
                fs: NDArray[np.int64], sig_f: float, floor: float) -> _PulseData:
    """Samples e - 1 .. fs + 1 of every pulse (... to one past the first low sample)."""
    m = int(np.max(fs - e)) + 3
    n = (e - 1)[:, None] + np.arange(m)[None, :]
    w = (n <= (fs + 1)[:, None]) & (n >= 0) & (n < frac.size)
    nc = np.clip(n, 0, frac.size - 1)
    return _PulseData(kf, n.astype(np.float64), frac[nc], w.astype(np.float64),
                      e.astype(np.float64), fs.astype(np.float64), sig_f, floor)


@njit(cache=True)
def _chi2_draws(th: NDArray[np.float64], k_s: NDArray[np.float64], n_s: NDArray[np.float64],
                f_s: NDArray[np.float64], w_s: NDArray[np.float64], tail: bool
                ) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Sum of squared fraction residuals (unscaled) of the pulse model for every draw.

    th: (N, 5) draws of (a, b, tau_r, c, tau_f) (tau in samples, linear); k_s (R,), n_s, f_s,
    w_s (R, M) as in ``_PulseData``; the model of the section comment above."""
    nd = th.shape[0]
    out = np.zeros(nd)
    for i in range(nd):
        a, b, tr, c, tf = th[i, 0], th[i, 1], th[i, 2], th[i, 3], th[i, 4]
        lev = -math.expm1(-c / tr)
        s = 0.0
        for r in range(n_s.shape[0]):
            x = a + b * k_s[r]
            y = x + c
            for j in range(n_s.shape[1]):
                if w_s[r, j] == 0.0:
                    continue
                nn = n_s[r, j]
                if nn < x:
                    m = 0.0
                elif nn < y:
                    m = -math.expm1(-(nn - x) / tr)
                elif tail:
                    m = lev * math.exp(-(nn - y) / tf)
                else:
                    m = 0.0
                dv = f_s[r, j] - m
                s += dv * dv
        out[i] = s
    return out


def _hull(k: NDArray[np.float64], v: NDArray[np.float64], upper: bool) -> list[int]:
    """Indices of the upper / lower convex hull of points (k, v), k ascending (monotone chain).

    The constraints v_j < a + b k_j (upper hull) or a + b k_j < v_j (lower hull) that can bind
    in (a, b) are those of the hull's vertices."""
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


@dataclass(frozen=True)
class _FitResult:
    a: float
    b: float
    tau_r: float  # samples
    c: float  # samples
    tau_f: float  # samples (0: sharp fall)
    s0_sigma: float  # sigma of kc - a / b (seconds)
    b_sigma: float  # samples per second
    n_effective: float  # effective posterior draws (0: Laplace approximation)


def _pulse_fit(
    d: _PulseData,
    a0: float,
    b0: float,
    kc: float,
    tail: bool,
    tau_prior: float,
    tau_sigma_ln: float,
    width_s: float,
    width_sigma_s: float,
    n_draws: int = 1500,
) -> _FitResult:
    """Joint fit of (a, b, ln tau_r, c[, ln tau_f]) to all PPS pulses, then posterior mean.

    1. MAP by least squares: voltage residuals of every sample near every rise and fall, plus
       hinges that keep each edge inside its bracket (they give the optimiser a gradient where
       the model is flat) and the priors (log-normal tau, Gaussian pulse width).
    2. Where the analog samples do not pin a direction of (t0, rate) - no sample ever on the
       rise or tail, or a single wrap that leaves the tau-vs-rate scale free - the posterior is
       flat inside the feasible polygon the brackets cut out. Its mean (the polygon's centroid
       in those directions) and spread are computed by adaptive importance sampling on the
       exact likelihood of the informative pulses: those with a sample on the analog rise or
       tail plus the hull vertices of the brackets (the only bracket constraints that bind).
       Skipped when the Laplace approximation is already sharp and no bracket is active.
    """
    sig_f = max(d.sig_f, 1e-4)
    sig_h = 1e-3  # samples
    lnf = -math.log1p(-d.floor)
    kcol = d.kf[:, None]
    wflat = d.w.ravel() > 0
    nfl = d.n.ravel()[wflat]
    ffl = d.f.ravel()[wflat]
    kfl = np.broadcast_to(kcol, d.n.shape).ravel()[wflat]
    ltp = math.log(tau_prior)
    bw = b0  # rate for the width prior (fixed: keeps the residuals linear in c)
    npar = 5 if tail else 4

    def unpack(p: NDArray[np.float64]) -> tuple[float, float, float, float, float]:
        return (float(p[0]), float(p[1]), float(p[2]), float(p[3]),
                float(p[4]) if tail else -30.0)

    def fun_jac(p: NDArray[np.float64], want_jac: bool
                ) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        a, b, lr, c, lf = unpack(p)
        tr, tf = math.exp(lr), math.exp(lf)
        x = a + b * kfl
        y = x + c
        u = nfl - x
        rise = (u >= 0.0) & (nfl < y)
        er = np.exp(-np.maximum(u, 0.0) / tr)
        m = np.where(rise, 1.0 - er, 0.0)
        fall = nfl >= y
        if tail:
            g = np.exp(-np.maximum(nfl - y, 0.0) / tf)
            lev = -math.expm1(-c / tr)
            m = np.where(fall, lev * g, m)
        r_v = (ffl - m) / sig_f
        xk = a + b * d.kf
        yk = xk + c
        hr_hi, hr_lo = d.e - tr * lnf, d.e - 1.0 - tr * lnf
        tfl = tf if tail else 0.0
        hf_hi, hf_lo = d.fs - tfl * lnf, d.fs - 1.0 - tfl * lnf
        r_hr = (np.maximum(xk - hr_hi, 0.0) + np.maximum(hr_lo - xk, 0.0)) / sig_h
        r_hf = (np.maximum(yk - hf_hi, 0.0) + np.maximum(hf_lo - yk, 0.0)) / sig_h
        pri = [(lr - ltp) / tau_sigma_ln, (c - width_s * bw) / (width_sigma_s * bw)]
        if tail:
            pri.append((lf - ltp) / tau_sigma_ln)
        r = np.concatenate([r_v, r_hr, r_hf, pri])
        if not want_jac:
            return r, None
        nv, nk = r_v.size, d.kf.size
        jac = np.zeros((r.size, npar))
        # voltage rows: dr = -dm / sig_f
        dm_dx = np.where(rise, -er / tr, 0.0)
        dm_dlr = np.where(rise, -er * np.maximum(u, 0.0) / tr, 0.0)
        dm_dc = np.zeros_like(m)
        if tail:
            dm_dx = np.where(fall, lev * g / tf, dm_dx)
            dm_dc = np.where(fall, math.exp(-c / tr) / tr * g + lev * g / tf, 0.0)
            dm_dlr = np.where(fall, -math.exp(-c / tr) * (c / tr) * g, dm_dlr)
            jac[:nv, 4] = -np.where(fall, lev * g * np.maximum(nfl - y, 0.0) / tf, 0.0) / sig_f
        jac[:nv, 0] = -dm_dx / sig_f
        jac[:nv, 1] = -dm_dx * kfl / sig_f
        jac[:nv, 2] = -dm_dlr / sig_f
        jac[:nv, 3] = -dm_dc / sig_f
        # hinge rows
        sr = ((xk > hr_hi).astype(float) - (xk < hr_lo).astype(float)) / sig_h
        jac[nv:nv + nk, 0] = sr
        jac[nv:nv + nk, 1] = sr * d.kf
        jac[nv:nv + nk, 2] = sr * tr * lnf
        sf = ((yk > hf_hi).astype(float) - (yk < hf_lo).astype(float)) / sig_h
        o = nv + nk
        jac[o:o + nk, 0] = sf
        jac[o:o + nk, 1] = sf * d.kf
        jac[o:o + nk, 3] = sf
        if tail:
            jac[o:o + nk, 4] = sf * tf * lnf
        o += nk
        jac[o, 2] = 1.0 / tau_sigma_ln
        jac[o + 1, 3] = 1.0 / (width_sigma_s * bw)
        if tail:
            jac[o + 2, 4] = 1.0 / tau_sigma_ln
        return r, jac

    lo_b = [-np.inf, 0.5 * b0, math.log(1e-3), 0.2 * width_s * b0]
    hi_b = [np.inf, 2.0 * b0, math.log(3.0), 5.0 * width_s * b0]
    if tail:
        lo_b.append(math.log(1e-3))
        hi_b.append(math.log(75.0))
    # start: every edge from its most informative sample (rise, else tail, else the middle of
    # the intersection of its rise and fall brackets), then a weighted line
    nk = d.kf.size
    ar = np.arange(nk)
    c0 = width_s * b0
    fr_e = d.f[ar, 1]  # rise sample (column 1 = e)
    ff_s = d.f[ar, np.clip((d.fs - d.e + 1).astype(np.int64), 0, d.f.shape[1] - 1)]
    on_r = (fr_e > d.floor) & (fr_e < 1.0 - d.floor)
    on_f = (ff_s > d.floor) & (ff_s < 1.0 - d.floor) & tail

    def start_line(tau_s: float) -> tuple[float, float]:
        """Line through every edge's most informative position, for an assumed tau."""
        lo_x = np.maximum(d.e - 1.0, d.fs - 1.0 - c0)
        hi_x = np.minimum(d.e - tau_s * math.log(1.0 / d.floor),
                          d.fs - c0 - (tau_s * math.log(1.0 / d.floor) if tail else 0.0))
        ok = lo_x < hi_x
        x_i = np.where(ok, 0.5 * (lo_x + hi_x), d.e - 0.5)
        w_i = np.where(ok, 1.0 / np.maximum(hi_x - lo_x, 0.05) ** 2, 1.0)
        x_r = d.e + tau_s * np.log1p(-np.clip(fr_e, 0.0, 1.0 - d.floor))
        x_f = d.fs + tau_s * np.log(np.clip(ff_s, d.floor, 1.0)) - c0
        x_i = np.where(on_f, x_f, x_i)
        x_i = np.where(on_r, x_r, x_i)
        w_i = np.where(on_r | on_f, 1e4, w_i)
        if nk < 2:
            return a0, b0
        bb, aa = (float(q) for q in np.polyfit(d.kf, x_i, 1, w=np.sqrt(w_i)))
        return aa, bb

    best = None
    # starts at the prior's tau and a factor 3 either way, each with its own start line
    tries = [tau_prior] + ([0.3 * tau_prior, 3.0 * tau_prior] if tau_sigma_ln >= 1e-3 else [])
    for tau_try in tries:
        a_s, b_s = start_line(tau_try)
        for tf_try in [tau_try]:
            p_list = [a_s, b_s, math.log(tau_try), width_s * b_s] + (
                [math.log(tf_try)] if tail else [])
            p_init = np.clip(np.array(p_list), np.array(lo_b) + 1e-9, np.array(hi_b) - 1e-9)
            sol = least_squares(
                lambda p: fun_jac(p, False)[0], p_init, jac=lambda p: fun_jac(p, True)[1],
                bounds=(lo_b, hi_b), x_scale=np.array([0.1, 1e-4, 0.1, 0.1] + [0.1] * tail),
                method="trf", ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=300,
            )
            if best is None or sol.cost < best.cost:
                best = sol
    assert best is not None
    p_map = best.x
    r_map, jac_map = fun_jac(p_map, True)
    assert jac_map is not None
    nv = ffl.size
    # Laplace: the voltage rows of samples that read an intermediate level, and the priors. An
    # active hinge is a one-sided wall, not curvature; so is a sample that reads fully low or
    # high: the model turns on at the sample's own time, and a MAP with an edge exactly at a
    # sample would take that kink's slope for a sharp peak (a wall of the feasible region, not
    # its centre: 10 ms off at 25 Hz with a 20 us sigma, no sample ever on a rise or fall)
    on_level = (ffl > d.floor) & (ffl < 1.0 - d.floor)
    rows = np.r_[np.flatnonzero(on_level), np.arange(nv + 2 * nk, r_map.size)]
    jj = jac_map[rows]
    k_span = max(float(d.kf[-1] - d.kf[0]), 1.0)
    reg = np.zeros(npar)
    reg[0], reg[1] = 1.0 / 0.3**2, 1.0 / (0.6 / k_span) ** 2  # weak: about the bracket sizes
    h = jj.T @ jj + np.diag(reg)
    cov = np.linalg.inv(h)
    a, b = float(p_map[0]), float(p_map[1])

    def s0_b_sigma(cv: NDArray[np.float64], a_: float, b_: float) -> tuple[float, float]:
        g = np.zeros(npar)
        g[0], g[1] = -1.0 / b_, a_ / b_**2  # d(kc - a/b)
        return (float(math.sqrt(max(float(g @ cv @ g), 0.0))),
                float(math.sqrt(max(float(cv[1, 1]), 0.0))))

    s0_sig, b_sig = s0_b_sigma(np.asarray(cov, dtype=np.float64), a, b)
    if s0_sig < 1e-4 and b_sig < 0.3e-6 * b:
        tf_out = math.exp(p_map[4]) if tail else 0.0
        return _FitResult(a, b, math.exp(p_map[2]), float(p_map[3]), tf_out, s0_sig, b_sig, 0.0)

    # --- adaptive importance sampling on the informative pulses -------------------------------
    analog = on_r | ((ff_s > d.floor) & (ff_s < 1.0 - d.floor))
    sel = set(np.flatnonzero(analog).tolist())
    for vals in (d.e, d.fs):
        sel.update(_hull(d.kf, vals, True))
        sel.update(_hull(d.kf, vals, False))
    idx = np.array(sorted(sel), dtype=np.int64)
    n_s, f_s, w_s = (np.ascontiguousarray(q[idx]) for q in (d.n, d.f, d.w))
    k_s = np.ascontiguousarray(d.kf[idx])
    rng = np.random.default_rng(20240501)

    # sampled in tau (not ln tau): the ridge of a single analog window (phase proportional to
    # tau) is then a straight line, which a Gaussian proposal follows
    def logp(th_lin: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.full(th_lin.shape[0], -np.inf)
        pos = th_lin[:, 2] > 0.0
        if tail:
            pos &= th_lin[:, 4] > 0.0
        th5 = np.ones((th_lin.shape[0], 5))
        th5[:, :npar] = th_lin
        th5[:, 2] = np.where(pos, th5[:, 2], 1.0)
        th5[:, 4] = np.where(pos, th5[:, 4], 1.0)
        chi = _chi2_draws(th5, k_s, n_s, f_s, w_s, tail) / sig_f**2
        lr_d = np.log(th5[:, 2])
        pri = ((lr_d - ltp) / tau_sigma_ln) ** 2 + 2.0 * lr_d  # log-normal density in tau
        pri += ((th5[:, 3] - width_s * bw) / (width_sigma_s * bw)) ** 2
        if tail:
            lf_d = np.log(th5[:, 4])
            pri += ((lf_d - ltp) / tau_sigma_ln) ** 2 + 2.0 * lf_d
        out[pos] = -0.5 * (chi + pri)[pos]
        # parameter bounds of the fit
        th_log = th5[:, :npar].copy()
        th_log[:, 2] = np.log(th5[:, 2])
        if tail:
            th_log[:, 4] = np.log(th5[:, 4])
        bad = np.zeros(th_lin.shape[0], dtype=bool)
        for j in range(npar):
            bad |= (th_log[:, j] < lo_b[j]) | (th_log[:, j] > hi_b[j])
        out[bad | ~pos] = -np.inf
        return out

    lin = np.ones(npar)
    lin[2] = math.exp(p_map[2])
    if tail:
        lin[4] = math.exp(p_map[4])
    mu_lin = p_map.astype(np.float64).copy()
    mu_lin[2] = lin[2]
    if tail:
        mu_lin[4] = lin[4]
    cov_lin = cov * np.outer(lin, lin)
    mu, sc = mu_lin, cov_lin * 4.0
    wts = np.zeros(0)
    th = np.zeros((0, npar))
    ess = 0.0
    for _ in range(4):
        try:
            chol = np.linalg.cholesky(sc)
        except np.linalg.LinAlgError:
            break
        z = rng.standard_normal((n_draws, npar))
        th_new = mu + z @ chol.T
        lw = logp(th_new) + 0.5 * np.sum(z * z, axis=1)
        if not np.any(np.isfinite(lw)):
            break
        lw -= np.max(lw)
        w_new = np.exp(lw)
        w_new /= w_new.sum()
        ess_new = float(1.0 / np.sum(w_new**2))
        if ess_new < 5.0 and ess > 0.0:
            break
        th, wts, ess = th_new, w_new, ess_new
        mu = wts @ th
        dev = th - mu
        sc = (dev * wts[:, None]).T @ dev * 1.5**2 + np.diag(np.diag(cov_lin)) * 1e-6
    if ess < 20.0:  # sampling failed: the MAP and its Laplace spread
        tf_out = math.exp(p_map[4]) if tail else 0.0
        return _FitResult(a, b, math.exp(p_map[2]), float(p_map[3]), tf_out, s0_sig, b_sig, 0.0)
    s0 = kc - th[:, 0] / th[:, 1]
    s0_m = float(wts @ s0)
    b_m = float(wts @ th[:, 1])
    s0_sd = float(math.sqrt(max(float(wts @ (s0 - s0_m) ** 2), 0.0)))
    b_sd = float(math.sqrt(max(float(wts @ (th[:, 1] - b_m) ** 2), 0.0)))
    # the data and priors alone (no bracket, no regularisation) shape a peak when their Laplace
    # spread of t0 is not much wider than the posterior's: then the peak (MAP) is the estimate;
    # else the brackets cut out a flat region and its centre (posterior mean) is
    h0 = jj.T @ jj + np.diag(reg * 1e-6)
    s0_free, _ = s0_b_sigma(np.asarray(np.linalg.inv(h0), dtype=np.float64), a, b)
    if s0_free < 2.0 * s0_sd:
        tf_out = math.exp(p_map[4]) if tail else 0.0
        return _FitResult(a, b, math.exp(p_map[2]), float(p_map[3]), tf_out, s0_sd, b_sd, ess)
    a_m = b_m * (kc - s0_m)
    tau_m = float(wts @ th[:, 2])
    c_m = float(wts @ th[:, 3])
    tf_m = float(wts @ th[:, 4]) if tail else 0.0
    return _FitResult(a_m, b_m, tau_m, c_m, tf_m, s0_sd, b_sd, ess)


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
    rise_tau_prior_s: float = RISE_TAU_PRIOR_S,
    rise_tau_prior_sigma_ln: float = 0.3,
    pps_width_sigma_s: float = 0.5e-3,
    file: str | None = None,
) -> ClockSync:
    """Fit DAQ sample index -> GPS time from the PPS/marker channel (paper section II).

    ``sample_rate_hz`` is the nominal rate; the true rate is fitted. ``marker_utc`` is the UTC
    second the operator read when starting the marker (fractions are dropped). ``file`` names
    the DAQ file in error messages.

    The analog rise of the edges is modelled as first order with time constant tau, fitted
    with a log-normal prior (``rise_tau_prior_s``, sigma of ln tau ``rise_tau_prior_sigma_ln``)
    or fixed to ``rise_tau_s`` when the hardware's value is known. See ``_edge_fit`` for why a
    prior is needed when the edge phase wraps only once over the run.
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
        if rise_tau_s is not None:
            tau_p, sig_ln = float(rise_tau_s) * nominal, 1e-6
        else:
            tau_p, sig_ln = float(rise_tau_prior_s) * nominal, float(rise_tau_prior_sigma_ln)
        # start from the edges the prior's rise time gives (saturated edges: the middle of
        # their interval)
        p_prior = detect_pulses(v, high_V=high_V, rise_tau_samples=tau_p)
        b0, a0 = np.polyfit(kf, p_prior.rise_idx[pps_j], 1)
        # the fall has an analog tail when first-low samples read intermediate levels
        ffr = p0.fall_fraction[pps_j]
        tail = int(np.count_nonzero((ffr > floor) & (ffr < 1.0 - floor))) >= 2
        frac_all = (v - p0.low_V) / (p0.high_V - p0.low_V)
        data = _pulse_data(frac_all, kf, p0.rise_sample[pps_j], p0.fall_sample[pps_j],
                           noise_frac, floor)
        fit = _pulse_fit(data, float(a0), float(b0), kc, tail, tau_p, sig_ln,
                         float(pps_duration_s), float(pps_width_sigma_s))
        a, b, tau_s = fit.a, fit.b, fit.tau_r
        edge_model = "first-order"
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
        t0_sig, ppm_sig = fit.s0_sigma, fit.b_sigma / nominal * 1e6
    else:  # mid-level edges: least-squares spread of the line
        _, cv = np.polyfit(kf, p0.rise_idx[pps_j], 1, cov=True)
        t0_sig = math.sqrt(max(cv[1, 1], 0.0) + (a / b) ** 2 * max(cv[0, 0], 0.0)) / b
        ppm_sig = math.sqrt(max(cv[0, 0], 0.0)) / nominal * 1e6
    if edge_model == "first-order":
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
            pulses, int(j), a + b * (slot - kc), tau_s, noise_frac)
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
    )
