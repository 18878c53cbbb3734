"""The chosen filter engine on prepared inputs: the paper's 5-state LKF (section V) or the
augmented model, with the RTS smoother after the forward pass when configured."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from fusion.config import FilterConfig
from fusion.nav.kalman import run_lkf
from fusion.nav.models import run_augmented
from fusion.nav.smoother import rts_smooth
from fusion.results import FilterOutput

FloatArray = npt.NDArray[np.float64]

__all__ = ["run_filter"]


def run_filter(cfg: FilterConfig, nav0: FloatArray, i0: int, f_b: FloatArray,
                omega: FloatArray, dt: FloatArray, P0: FloatArray, qc: FloatArray,
                idx: npt.NDArray[np.int64], shift: FloatArray, z: FloatArray,
                R: FloatArray) -> FilterOutput:
    """The chosen filter: the paper's 5-state LKF (section V) or the augmented model.

    ``f_b``/``omega`` are the inputs as the strapdown uses them (interval means when
    configured); smoothing (RTS) follows the forward pass when ``cfg.smoother``.
    """
    if cfg.model == "augmented":
        ar = run_augmented(nav0, i0, f_b, omega, dt, P0, idx, shift, z, R, cfg.augmented,
                           smoother=cfg.smoother)
        names = ("b_ax_m_s2", "b_ay_m_s2", "b_gz_deg_s", "s_gz", "s_ax")
        sens = ar.sensor_smoothed if ar.sensor_smoothed is not None else ar.sensor
        extra: dict[str, FloatArray] = {}
        for j in range(sens.shape[1]):
            col = sens[:, j] * (np.degrees(1.0) if j == 2 else 1.0)
            extra[f"est_{names[j]}"] = col
        return FilterOutput(
            nav=ar.nav, P_diag=ar.P_diag[:, :5], innov=ar.innov, S_diag=ar.S_diag, nis=ar.nis,
            nav_smoothed=ar.nav_smoothed,
            P_smoothed_diag=None if ar.P_smoothed_diag is None else ar.P_smoothed_diag[:, :5],
            extra_series=extra,
            extra_metrics={"pseudo_measurements": {"nhc": ar.n_nhc, "zupt": ar.n_zupt,
                                                   "zero_yaw_rate": ar.n_yaw_rate},
                           "bias_estimate_end": {
                               "b_ax_m_s2": float(sens[-1, 0]), "b_ay_m_s2": float(sens[-1, 1]),
                               "b_gz_deg_s": float(np.degrees(sens[-1, 2]))}},
        )
    res = run_lkf(nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R,
                  closed_loop=(cfg.loop == "closed"), store_smoother=cfg.smoother)
    out = FilterOutput(nav=res.nav, P_diag=res.P_diag, innov=res.innov, S_diag=res.S_diag,
                       nis=res.nis, lkf=res)
    if cfg.smoother:
        sm = rts_smooth(res)
        out.nav_smoothed, out.P_smoothed_diag = sm.nav, sm.P_diag
        # the stored priors are large; keep the result light for callers
        res.P_prior = res.P_post = res.Phi = None
    return out

