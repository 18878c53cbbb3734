"""Evaluation helpers: the filter inputs of a recording, and scores against truth.

``filter_inputs`` is the preparation stage of ``fusion.pipeline.solve`` (``fusion.preparation``:
alignment, IMU inputs with interval means when configured, the scheduled GPS measurements with
their time shift and R, P0), so the augmented filter and the LKF are compared on what ``solve``
runs. ``score`` computes the figures of the
issue: horizontal / heading RMS while driving after the rest phase, the maximum error inside
outage windows, and the fraction of errors within 2 sigma.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fusion.config import FilterConfig
from fusion.evaluation.reference import reference
from fusion.io.truth import Truth
from fusion.nav.kalman import run_lkf
from fusion.preparation import FilterInputs, prepare
from fusion.results import Preprocessed

__all__ = ["FilterInputs", "filter_inputs", "run_paper_lkf", "score"]


def filter_inputs(pre: Preprocessed, cfg: FilterConfig,
                  extra_outages_t_gps_s: list[tuple[float, float]] | None = None
                  ) -> FilterInputs:
    """The inputs ``fusion.pipeline.solve`` runs on: the preparation stage itself."""
    return prepare(pre, cfg, list(extra_outages_t_gps_s or []))


def run_paper_lkf(inp: FilterInputs, cfg: FilterConfig) -> NDArray[np.float64]:
    """The paper's LKF on the same inputs: (n, 5) nav."""
    nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R = inp.args()
    return run_lkf(nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R,
                   closed_loop=cfg.loop == "closed").nav


def score(pre: Preprocessed, truth: Truth, nav: NDArray, P_diag: NDArray | None,
          start: int, outages_t_gps_s: list[tuple[float, float]] | None = None
          ) -> dict[str, Any]:
    """Figures against truth while driving (reference speed > 1 m/s) from ``start`` on."""
    _, ref, ref_psi = reference(pre, truth)
    t = pre.t_gps_s
    n = t.size
    mask = (np.hypot(ref[:, 2], ref[:, 3]) > 1.0) & (np.arange(n) >= start)
    e_n = nav[:, 0] - ref[:, 0]
    e_e = nav[:, 1] - ref[:, 1]
    e_h = np.hypot(e_n, e_e)
    e_psi = (nav[:, 4] - ref_psi + np.pi) % (2 * np.pi) - np.pi
    mask &= np.isfinite(e_h) & np.isfinite(e_psi)
    out: dict[str, Any] = {
        "horizontal_rms_m": float(np.sqrt(np.mean(e_h[mask] ** 2))),
        "horizontal_max_m": float(np.max(e_h[mask])),
        "heading_rms_deg": float(np.degrees(np.sqrt(np.mean(e_psi[mask] ** 2)))),
        "n_scored": int(np.count_nonzero(mask)),
    }
    if P_diag is not None:
        sd = np.sqrt(np.maximum(P_diag[:, :5], 0.0))
        within = np.concatenate([np.abs(e_n[mask]) <= 2 * sd[mask, 0],
                                 np.abs(e_e[mask]) <= 2 * sd[mask, 1]])
        out["within_2sigma_position"] = float(np.mean(within))
        out["within_2sigma_heading"] = float(np.mean(np.abs(e_psi[mask]) <= 2 * sd[mask, 4]))
    outs = []
    for a, b in outages_t_gps_s or []:
        w = (t >= a) & (t <= b) & np.isfinite(e_h)
        if np.any(w):
            outs.append({"start_t_gps_s": a, "end_t_gps_s": b,
                         "max_error_m": float(np.max(e_h[w]))})
    out["outages"] = outs
    return out
