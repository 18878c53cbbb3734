"""Checks a solution can make of itself without truth: is it better than the GNSS alone, and do
the recording's own figures look like the settings it was processed with?

GNSS-only baselines at the withheld epochs (fixed carrier-phase epochs the filter did not use,
after the filter start):

* smoothed results against straight-line interpolation between the used fixes (what a user
  gets from the thinned GNSS with no IMU at all, after the fact);
* forward (causal) results, and every result inside outages, against constant-velocity
  extrapolation from the last used fix (its velocity column, else the difference of the last
  two used fixes): what a real-time user gets without the IMU.

A fused track worse than its baseline is a warning: the IMU made it worse.

Recording checks (from the preprocessing report): the rest phase's specific-force norm against
1 g (units, scale), roll/pitch at rest and over the run beyond a plausible mounting (a wrong
mounting rotation), the mounting check's residual yaw far from zero, a time offset at the edge
of its search range (or not estimated).

Every warning is ``{"code", "message", "value", "limit"}`` (numbers in the unit the code
names; ``value`` null where there is none); nothing non-finite is written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.gnss.track import GpsTrack

FloatArray = npt.NDArray[np.float64]

__all__ = ["LIMITS", "gnss_baselines", "recording_checks", "self_checks"]

#: thresholds of the warnings
LIMITS: dict[str, float] = {
    "rest_specific_force_norm_g": 0.03,  # |norm - 1| at rest, g (MEMS scale errors ~1 %)
    "rest_tilt_deg": 20.0,  # |roll|, |pitch| at rest after the declared mounting
    "attitude_max_deg": 45.0,  # |roll|, |pitch| anywhere in the run
    "mounting_residual_yaw_deg": 5.0,  # the mounting check's residual yaw
    "time_offset_edge_fraction": 0.95,  # |offset| beyond this share of the search range
    "imu_over_gnss_ratio": 1.0,  # fused RMS over the GNSS-only baseline's
}


def _f(x: Any) -> float | None:
    """A finite float or None (JSON-safe)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _warn(code: str, message: str, value: Any, limit: Any) -> dict[str, Any]:
    return {"code": code, "message": message, "value": _f(value), "limit": _f(limit)}


def _rms(e: FloatArray) -> float | None:
    return _f(np.sqrt(np.mean(e**2))) if e.size else None


def _interp_baseline(used: GpsTrack, k_used: npt.NDArray[np.int64], t: FloatArray
                     ) -> FloatArray:
    tu = used.t_gps_s[k_used]
    return np.column_stack([np.interp(t, tu, used.p_ned_m[k_used, j]) for j in (0, 1)])


def _cv_baseline(used: GpsTrack, k_used: npt.NDArray[np.int64], t: FloatArray) -> FloatArray:
    """Constant-velocity extrapolation from the last used fix at or before each time."""
    tu = used.t_gps_s[k_used]
    pu = used.p_ned_m[k_used, :2]
    j = np.clip(np.searchsorted(tu, t, side="right") - 1, 0, tu.size - 1)
    if used.v_ned_m_s is not None:
        v = used.v_ned_m_s[k_used, :2].copy()
    else:
        v = np.full((tu.size, 2), np.nan)
    diff = np.zeros((tu.size, 2))
    if tu.size > 1:
        diff[1:] = (pu[1:] - pu[:-1]) / (tu[1:] - tu[:-1])[:, None]
        diff[0] = diff[1]
    v = np.where(np.isfinite(v), v, diff)
    return pu[j] + v[j] * (t - tu[j])[:, None]


def gnss_baselines(
    ref: GpsTrack, used: GpsTrack, k_used: npt.NDArray[np.int64], t_imu_s: FloatArray,
    series: dict[str, FloatArray], start_t_gps_s: float,
    outages_t_gps_s: Sequence[tuple[float, float]] = (),
) -> dict[str, Any]:
    """The fused (and forward) track against the GNSS-only baselines at the withheld epochs.

    ``ref``: the fixed reference track (carrier phase); ``used``/``k_used``: the aiding track
    and the epochs the filter used; ``series``: solve's series (``fused_*``, ``forward_*``).
    Returns {"smoothed"|"forward"|"outages": {"rms_m", "baseline_rms_m", "baseline",
    "n_epochs", "ratio"}} for what applies.
    """
    k_used = np.asarray(k_used, np.int64)
    out: dict[str, Any] = {}
    if k_used.size < 2:
        return out
    tu = used.t_gps_s[k_used]
    t = ref.t_gps_s
    m = ((ref.q == 1) & np.isfinite(ref.p_ned_m[:, 0]) & ~np.isin(t, tu)
         & (t > start_t_gps_s) & (t <= t_imu_s[-1]) & (t > tu[0]))
    smoothed = "forward_north_m" in series
    fwd_key = "forward" if smoothed else "fused"

    def score(mask: npt.NDArray[np.bool_], key: str, baseline: str) -> dict[str, Any] | None:
        if not np.any(mask):
            return None
        tm = t[mask]
        p = ref.p_ned_m[mask, :2]
        est = np.column_stack([np.interp(tm, t_imu_s, series[f"{key}_north_m"]),
                               np.interp(tm, t_imu_s, series[f"{key}_east_m"])])
        base = (_interp_baseline(used, k_used, tm) if baseline == "interpolation"
                else _cv_baseline(used, k_used, tm))
        e, eb = np.hypot(*(est - p).T), np.hypot(*(base - p).T)
        rms, rms_b = _rms(e), _rms(eb)
        return {"rms_m": rms, "baseline_rms_m": rms_b, "n_epochs": int(e.size),
                "baseline": ("straight-line interpolation between the used fixes"
                             if baseline == "interpolation" else
                             "constant-velocity extrapolation from the last used fix"),
                "ratio": _f(rms / rms_b) if rms is not None and rms_b else None}

    if smoothed:
        inside = m & (t < tu[-1])
        r = score(inside, "fused", "interpolation")
        if r is not None:
            out["smoothed"] = r
    r = score(m, fwd_key, "extrapolation")
    if r is not None:
        out["forward"] = r
    if outages_t_gps_s:
        in_out = np.zeros(t.size, bool)
        for a, b in outages_t_gps_s:
            in_out |= (t > a) & (t < b)
        r = score(m & in_out, fwd_key, "extrapolation")
        if r is not None:
            out["outages"] = r
    return out


