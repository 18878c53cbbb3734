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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from fusion.errors import ProcessingError
from fusion.timebase import gps_minus_utc_s, t_gps_s_to_week_sow, utc_to_t_gps_s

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
    if high_V is None:
        # re-estimate the high level on the plateau only (drop edge samples)
        plateau = above[np.abs(above - high) < 0.1 * (high - low)]
        if plateau.size:
            high = float(np.median(plateau))
    return low, high, max(noise, 1e-6)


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

    @property
    def timing_note(self) -> str | None:
        """A warning when the PPS edges hold little sub-sample information."""
        if self.edge_model == "first-order" and self.n_edges_on_rise == 0:
            return ("no PPS edge sample fell on the analog rise: the edge phase is known only "
                    "to an interval, time errors up to about half a sample are possible")
        if self.edge_model == "first-order" and self.n_phase_wraps < 2:
            return ("the PPS edge phase wrapped fewer than twice over the run: the clock rate "
                    "rests on the assumed rise time of the edges")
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


def _edge_fit(
    k: NDArray[np.float64],
    e: NDArray[np.float64],
    n_s: NDArray[np.float64],
    j_s: NDArray[np.int64],
    f_s: NDArray[np.float64],
    floor: float,
    noise_frac: float,
    a0: float,
    b0: float,
    tau_prior: float,
    tau_prior_sigma_ln: float,
) -> tuple[float, float, float, float]:
    """Least squares of the PPS edge line x_k = a + b k (sample units) on the raw samples.

    Every sample n near edge j (``n_s``, edge ``j_s``, fraction of the step ``f_s``) is compared
    with the first-order rise f = 1 - exp(-(n - x_j) / tau) (0 before the edge) in voltage,
    where the noise is known and does not depend on the parameters; no sample is selected by
    its value (that would bias the fit near saturation). Hinges keep each edge between its
    edge sample ``e`` (the first one above the noise floor) and the sample before, which gives
    the optimiser a gradient where the model is flat. Returns (a, b, tau, cost).

    tau (in samples) carries a log-normal prior (``tau_prior``, ``tau_prior_sigma_ln``): while
    the edge phase does not wrap more than once over the run, the data fit a whole family
    (tau * c, phase * c, clock ppm * c) equally well because the rise shape scales with tau, and
    only the hardware's rise time picks one member. With two or more wraps the data decide.
    """
    sig_f = max(noise_frac, 1e-4)
    sig_hinge = 1e-3  # samples
    lnf = -math.log1p(-floor)

    def resid(p: NDArray[np.float64]) -> NDArray[np.float64]:
        a, b, ltau = p
        tau = math.exp(ltau)
        x = a + b * k
        dt = np.maximum(n_s - x[j_s], 0.0)
        r_v = (f_s + np.expm1(-dt / tau)) / sig_f
        hi = e - tau * lnf  # f(e) > floor
        lo = e - 1.0 - tau * lnf  # f(e - 1) <= floor
        r_h = (np.maximum(x - hi, 0.0) + np.maximum(lo - x, 0.0)) / sig_hinge
        r_prior = (ltau - math.log(tau_prior)) / tau_prior_sigma_ln
        return np.concatenate([r_v, r_h, [r_prior]])

    best: tuple[float, float, float, float] | None = None
    tries = [tau_prior]
    if tau_prior_sigma_ln >= 1e-3:
        tries += [0.3 * tau_prior, 3.0 * tau_prior]
    for tau_try in tries:
        sol = least_squares(
            resid,
            np.array([a0, b0, math.log(tau_try)]),
            bounds=([-np.inf, 0.5 * b0, math.log(1e-4)], [np.inf, 2.0 * b0, math.log(3.0)]),
            x_scale=np.array([0.1, 1e-4, 0.1]),
            method="trf",
            ftol=1e-14,
            xtol=1e-14,
            gtol=1e-14,
            max_nfev=2000,
        )
        cand = (float(sol.x[0]), float(sol.x[1]), float(math.exp(sol.x[2])), float(sol.cost))
        if best is None or cand[3] < best[3]:
            best = cand
    assert best is not None
    return best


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
    if rise_tau_s is None or rise_tau_s > 0:
        if rise_tau_s is not None:
            tau_p, sig_ln = float(rise_tau_s) * nominal, 1e-6
        else:
            tau_p, sig_ln = float(rise_tau_prior_s) * nominal, float(rise_tau_prior_sigma_ln)
        # start from the edges the prior's rise time gives (saturated edges: the middle of
        # their interval)
        p_prior = detect_pulses(v, high_V=high_V, rise_tau_samples=tau_p)
        b0, a0 = np.polyfit(kf, p_prior.rise_idx[pps_j], 1)
        # the samples around each edge: from the one before the edge sample to the one after,
        # never past the pulse's fall
        frac_all = (v - p0.low_V) / (p0.high_V - p0.low_V)
        n_list, j_list = [], []
        for jj, pj in enumerate(pps_j):
            last = int(p0.fall_sample[pj]) - 1
            for nn in range(int(e[jj]) - 1, int(e[jj]) + 2):
                if 0 <= nn <= last:
                    n_list.append(nn)
                    j_list.append(jj)
        n_s = np.asarray(n_list, dtype=np.int64)
        a, b, tau_s, _ = _edge_fit(kf, e, n_s.astype(np.float64), np.asarray(j_list),
                                   frac_all[n_s], floor, noise_frac, a0, b0, tau_p, sig_ln)
        edge_model = "first-order"
    # how often the edge phase against the sample grid wraps over the run: with two or more
    # wraps the data fix the rise time and the clock rate
    phi0 = float((a + b * kf[0]) % 1.0)
    sweep = (b - nominal) * float(kf[-1] - kf[0])
    n_wraps = abs(math.floor(phi0 + sweep) - math.floor(phi0))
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
    )
