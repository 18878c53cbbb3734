"""Recording + configuration -> solution: what the service's jobs and the CLI call.

    rec = load_recording(folder)             # fusion.formats: the format from its metadata file
    pre = preprocess(rec)                    # sync, calibration, GPS tracks: ProcessingError
    cfg = parse_config({...})                # fusion.config: ConfigError names the key
    sol = solve(pre, cfg, truth=None)        # preparation, filter, INS alone, metrics

``solve`` is the orchestration on top of the stages: ``fusion.preparation`` (the filter's
inputs), ``fusion.nav.engine`` (the filter and smoother), ``fusion.nav.strapdown`` (INS alone),
``fusion.evaluation`` (reference, metrics, withheld-epoch scores). Its result is a
``fusion.results.Solution``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from fusion import __version__
from fusion.config import FilterConfig
from fusion.config import default_config_dict as default_config_dict  # re-export
from fusion.config import parse_config as parse_config  # re-export
from fusion.errors import ConfigError
from fusion.evaluation.metrics import (
    coverage,
    error_metrics,
    nis_diagnostics,
    sigma_honesty,
    whiteness,
    wrap_pi,
)
from fusion.evaluation.reference import reference
from fusion.evaluation.selfcheck import self_checks
from fusion.evaluation.withheld import withheld_errors
from fusion.formats import load_recording as load_recording  # re-export
from fusion.formats import preprocess as preprocess  # re-export
from fusion.formats.daq_run import Recording as Recording  # re-export
from fusion.gnss.track import GpsTrack
from fusion.io.truth import Truth, read_truth_csv
from fusion.nav.engine import alignment_metrics, run_filter
from fusion.nav.strapdown import integrate
from fusion.preparation import prepare
from fusion.results import TRAJECTORY_COLUMNS as TRAJECTORY_COLUMNS  # re-export
from fusion.results import FilterOutput as FilterOutput  # re-export
from fusion.results import Preprocessed as Preprocessed  # re-export
from fusion.results import Progress, Solution, noop_progress
from fusion.results import trajectory_columns as trajectory_columns  # re-export

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "Recording", "Preprocessed", "Solution", "load_recording", "preprocess", "solve",
    "parse_config", "default_config_dict", "trajectory_columns", "load_truth",
    "TRAJECTORY_COLUMNS",
]


def load_truth(path: Path | str) -> Truth:
    return read_truth_csv(path)



def _withheld(pre: Preprocessed, cfg: FilterConfig, tr: GpsTrack,
              k_ep: npt.NDArray[np.int64], series: dict[str, FloatArray],
              start_t_gps_s: float) -> dict[str, Any]:
    """Errors at the carrier-phase epochs the filter did not use
    (``fusion.evaluation.withheld``)."""
    ref_tr = pre.tracks["carrier_phase"]
    # the reference epochs the filter used: none when another solution aids it (pseudorange):
    # then every carrier-phase epoch is withheld
    used = tr.t_gps_s[k_ep] if cfg.gps_solution == "carrier_phase" else np.zeros(0)
    out: dict[str, Any] = {}
    for est in ("fused", "forward"):
        if f"{est}_north_m" not in series:
            continue
        out[est] = withheld_errors(ref_tr, used, series["t_gps_s"], series[f"{est}_north_m"],
                                   series[f"{est}_east_m"], start_t_gps_s,
                                   ins_north_m=series["ins_north_m"],
                                   ins_east_m=series["ins_east_m"],
                                   update_t_gps_s=tr.t_gps_s[k_ep])
        out[est]["aiding"] = cfg.gps_solution
    return out


def solve(
    pre: Preprocessed,
    cfg: FilterConfig,
    truth: Truth | None = None,
    progress: Progress | None = None,
) -> Solution:
    """Run the paper's LKF (section V) on a preprocessed recording."""
    progress = progress or noop_progress
    if cfg.gps_solution not in pre.tracks:
        raise ConfigError("gps_solution", f"{cfg.gps_solution!r}: the recording has no such "
                          f"solution (it has: {', '.join(sorted(pre.tracks))})")
    progress("align", 0.05)
    inp = prepare(pre, cfg)
    pre = inp.pre if inp.pre is not None else pre  # cut to the configured window_gps_sow
    tr, align = inp.track, inp.align
    t = inp.t_gps_s
    n = t.size
    nav0, i0 = align.nav0, align.start_idx
    f_b, omega, dt = inp.f_b_m_s2, inp.omega_z_rad_s, inp.dt_s
    outages = inp.outages_t_gps_s
    k_ep, z = inp.meas.k_ep, inp.meas.z
    progress("filter", 0.2)
    floors = inp.floors
    out = run_filter(inp.run_cfg, *inp.args())
    progress("ins", 0.7)
    ins = integrate(nav0, f_b, omega, dt, start=i0)

    progress("metrics", 0.8)
    ref_kind, ref, ref_psi = reference(pre, truth)
    best = out.nav_smoothed if out.nav_smoothed is not None else out.nav
    best_P = out.P_smoothed_diag if out.P_smoothed_diag is not None else out.P_diag
    sd = np.sqrt(np.maximum(best_P, 0.0))
    series: dict[str, FloatArray] = {"t_gps_s": t}
    navs = [("ins", ins), ("fused", best)]
    if out.nav_smoothed is not None:
        navs.append(("forward", out.nav))
    for prefix, nav in navs:
        series[f"{prefix}_north_m"] = nav[:, 0]
        series[f"{prefix}_east_m"] = nav[:, 1]
        series[f"{prefix}_v_north_m_s"] = nav[:, 2]
        series[f"{prefix}_v_east_m_s"] = nav[:, 3]
        series[f"{prefix}_heading_deg"] = np.degrees(nav[:, 4]) % 360.0
    series["sd_north_m"] = sd[:, 0]
    series["sd_east_m"] = sd[:, 1]
    series["sd_v_north_m_s"] = sd[:, 2]
    series["sd_v_east_m_s"] = sd[:, 3]
    series["sd_heading_deg"] = np.degrees(sd[:, 4])
    if out.nav_smoothed is not None:
        sd_f = np.sqrt(np.maximum(out.P_diag, 0.0))
        series["forward_sd_north_m"] = sd_f[:, 0]
        series["forward_sd_east_m"] = sd_f[:, 1]
        series["forward_minus_smoothed_m"] = np.hypot(out.nav[:, 0] - best[:, 0],
                                                      out.nav[:, 1] - best[:, 1])
    for key, col in out.extra_series.items():
        series[key] = col
    series["ref_north_m"] = ref[:, 0]
    series["ref_east_m"] = ref[:, 1]
    series["ref_heading_deg"] = np.degrees(ref_psi) % 360.0
    series["err_north_m"] = best[:, 0] - ref[:, 0]
    series["err_east_m"] = best[:, 1] - ref[:, 1]
    series["err_horizontal_m"] = np.hypot(series["err_north_m"], series["err_east_m"])
    series["err_heading_deg"] = np.degrees(wrap_pi(best[:, 4] - ref_psi))

    used = np.zeros(tr.t_gps_s.size)
    used[k_ep] = 1.0
    gps: dict[str, FloatArray] = {
        "t_gps_s": tr.t_gps_s,
        "north_m": tr.p_ned_m[:, 0],
        "east_m": tr.p_ned_m[:, 1],
        "heading_deg": np.degrees(tr.psi_rad) % 360.0,
        "q": tr.q.astype(np.float64),
        "used": used,
    }
    nan_ep = np.full(tr.t_gps_s.size, np.nan)
    for key, ant in (("ant1", tr.ant1_ned_m), ("ant2", tr.ant2_ned_m)):
        gps[f"{key}_north_m"] = ant[:, 0] if ant is not None else nan_ep
        gps[f"{key}_east_m"] = ant[:, 1] if ant is not None else nan_ep
    gps["baseline_error_m"] = tr.baseline_error_m if tr.baseline_error_m is not None else nan_ep

    names = ("north_m", "east_m", "v_north_m_s", "v_east_m_s", "heading_deg")
    innov: dict[str, FloatArray] = {"t_gps_s": tr.t_gps_s[k_ep]}
    for j, nm in enumerate(names):
        scale = np.degrees(1.0) if j == 4 else 1.0
        innov[f"innov_{nm}"] = out.innov[:, j] * scale
        innov[f"sd_innov_{nm}"] = np.sqrt(out.S_diag[:, j]) * scale
    innov["nis"] = out.nis
    innov["dof"] = np.sum(np.isfinite(z), axis=1).astype(np.float64)

    speed_ref = np.hypot(ref[:, 2], ref[:, 3])
    driving = speed_ref > 1.0
    after = np.arange(n) >= i0
    # outages scored: the configured ones and the aiding solution's own gaps while filtering
    natural = [(a, b) for a, b in tr.outages() if b > t[i0] and a < t[-1]]
    scored = driving & after
    all_outages = outages + natural
    metrics = error_metrics(fused=best, ins=ins, ref=ref, ref_psi=ref_psi, mask=scored,
                            t_gps_s=t, outages=all_outages)
    for j, o in enumerate(metrics["outages"]):
        o["kind"] = "configured" if j < len(outages) else "gps_gap"
        o["scored"] = o["max_error_m"] is not None
        if not o["scored"]:
            o["why_not_scored"] = f"no reference inside ({ref_kind} has no sample there)"
    moving = np.hypot(best[:, 2], best[:, 3]) > 1.0
    scored_ok = scored & np.isfinite(series["err_horizontal_m"])
    ref_tr = pre.tracks.get("carrier_phase") if ref_kind == "carrier_phase" else None
    cov = coverage(t_gps_s=t, scored=scored_ok, unscored_candidates=after & (moving | driving),
                   ref_kind=ref_kind,
                   epoch_t_gps_s=ref_tr.t_gps_s if ref_tr is not None else None,
                   epoch_fixed=((ref_tr.q == 1) & np.isfinite(ref_tr.p_ned_m[:, 0]))
                   if ref_tr is not None else None)
    metrics["coverage"] = cov
    if out.nav_smoothed is not None:
        metrics["estimate"] = "smoothed"
        metrics["forward"] = error_metrics(fused=out.nav, ins=ins, ref=ref, ref_psi=ref_psi,
                                           mask=scored, t_gps_s=t, outages=all_outages)
        metrics["forward"]["coverage"] = cov
    else:
        metrics["estimate"] = "forward"
    err_ne = np.column_stack([series["err_north_m"], series["err_east_m"]])
    metrics["diagnostics"] = {
        "nis": nis_diagnostics(out.nis, innov["dof"]),
        "whiteness_north": whiteness(innov["innov_north_m"] / innov["sd_innov_north_m"]),
        "whiteness_east": whiteness(innov["innov_east_m"] / innov["sd_innov_east_m"]),
        "sigma_honesty": sigma_honesty(err_ne, sd[:, :2], scored),
        "reference": ref_kind,
    }
    metrics.update(out.extra_metrics)
    if floors:
        metrics["rest_floors"] = floors
    if ref_kind == "carrier_phase":
        metrics["withheld"] = _withheld(pre, cfg, tr, k_ep, series, float(t[i0]))
        for w in metrics["withheld"].values():
            w["coverage"] = {"scored_epochs": w["n_epochs"], "reference": w["reference"],
                             "unscored_s": cov["unscored_s"]}
    metrics.update({
        "reference": ref_kind,
        "while_driving": True,
        "n_updates": int(k_ep.size),
        "filter_start_t_gps_s": float(t[i0]),
        "alignment": alignment_metrics(align, t, out, inp.run_cfg, pre.imu.rest),
        "gps_solution": cfg.gps_solution,
        "model": cfg.model,
        "nis_mean": float(np.nanmean(out.nis)) if np.any(np.isfinite(out.nis)) else None,
        "fusion_version": __version__,
    })
    if ref_kind == "carrier_phase":
        metrics["note"] = ("no truth: errors are against the carrier-phase DGPS solution, "
                           "which is also the aiding when gps_solution is carrier_phase")
    metrics["self_checks"] = self_checks(
        pre.report, pre.tracks.get("carrier_phase"), tr, k_ep, t, series, float(t[i0]),
        all_outages, inp.notes)
    metrics["self_checks"]["warnings"] += metrics["alignment"]["warnings"]
    if "position" not in cfg.observations:
        rms = metrics.get("horizontal_rms_m")
        metrics["self_checks"]["warnings"].append({
            "code": "position_unobserved",
            "message": (f"observations {', '.join(cfg.observations)} without position: the "
                        "position is the strapdown's alone, drifting without bound"
                        + (f" ({rms:.3g} m RMS against the {ref_kind})" if rms is not None
                           else "")),
            "value": rms, "limit": None})
    progress("done", 1.0)
    return Solution(config=cfg.to_dict(), series=series, gps=gps, innovations=innov,
                    metrics=metrics, lkf=out.lkf)

