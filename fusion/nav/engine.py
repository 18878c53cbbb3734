"""The chosen filter engine on prepared inputs: the paper's 5-state LKF (section V) or the
augmented model, with the RTS smoother after the forward pass when configured."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.config import FilterConfig
from fusion.nav.kalman import run_lkf
from fusion.nav.models import run_augmented
from fusion.nav.smoother import rts_smooth
from fusion.results import Alignment, FilterOutput
from fusion.sensors.calibration import RestPhase

FloatArray = npt.NDArray[np.float64]

__all__ = ["HEADING_CONVERGED_DEG", "alignment_metrics", "run_filter"]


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
        # forward sigma of the bias states: when the turn-on biases are known (convergence)
        for j in range(3):
            sd = np.sqrt(np.maximum(ar.P_diag[:, 5 + j], 0.0))
            extra[f"sd_{names[j]}"] = sd * (np.degrees(1.0) if j == 2 else 1.0)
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



def _warn(code: str, message: str, value: float | None, limit: float | None
          ) -> dict[str, Any]:
    return {"code": code, "message": message, "value": value, "limit": limit}


#: the heading sigma below which a solution counts as converged (deg)
HEADING_CONVERGED_DEG = 1.0
#: and, with bias states, each bias sigma within this factor of its steady-state sigma (the
#: biases as well known as after a rest phase)
BIAS_CONVERGED_FACTOR = 1.5


def alignment_metrics(align: Alignment, t_gps_s: FloatArray, out: FilterOutput,
                      cfg: FilterConfig, rest: RestPhase,
                      sigma_threshold_deg: float = HEADING_CONVERGED_DEG) -> dict[str, Any]:
    """``metrics.alignment``: how and when the filter was aligned and when it converged.

    ``source`` says at rest or in motion (``fusion.preparation.initial_state``). Converged:
    the first sample after the alignment where the forward heading sigma is below
    ``sigma_threshold_deg`` and (augmented model) the forward sigma of each bias state is
    within ``BIAS_CONVERGED_FACTOR`` of its steady-state sigma. ``warnings``: what the
    software cannot vouch for, each with its number: biases that no state estimates (the
    paper's LKF without a rest phase), a solution aligned in motion that never converged; each
    ``{"code", "message", "value", "limit"}`` as ``metrics.self_checks.warnings``.
    """
    i0 = int(align.start_idx)
    t0 = float(t_gps_s[i0])
    sd_psi_deg = np.degrees(np.sqrt(np.maximum(out.P_diag[i0:, 4], 0.0)))
    ok = sd_psi_deg < sigma_threshold_deg
    criterion = f"forward heading sigma < {sigma_threshold_deg:g} deg"
    if cfg.model == "augmented" and "sd_b_gz_deg_s" in out.extra_series:
        st = cfg.augmented
        lim = BIAS_CONVERGED_FACTOR * np.array([st.acc_bias_sigma_m_s2, st.acc_bias_sigma_m_s2,
                                                np.degrees(st.gyro_bias_sigma_rad_s)])
        for j, key in enumerate(("sd_b_ax_m_s2", "sd_b_ay_m_s2", "sd_b_gz_deg_s")):
            ok &= out.extra_series[key][i0:] <= lim[j]
        criterion += (f" and bias sigmas <= {BIAS_CONVERGED_FACTOR:g} x their steady state "
                      f"({lim[0]:.3g} m/s^2, {lim[2]:.3g} deg/s)")
    below = np.flatnonzero(ok)
    found = bool(getattr(rest, "found", True))
    in_motion = align.source.startswith("in motion")
    res: dict[str, Any] = {
        "source": align.source,
        "mode": "in_motion" if in_motion else "rest",
        "t_gps_s": t0,
        "heading_deg": float(np.degrees(align.nav0[4]) % 360),
        "sd_heading_deg": float(np.degrees(align.sd[4])),
        "sd_position_m": float(align.sd[0]),
        "speed_m_s": float(np.hypot(align.nav0[2], align.nav0[3])),
        "rest_phase": {"found": found, "duration_s": float(rest.duration_s),
                       "reason": rest.reason or None},
        "convergence": {"criterion": criterion},
        "warnings": [],
    }
    conv = res["convergence"]
    if below.size:
        k = i0 + int(below[0])
        conv.update({"t_gps_s": float(t_gps_s[k]), "after_alignment_s": float(t_gps_s[k] - t0),
                     "sd_heading_deg": float(sd_psi_deg[below[0]])})
    else:
        why = (f"never converged ({criterion}); smallest heading sigma "
               f"{float(np.min(sd_psi_deg)):.2f} deg")
        conv.update({"t_gps_s": None, "after_alignment_s": None, "reason": why})
        if in_motion:  # aligned at rest the filter starts converged; its sigmas are the figures
            res["warnings"].append(_warn(
                "not_converged", f"aligned in motion, the solution {why}",
                float(np.min(sd_psi_deg)), sigma_threshold_deg))
    if not found:
        if cfg.model == "augmented":
            st = cfg.augmented
            res["bias_prior"] = {
                "acc_bias_p0_m_s2": float(max(st.acc_bias_p0_m_s2, st.acc_bias_sigma_m_s2)),
                "gyro_bias_p0_deg_s": float(np.degrees(max(st.gyro_bias_p0_rad_s,
                                                           st.gyro_bias_sigma_rad_s))),
                "source": "sensor class (no rest phase)"}
        else:
            res["warnings"].append(_warn(
                "turn_on_biases_unestimated",
                "no rest phase and the paper's LKF has no bias states: the turn-on biases are "
                "unestimated (the gyro z bias is the calibration file's or zero; each 0.1 deg/s "
                "turns the heading 0.4 deg between updates 4 s apart): use model 'augmented'",
                None, None))
    return res
