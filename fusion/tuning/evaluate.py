"""Prepared filter inputs of one recording, for running many configurations fast.

``solve`` recomputes everything per call (alignment, reference spline, INS-alone run, the
measurement arrays). ``PreparedRecording`` computes them once and caches what depends on the
configuration by the parts it depends on:

* per recording: dt, the inputs (raw and interval means), the reference (truth or the
  carrier-phase spline), the "driving" mask;
* per ``gps_solution``: the alignment (``pipeline._initial_state``) and the track's gaps;
* per (gps_solution, interval_mean_inputs): the INS-alone trajectory;
* per (gps_solution, schedule, observations, outages, velocity_method, use_reported_sd): the
  measurement epochs, z and the reported sds; R and P0/Qc are rebuilt from ``cfg.noise`` per run.

The measurements come from the same builder as ``solve`` (``fusion.nav.measurements``); the tests
check that its metrics equal ``solve``'s for several configurations.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from fusion.config import FilterConfig
from fusion.evaluation.metrics import _stats, error_metrics, nis_diagnostics, sigma_honesty, wrap_pi
from fusion.evaluation.reference import reference
from fusion.evaluation.withheld import withheld_errors
from fusion.io.truth import Truth
from fusion.nav.engine import run_filter
from fusion.nav.kalman import run_lkf
from fusion.nav.measurements import Measurements
from fusion.nav.strapdown import integrate
from fusion.preparation import FilterInputs, Preparation, window_cut
from fusion.results import Alignment, FilterOutput, Preprocessed

FloatArray = npt.NDArray[np.float64]
LOG_2PI = float(np.log(2.0 * np.pi))

__all__ = ["METRICS", "Measurements", "PreparedRecording", "innovation_log_likelihood"]

#: the per-configuration figures of a sweep row (None where not computable)
METRICS = (
    "horizontal_rms_m", "horizontal_p95_m", "horizontal_max_m", "heading_rms_deg",
    "velocity_rms_m_s", "outage_max_error_m", "nis_mean_over_dof", "nis_fraction_outside_95",
    "within_2_sigma", "log_likelihood", "n_updates", "withheld_rms_m", "withheld_forward_rms_m",
)


def innovation_log_likelihood(innov: FloatArray, S_diag: FloatArray, nis: FloatArray,
                              logdet_S: FloatArray | None = None) -> tuple[float, int]:
    """Gaussian innovation log-likelihood ``sum_k -0.5 (log det S_k + nu_k^T S_k^-1 nu_k
    + d_k log 2 pi)`` over the applied updates, and their number.

    ``nis`` is the full quadratic form (the filter's Cholesky solve). Without ``logdet_S`` the
    determinant is the product of ``S_diag`` over the observed components: exact for one
    component, an upper bound otherwise (Hadamard) that ignores the correlations of S (for
    position-only updates the north-east correlation of P, which is small beside R).
    """
    ok = np.isfinite(nis)
    if not np.any(ok):
        return float("nan"), 0
    obs = np.isfinite(innov[ok])
    d = np.sum(obs, axis=1)
    if logdet_S is None:
        with np.errstate(divide="ignore", invalid="ignore"):
            logdet = np.sum(np.where(obs, np.log(np.where(obs, S_diag[ok], 1.0)), 0.0), axis=1)
    else:
        logdet = logdet_S[ok]
    ll = -0.5 * float(np.sum(logdet + nis[ok] + d * LOG_2PI))
    return ll, int(np.count_nonzero(ok))


class PreparedRecording:
    """One preprocessed recording (and optional truth), ready for many filter runs.

    The filter inputs come from the preparation stage (``fusion.preparation.Preparation``),
    the same as ``solve``'s; this adds the reference, the scored samples and the INS alone.
    """

    def __init__(self, pre: Preprocessed, truth: Truth | None = None) -> None:
        self.pre = pre
        self.truth = truth
        self.prep = Preparation(pre)
        self.t = pre.t_gps_s
        self.dt = self.prep.dt_s
        self.ref_kind, self.ref, self.ref_psi = reference(pre, truth)
        self.driving = np.hypot(self.ref[:, 2], self.ref[:, 3]) > 1.0
        self._ins: dict[tuple[str, bool], FloatArray] = {}
        self._cache: dict[str, Any] = {}
        self._chi2: dict[float, tuple[float, float]] = {}

    def windowed(self, window_gps_sow: tuple[float, float] | None) -> PreparedRecording:
        """The same on the recording cut to a processing window (``window_gps_sow``), so the
        reference, the scored samples and the INS alone cover what the filter runs on."""
        if window_gps_sow is None:
            return self
        key = f"window:{window_gps_sow}"
        if key not in self._cache:
            self._cache[key] = PreparedRecording(window_cut(self.pre, window_gps_sow)[0],
                                                 self.truth)
        sub: PreparedRecording = self._cache[key]
        return sub

    @property
    def measurement_builds(self) -> int:
        """How often the measurement arrays were built (cache test)."""
        return self.prep.measurement_builds

    # ------------------------------------------------------------------ cached pieces
    def track(self, gps_solution: str) -> Any:
        return self.prep.track(gps_solution)

    def alignment(self, gps_solution: str) -> Alignment:
        return self.prep.alignment(gps_solution)

    def inputs(self, cfg: FilterConfig) -> tuple[FloatArray, FloatArray]:
        return self.prep.imu_inputs(bool(cfg.interval_mean_inputs))

    def ins(self, cfg: FilterConfig) -> FloatArray:
        key = (cfg.gps_solution, bool(cfg.interval_mean_inputs))
        if key not in self._ins:
            al = self.alignment(cfg.gps_solution)
            f_b, omega = self.inputs(cfg)
            self._ins[key] = integrate(al.nav0, f_b, omega, self.dt, start=al.start_idx)
        return self._ins[key]

    def measurements(self, cfg: FilterConfig) -> Measurements:
        """The update epochs and observations of ``solve`` for this configuration (cached)."""
        return self.prep.measurements(cfg)

    # ------------------------------------------------------------------ runs
    def filter_inputs(self, cfg: FilterConfig) -> FilterInputs:
        """The preparation stage's output for this configuration (what ``solve`` runs on)."""
        return self.prep.inputs(cfg)

    def filter_args(self, cfg: FilterConfig) -> tuple[Any, ...]:
        """The arguments of ``run_filter`` / ``run_lkf`` for this configuration."""
        return self.filter_inputs(cfg).args()

    def effective(self, cfg: FilterConfig) -> FilterConfig:
        """The configuration as run (the augmented settings raised to the rest floors)."""
        return self.prep.effective(cfg)[0]

    def run(self, cfg: FilterConfig) -> FilterOutput:
        """The filter of ``solve`` (forward pass and, when configured, the smoother)."""
        inp = self.filter_inputs(cfg)
        return run_filter(inp.run_cfg, *inp.args())

    def log_likelihood(self, cfg: FilterConfig, full: bool | None = None) -> tuple[float, int]:
        """Innovation log-likelihood of the forward pass (see ``innovation_log_likelihood``).

        ``full`` (default: for the paper's LKF) takes log det S from the full prior covariance
        (``run_lkf(store_smoother=True)``: S = H P_k^- H^T + R at the first update of each
        sample); otherwise from S's diagonal. The augmented model offers the diagonal only.
        """
        if full is None:
            full = cfg.model == "paper_lkf"
        if not full or cfg.model != "paper_lkf":
            cfg_fwd = cfg if not cfg.smoother else _no_smoother(cfg)
            out = self.run(cfg_fwd)
            return innovation_log_likelihood(out.innov, out.S_diag, out.nis)
        nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R = self.filter_args(cfg)
        res = run_lkf(nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R,
                      closed_loop=(cfg.loop == "closed"), store_smoother=True)
        assert res.P_prior is not None
        logdet = _full_logdet(res.P_prior, idx, z, R, res.innov, res.S_diag)
        return innovation_log_likelihood(res.innov, res.S_diag, res.nis, logdet)

    def _scored(self, gps_solution: str) -> npt.NDArray[np.int64]:
        """Indices of the samples ``solve`` scores (driving, from the filter start)."""
        key = f"scored:{gps_solution}"
        if key not in self._cache:
            i0 = self.alignment(gps_solution).start_idx
            self._cache[key] = np.flatnonzero(self.driving & (np.arange(self.t.size) >= i0))
        return self._cache[key]

    def _chi2_bounds(self, dof: FloatArray) -> tuple[FloatArray, FloatArray]:
        from scipy.stats import chi2

        lo, hi = np.empty_like(dof), np.empty_like(dof)
        for d in np.unique(dof):
            if d not in self._chi2:
                self._chi2[float(d)] = (float(chi2.ppf(0.025, d)), float(chi2.ppf(0.975, d)))
            w = dof == d
            lo[w], hi[w] = self._chi2[float(d)]
        return lo, hi

    def score(self, cfg: FilterConfig) -> dict[str, Any]:
        """The sweep's figures of one configuration: the numbers of ``solve().metrics``
        (``error_metrics`` / ``sigma_honesty`` / ``nis_diagnostics``), computed
        on the scored samples only."""
        out = self.run(cfg)
        meas = self.measurements(cfg)
        tr = self.track(cfg.gps_solution)
        t, i0 = self.t, self.alignment(cfg.gps_solution).start_idx
        best = out.nav_smoothed if out.nav_smoothed is not None else out.nav
        best_P = out.P_smoothed_diag if out.P_smoothed_diag is not None else out.P_diag
        sc = self._scored(cfg.gps_solution)
        fb, rf = best[sc], self.ref[sc]
        err_ne = fb[:, :2] - rf[:, :2]
        e_h = np.hypot(err_ne[:, 0], err_ne[:, 1])
        m = np.isfinite(e_h)
        h = _stats(e_h[m])
        e_psi = np.degrees(np.abs(wrap_pi(fb[m, 4] - self.ref_psi[sc][m])))
        e_v = np.hypot(fb[m, 2] - rf[m, 2], fb[m, 3] - rf[m, 3])
        # sigma_honesty: |error / sigma| of north and east
        sd = np.sqrt(np.maximum(best_P[sc, :2], 0.0))
        ok = np.isfinite(err_ne) & np.isfinite(sd) & (sd > 0)
        zz = np.abs(err_ne[ok] / sd[ok])
        within2 = float(np.mean(zz <= 2.0)) if zz.size else None
        # nis_diagnostics
        dof = meas.dof
        okn = np.isfinite(out.nis) & (dof > 0)
        nis_ratio = frac = None
        if np.any(okn):
            v, d = out.nis[okn], dof[okn]
            lo, hi = self._chi2_bounds(d)
            nis_ratio = float(np.mean(v) / np.mean(d))
            frac = float(np.mean((v < lo) | (v > hi)))
        # outages (configured and the track's own gaps while filtering): max error inside
        natural = [(a, b) for a, b in tr.outages() if b > t[i0] and a < t[-1]]
        worst = None
        for a, b in meas.outages + natural:
            lo_i, hi_i = np.searchsorted(t, a, "left"), np.searchsorted(t, b, "right")
            e_w = np.hypot(best[lo_i:hi_i, 0] - self.ref[lo_i:hi_i, 0],
                           best[lo_i:hi_i, 1] - self.ref[lo_i:hi_i, 1])
            e_w = e_w[np.isfinite(e_w)]
            if e_w.size:
                worst = max(worst or 0.0, float(np.max(e_w)))
        ll, _ = innovation_log_likelihood(out.innov, out.S_diag, out.nis)
        wh, wh_fwd = self._withheld(cfg, meas, best,
                                    out.nav if out.nav_smoothed is not None else None)
        return {
            "withheld_rms_m": wh,
            "withheld_forward_rms_m": wh_fwd,
            "horizontal_rms_m": h["rms"],
            "horizontal_p95_m": h["p95"],
            "horizontal_max_m": h["max"],
            "heading_rms_deg": _stats(e_psi)["rms"],
            "velocity_rms_m_s": _stats(e_v)["rms"],
            "outage_max_error_m": worst,
            "nis_mean_over_dof": nis_ratio,
            "nis_fraction_outside_95": frac,
            "within_2_sigma": within2,
            "log_likelihood": ll if np.isfinite(ll) else None,
            "n_updates": int(meas.idx.size),
        }

    def _withheld(self, cfg: FilterConfig, meas: Measurements, best: FloatArray,
                  forward: FloatArray | None) -> tuple[float | None, float | None]:
        """RMS at the carrier-phase epochs not used (``solve``'s metrics.withheld), without
        truth only: (``best``: smoothed or filtered, ``forward``: the forward pass of a
        smoothed run, else None)."""
        if self.ref_kind != "carrier_phase":
            return None, None
        ref_tr = self.pre.tracks["carrier_phase"]
        tr = self.track(cfg.gps_solution)
        used = tr.t_gps_s[meas.k_ep] if cfg.gps_solution == "carrier_phase" else np.zeros(0)
        start = float(self.t[self.alignment(cfg.gps_solution).start_idx])
        vals: list[float | None] = []
        for nav in (best, forward):
            if nav is None:
                vals.append(None)
                continue
            r = withheld_errors(ref_tr, used, self.t, nav[:, 0], nav[:, 1], start)
            vals.append(r["rms_m"])
        return vals[0], vals[1]

    def score_full(self, cfg: FilterConfig) -> dict[str, Any]:
        """``solve``'s own metric functions on all samples (slower; the check of ``score``)."""
        out = self.run(cfg)
        meas = self.measurements(cfg)
        tr = self.track(cfg.gps_solution)
        t, i0 = self.t, self.alignment(cfg.gps_solution).start_idx
        best = out.nav_smoothed if out.nav_smoothed is not None else out.nav
        best_P = out.P_smoothed_diag if out.P_smoothed_diag is not None else out.P_diag
        natural = [(a, b) for a, b in tr.outages() if b > t[i0] and a < t[-1]]
        scored = self.driving & (np.arange(t.size) >= i0)
        em = error_metrics(fused=best, ins=self.ins(cfg), ref=self.ref, ref_psi=self.ref_psi,
                           mask=scored, t_gps_s=t, outages=meas.outages + natural)
        err_ne = best[:, :2] - self.ref[:, :2]
        honesty = sigma_honesty(err_ne, np.sqrt(np.maximum(best_P[:, :2], 0.0)), scored)
        return {"error_metrics": em, "sigma_honesty": honesty,
                "nis": nis_diagnostics(out.nis, meas.dof)}


def _no_smoother(cfg: FilterConfig) -> FilterConfig:
    import dataclasses

    return dataclasses.replace(cfg, smoother=False)


def _full_logdet(P_prior: FloatArray, idx: npt.NDArray[np.int64], z: FloatArray, R: FloatArray,
                 innov: FloatArray, S_diag: FloatArray) -> FloatArray:
    """log det (H P_k^- H^T + R) per update; the diagonal product where P_k^- is not the prior
    of that update (a second update at the same sample)."""
    m = idx.size
    obs = np.isfinite(innov) & np.isfinite(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sum(np.where(obs, np.log(np.where(obs, S_diag, 1.0)), 0.0), axis=1)
    first = np.ones(m, dtype=bool)
    first[1:] = idx[1:] != idx[:-1]
    patterns: dict[tuple[bool, ...], list[int]] = {}
    for j in np.flatnonzero(first & np.any(obs, axis=1)):
        patterns.setdefault(tuple(obs[j]), []).append(int(j))
    for pat, rows in patterns.items():
        sel = np.flatnonzero(pat)
        js = np.asarray(rows)
        S = P_prior[idx[js]][:, sel][:, :, sel] + np.einsum("ki,ij->kij", R[js][:, sel],
                                                             np.eye(sel.size))
        sign, ld = np.linalg.slogdet(S)
        out[js] = np.where(sign > 0, ld, out[js])
    return out