def _baseline_warnings(b: dict[str, Any]) -> list[dict[str, Any]]:
    lim = LIMITS["imu_over_gnss_ratio"]
    what = {"smoothed": ("imu_worse_than_gnss_interpolation", "the smoothed track"),
            "forward": ("imu_worse_than_gnss_extrapolation", "the forward (causal) track"),
            "outages": ("imu_worse_in_outages", "the forward track inside the GNSS outages")}
    out = []
    for key, (code, name) in what.items():
        r = b.get(key)
        if not r or r.get("ratio") is None or r["ratio"] <= lim:
            continue
        out.append(_warn(code, f"{name} is worse than the GNSS alone at the withheld epochs: "
                               f"{r['rms_m']:.3f} m RMS against {r['baseline_rms_m']:.3f} m by "
                               f"{r['baseline']} (ratio {r['ratio']:.2f}): the IMU makes it "
                               "worse", r["ratio"], lim))
    return out


def recording_checks(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Warnings from a preprocessing report (IMU logs: calibration, mounting check, time
    offset; a DAQ run's report has fewer of these figures and gets fewer checks)."""
    out: list[dict[str, Any]] = []
    cal = report.get("calibration") or {}
    norm = _f(cal.get("rest_specific_force_norm_g"))
    lim = LIMITS["rest_specific_force_norm_g"]
    if norm is not None and abs(norm - 1.0) > lim:
        out.append(_warn("rest_specific_force_norm",
                         f"the specific force at rest is {norm:.3f} g, not 1 g (limit +-{lim:g}): "
                         "check acc_unit and the accelerometer scale", norm, 1.0 + lim))
    tilt = cal.get("rest_tilt_deg") or {}
    lim = LIMITS["rest_tilt_deg"]
    for axis in ("roll", "pitch"):
        v = _f(tilt.get(axis))
        if v is not None and abs(v) > lim:
            out.append(_warn(f"rest_{axis}", f"{axis} at rest is {v:.1f} deg after the declared "
                             f"mounting (limit {lim:g} deg): is mounting_rpy_deg right?", v, lim))
    pc = cal.get("pitch_compensation") or {}
    lim = LIMITS["attitude_max_deg"]
    for axis in ("roll", "pitch"):
        v = _f(pc.get(f"{axis}_max_deg"))
        if v is not None and abs(v) > lim:
            out.append(_warn(f"attitude_{axis}", f"the {axis} reaches {v:.1f} deg in the run "
                             f"(limit {lim:g} deg): beyond a plausible mounting", v, lim))
    mc = cal.get("mounting_check") or {}
    yaw = _f(mc.get("residual_yaw_deg"))
    lim = LIMITS["mounting_residual_yaw_deg"]
    if yaw is not None and (abs(yaw) > lim or mc.get("significant")):
        sd = _f(mc.get("sd_deg", mc.get("residual_yaw_sd_deg")))
        out.append(_warn("mounting_check", f"the mounting check finds a residual yaw of "
                         f"{yaw:+.1f}" + (f" +- {sd:.1f}" if sd is not None else "")
                         + f" deg (limit {lim:g} deg): the mounting rotation looks off",
                         yaw, lim))
    sync = report.get("sync") or {}
    est = sync.get("time_offset_estimates") or {}
    src = str(sync.get("residual_offset_source", ""))
    lim_f = LIMITS["time_offset_edge_fraction"]
    for key in ("positions", "velocity"):
        e = est.get(key)
        if not isinstance(e, dict) or key not in src:
            continue
        off, rng = _f(e.get("offset_s")), _f(e.get("search_range_s"))
        if off is not None and rng and abs(off) >= lim_f * rng:
            out.append(_warn("time_offset_at_edge",
                             f"the time offset estimate {off:+.3f} s is at the edge of its "
                             f"+-{rng:g} s search range: the true offset may lie beyond it",
                             off, lim_f * rng))
    if src.startswith("declared"):
        out.append(_warn("time_offset_not_estimated",
                         "the IMU time offset could not be estimated; the declared offset is "
                         "used unchecked (see the report's notes)", None, None))
    return out


def self_checks(
    report: dict[str, Any], ref: GpsTrack | None, used: GpsTrack,
    k_used: npt.NDArray[np.int64], t_imu_s: FloatArray, series: dict[str, FloatArray],
    start_t_gps_s: float, outages_t_gps_s: Sequence[tuple[float, float]] = (),
    notes: Sequence[str] = (),
) -> dict[str, Any]:
    """``metrics["self_checks"]``: {"warnings", "gnss_baseline", "notes", "limits"}."""
    base = ({} if ref is None else
            gnss_baselines(ref, used, k_used, t_imu_s, series, start_t_gps_s, outages_t_gps_s))
    warnings = recording_checks(report) + _baseline_warnings(base)
    return {"warnings": warnings, "gnss_baseline": base, "notes": list(notes),
            "limits": dict(LIMITS)}
