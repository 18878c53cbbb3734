"""Errors of a solution against a reference (truth or the carrier-phase DGPS)."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def wrap_pi(a: npt.ArrayLike) -> FloatArray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def _stats(e: FloatArray) -> dict[str, float | None]:
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {"rms": None, "p95": None, "max": None}
    return {
        "rms": float(np.sqrt(np.mean(e**2))),
        "p95": float(np.percentile(e, 95)),
        "max": float(np.max(e)),
    }


def error_metrics(
    *,
    fused: FloatArray,
    ins: FloatArray,
    ref: FloatArray,
    ref_psi: FloatArray,
    mask: npt.NDArray[np.bool_],
    t_gps_s: FloatArray,
    outages: list[tuple[float, float]],
) -> dict[str, Any]:
    """RMS / 95 % / max horizontal error, heading and velocity RMS, errors in outages.

    ``fused``/``ins`` are (n,5) [north, east, v_north, v_east, psi]; ``ref`` is (n,4) and
    ``ref_psi`` (n,); ``mask`` selects the samples scored (e.g. while driving).
    """
    e_h = np.hypot(fused[:, 0] - ref[:, 0], fused[:, 1] - ref[:, 1])
    e_ins = np.hypot(ins[:, 0] - ref[:, 0], ins[:, 1] - ref[:, 1])
    e_psi = np.degrees(np.abs(wrap_pi(fused[:, 4] - ref_psi)))
    e_v = np.hypot(fused[:, 2] - ref[:, 2], fused[:, 3] - ref[:, 3])
    m = mask & np.isfinite(e_h)
    h = _stats(e_h[m])
    out: dict[str, Any] = {
        "horizontal_rms_m": h["rms"],
        "horizontal_p95_m": h["p95"],
        "horizontal_max_m": h["max"],
        "heading_rms_deg": _stats(e_psi[m])["rms"],
        "velocity_rms_m_s": _stats(e_v[m])["rms"],
        "ins_horizontal_rms_m": _stats(e_ins[m])["rms"],
        "ins_horizontal_max_m": _stats(e_ins[m])["max"],
        "n_scored": int(np.count_nonzero(m)),
    }
    outs = []
    for a, b in outages:
        w = (t_gps_s >= a) & (t_gps_s <= b) & np.isfinite(e_h)
        if not np.any(w):
            outs.append({"start_t_gps_s": a, "end_t_gps_s": b, "max_error_m": None,
                         "end_error_m": None})
            continue
        last = int(np.flatnonzero(w)[-1])
        outs.append({
            "start_t_gps_s": a,
            "end_t_gps_s": b,
            "duration_s": b - a,
            "max_error_m": float(np.max(e_h[w])),
            "end_error_m": float(e_h[last]),
            "ins_end_error_m": float(e_ins[last]),
        })
    out["outages"] = outs
    return out


def chi2_ppf(q: float, dof: FloatArray) -> FloatArray:
    """Chi-square quantile, 2 P^-1(dof/2, q) with P the regularised lower incomplete gamma.

    What scipy.stats.chi2.ppf computes (its ``_ppf``), without importing scipy.stats (about
    0.6 s of a CLI run; scipy.special is loaded by scipy.optimize anyway).
    """
    from scipy.special import gammaincinv

    return np.asarray(2.0 * gammaincinv(np.asarray(dof, dtype=np.float64) / 2.0, q))


def nis_diagnostics(nis: FloatArray, dof: FloatArray) -> dict[str, Any]:
    """NIS against its chi-square distribution: mean/dof and the fraction outside 95 % bounds."""
    ok = np.isfinite(nis) & (dof > 0)
    if not np.any(ok):
        return {"n": 0}
    v, d = nis[ok], dof[ok]
    lo, hi = chi2_ppf(0.025, d), chi2_ppf(0.975, d)
    return {
        "n": int(v.size),
        "mean_nis": float(np.mean(v)),
        "mean_dof": float(np.mean(d)),
        "mean_nis_over_dof": float(np.mean(v) / np.mean(d)),
        "fraction_outside_95": float(np.mean((v < lo) | (v > hi))),
        "expected_fraction_outside": 0.05,
    }


def whiteness(normalised: FloatArray, max_lag: int = 5) -> dict[str, Any]:
    """Autocorrelation of a normalised innovation sequence at lags 1..max_lag.

    A white sequence has |r_k| < 1.96 / sqrt(N) for 95 % of the lags.
    """
    x = normalised[np.isfinite(normalised)]
    n = x.size
    if n < max_lag + 3:
        return {"n": int(n)}
    x = x - x.mean()
    den = float(np.dot(x, x)) or 1.0
    r = [float(np.dot(x[:-k], x[k:]) / den) for k in range(1, max_lag + 1)]
    bound = 1.96 / np.sqrt(n)
    return {
        "n": int(n),
        "autocorrelation": r,
        "bound_95": float(bound),
        "white": bool(np.mean(np.abs(r) < bound) >= 0.8),
    }


def sigma_honesty(err: FloatArray, sd: FloatArray, mask: npt.NDArray[np.bool_]) -> dict[str, Any]:
    """Fraction of samples whose error lies within 1, 2, 3 of the filter's own sigma.

    ``err`` and ``sd`` are (n, k) per component (north, east); a Gaussian and honest filter
    gives 68.3 %, 95.4 %, 99.7 %.
    """
    m = mask[:, None] & np.isfinite(err) & np.isfinite(sd) & (sd > 0)
    z = np.abs(err[m] / sd[m])
    if z.size == 0:
        return {"n": 0}
    return {
        "n": int(z.size),
        "within_1_sigma": float(np.mean(z <= 1.0)),
        "within_2_sigma": float(np.mean(z <= 2.0)),
        "within_3_sigma": float(np.mean(z <= 3.0)),
        "expected": [0.683, 0.954, 0.997],
        "nees_position_mean": float(np.mean(np.sum(np.where(m, (err / sd) ** 2, 0.0), axis=1)
                                            [np.all(m, axis=1)])) if np.any(np.all(m, axis=1))
        else None,
    }


def coverage(
    *,
    t_gps_s: FloatArray,
    scored: npt.NDArray[np.bool_],
    unscored_candidates: npt.NDArray[np.bool_],
    ref_kind: str,
    epoch_t_gps_s: FloatArray | None = None,
    epoch_fixed: npt.NDArray[np.bool_] | None = None,
) -> dict[str, Any]:
    """What a score covers: the samples (and reference epochs) scored and the time not scored.

    ``scored`` marks the IMU samples scored (reference present, moving, after the filter
    start); ``unscored_candidates`` the samples that would be scored if there were a
    reference there (moving by the estimate, after the filter start). Without truth the
    reference is the carrier-phase solution (``epoch_t_gps_s`` with ``epoch_fixed``): a
    sample without reference lies in a gap of that solution ("outages") or among its float
    epochs ("float_epochs"). Returns {"reference", "scored_samples", "scored_s",
    "scored_epochs", "unscored_s": {...}}.
    """
    dt = np.empty(t_gps_s.size)
    if t_gps_s.size > 1:
        dt[:-1] = np.diff(t_gps_s)
        dt[-1] = dt[-2]
    else:
        dt[:] = 0.0
    missing = unscored_candidates & ~scored
    out: dict[str, Any] = {
        "reference": {"truth": "truth at every IMU sample",
                      "carrier_phase": "carrier_phase fixed epochs",
                      "none": "none"}.get(ref_kind, ref_kind),
        "scored_samples": int(np.count_nonzero(scored)),
        "scored_s": float(np.sum(dt[scored])),
    }
    if ref_kind == "truth" or epoch_t_gps_s is None or epoch_t_gps_s.size == 0:
        out["scored_epochs"] = None
        out["unscored_s"] = {"no_reference": float(np.sum(dt[missing]))}
        return out
    fixed = (np.ones(epoch_t_gps_s.size, bool) if epoch_fixed is None
             else np.asarray(epoch_fixed, bool))
    # the reference epochs inside the scored samples
    k = np.clip(np.searchsorted(t_gps_s, epoch_t_gps_s), 0, t_gps_s.size - 1)
    inside = (epoch_t_gps_s >= t_gps_s[0]) & (epoch_t_gps_s <= t_gps_s[-1])
    out["scored_epochs"] = int(np.count_nonzero(fixed & inside & scored[k]))
    # each sample without reference: nearest epoch within 0.75 of the epoch step?
    step = float(np.median(np.diff(epoch_t_gps_s))) if epoch_t_gps_s.size > 1 else 1.0
    t_m = t_gps_s[missing]
    j = np.clip(np.searchsorted(epoch_t_gps_s, t_m), 1, max(epoch_t_gps_s.size - 1, 1))
    if epoch_t_gps_s.size > 1:
        prev, nxt = epoch_t_gps_s[j - 1], epoch_t_gps_s[j]
        near = np.where(np.abs(t_m - prev) <= np.abs(nxt - t_m), j - 1, j)
    else:
        near = np.zeros(t_m.size, np.int64)
    has_epoch = np.abs(epoch_t_gps_s[near] - t_m) <= 0.75 * step
    is_float = has_epoch & ~fixed[near]
    dt_m = dt[missing]
    out["unscored_s"] = {
        "outages": float(np.sum(dt_m[~has_epoch])),
        "float_epochs": float(np.sum(dt_m[is_float])),
    }
    short = float(np.sum(dt_m[has_epoch & fixed[near]]))
    if short > 0.0:  # beside fixed epochs, but at a segment end (or too few in a row)
        out["unscored_s"]["segment_ends"] = short
    return out
