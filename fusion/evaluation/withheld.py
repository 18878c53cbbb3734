"""Errors at the GPS epochs NOT used for updates: the honest score when GPS is the reference.

Without truth the carrier-phase (RTK) solution is both the aiding and the reference. Scored at
the epochs the filter used, a filter that follows its updates looks perfect; scored at the
epochs it did not use (thinned to every 4 s, say, out of a 4 Hz solution), the figure is the
error between updates, which is what a user of a thinned or interrupted GPS gets. Only fixed
epochs (Q=1) while driving (speed above ``min_speed_m_s``) after the filter start count.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from fusion.errors import ConfigError
from fusion.gnss.track import GpsTrack

if TYPE_CHECKING:
    from fusion.results import Preprocessed, Solution

__all__ = ["score_withheld", "withheld_errors"]

FloatArray = npt.NDArray[np.float64]


def withheld_errors(
    ref_tr: GpsTrack, used_t_gps_s: FloatArray, t_imu_s: FloatArray, north_m: FloatArray,
    east_m: FloatArray, start_t_gps_s: float, *, ins_north_m: FloatArray | None = None,
    ins_east_m: FloatArray | None = None, min_speed_m_s: float = 1.0, fixed_only: bool = True,
    update_t_gps_s: FloatArray | None = None,
) -> dict[str, Any]:
    """Horizontal error of a track (at the IMU times) at the reference epochs not used.

    ``used_t_gps_s`` are the reference epochs the filter used (none when the aiding is
    another solution than the reference, e.g. pseudorange aiding scored against the carrier
    phase: then every reference epoch is withheld). ``update_t_gps_s`` are the times of the
    filter's updates, whatever solution they came from (default: ``used_t_gps_s``), for the
    time since the last update.

    The track is interpolated linearly to the epoch times (at 100 Hz and 16 m/s the
    interpolation error is below a millimetre). Returns n_epochs, rms/p95/max/mean in metres,
    the INS-alone figures when its track is given, and the mean time since the last update.
    """
    t = ref_tr.t_gps_s
    used = np.sort(np.asarray(used_t_gps_s, np.float64))
    updates = (used if update_t_gps_s is None
               else np.sort(np.asarray(update_t_gps_s, np.float64)))
    was_used = np.isin(t, used)
    if ref_tr.v_ned_m_s is not None and np.any(np.isfinite(ref_tr.v_ned_m_s[:, 0])):
        speed = np.hypot(ref_tr.v_ned_m_s[:, 0], ref_tr.v_ned_m_s[:, 1])
    elif t.size > 1:
        speed = np.hypot(*np.gradient(ref_tr.p_ned_m[:, :2], t, axis=0).T)
    else:
        speed = np.zeros(t.size)
    m = (~was_used & np.isfinite(ref_tr.p_ned_m[:, 0]) & (np.nan_to_num(speed) > min_speed_m_s)
         & (t > start_t_gps_s) & (t <= t_imu_s[-1]))
    if fixed_only:
        m &= ref_tr.q == 1
    reference = ("withheld epochs" + (" (Q=1)" if fixed_only else "")
                 + f", speed > {min_speed_m_s} m/s")
    if not np.any(m):
        return {"n_epochs": 0, "n_updates": int(updates.size),
                "n_reference_epochs_used": int(used.size), "rms_m": None, "p95_m": None,
                "max_m": None, "reference": reference,
                "why_none": "no reference epoch withheld while moving after the filter start"}
    tm = t[m]
    err = np.hypot(np.interp(tm, t_imu_s, north_m) - ref_tr.p_ned_m[m, 0],
                   np.interp(tm, t_imu_s, east_m) - ref_tr.p_ned_m[m, 1])
    if updates.size:
        last = np.searchsorted(updates, tm, side="right") - 1
        since = np.where(last >= 0, tm - updates[np.maximum(last, 0)], np.nan)
    else:  # no update at all (or none given): no time since one
        since = np.full(tm.size, np.nan)
    out: dict[str, Any] = {
        "n_epochs": int(err.size),
        "n_updates": int(updates.size),
        "n_reference_epochs_used": int(used.size),
        "rms_m": float(np.sqrt(np.mean(err**2))),
        "p95_m": float(np.percentile(err, 95)),
        "max_m": float(err.max()),
        "mean_m": float(err.mean()),
        "mean_time_since_update_s": float(np.nanmean(since)) if np.any(np.isfinite(since))
        else None,
        "reference": reference,
    }
    if ins_north_m is not None and ins_east_m is not None:
        err_ins = np.hypot(np.interp(tm, t_imu_s, ins_north_m) - ref_tr.p_ned_m[m, 0],
                           np.interp(tm, t_imu_s, ins_east_m) - ref_tr.p_ned_m[m, 1])
        out["ins_alone_rms_m"] = float(np.sqrt(np.mean(err_ins**2)))
        out["ins_alone_max_m"] = float(err_ins.max())
    return out
def score_withheld(
    pre: Preprocessed, sol: Solution, *, reference: Preprocessed | None = None,
    kind: str = "carrier_phase", min_speed_m_s: float = 1.0, fixed_only: bool = True,
    estimate: str = "fused",
) -> dict[str, Any]:
    """Horizontal error of the fused track at the GPS epochs NOT used for updates, while driving.

    The reference is ``reference``'s track (default ``pre``'s; pass the clean recording when
    ``pre`` carries a degraded track). The fused solution is interpolated linearly to the epoch
    times (100 Hz: the interpolation error is below a millimetre at 16 m/s). Epochs before the
    filter starts or after the IMU ends are not scored. ``estimate``: "fused" (the smoothed
    track when the solution was smoothed, else the forward one) or "forward" (the forward
    filter of a smoothed solution).
    """
    if estimate not in ("fused", "forward"):
        raise ConfigError("estimate", f"must be 'fused' or 'forward', got {estimate!r}")
    if estimate == "forward" and "forward_north_m" not in sol.series:
        estimate = "fused"  # not smoothed: the fused track is the forward filter
    ref_tr = (reference or pre).tracks[kind]
    s = sol.series
    return withheld_errors(
        ref_tr, sol.gps["t_gps_s"][sol.gps["used"] > 0.5], s["t_gps_s"],
        s[f"{estimate}_north_m"], s[f"{estimate}_east_m"],
        float(sol.metrics.get("filter_start_t_gps_s", s["t_gps_s"][0])),
        ins_north_m=s["ins_north_m"], ins_east_m=s["ins_east_m"],
        min_speed_m_s=min_speed_m_s, fixed_only=fixed_only)
