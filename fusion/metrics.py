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
