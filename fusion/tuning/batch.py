"""Sweep rows of many configurations at once: one batched filter call per group of
configurations that share their inputs, scoring vectorised across the group.

Configurations of the paper's LKF without the smoother that share the GPS solution, the
schedule and observations (the measurement arrays), the input means and the loop differ only
in P0, Qc and R: ``fusion.nav.lkf_batch.run_lkf_batch`` runs them in one kernel call, column c
equal to ``run_lkf`` of configuration c bit for bit. The figures are those of
``PreparedRecording.score`` (and so of ``solve``): the error sums scored inside the batched
kernel (``Scoring``; sums in sample order: equal to numpy's pairwise sums to rounding; groups
below ``MIN_BATCH`` by ``_score_core``, the same sums), the percentile by ``_p95_columns``
(``np.percentile`` to the bit), the NIS figures and the likelihood from numpy with the
configuration axis first.
Everything else (the augmented model, the smoother) is scored one configuration at a time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from fusion.config import FilterConfig
from fusion.nav.kalman import LkfResult, run_lkf
from fusion.nav.lkf_batch import IN_OUTAGE, SCORED, LkfBatch, Scoring, run_lkf_batch
from fusion.preparation import FilterInputs

FloatArray = npt.NDArray[np.float64]
LOG_2PI = float(np.log(2.0 * np.pi))

__all__ = ["CHUNK_BYTES", "MIN_BATCH", "batch_key", "score_group"]

#: per-sample outputs of one kernel call stay below this many bytes (the configurations of a
#: group run in chunks of whole blocks that fit)
CHUNK_BYTES = 64 * 2**20


def batch_key(cfg: FilterConfig, inp: FilterInputs) -> tuple[Any, ...] | None:
    """Configurations with equal keys run in one kernel call; None: one at a time."""
    if cfg.model != "paper_lkf" or cfg.smoother or inp.run_cfg.smoother:
        return None
    a = inp.args()
    # the shared inputs are the preparation stage's cached arrays: the same objects
    return (cfg.loop, id(a[0]), int(a[1]), id(a[2]), id(a[3]), id(a[4]), id(a[7]), id(a[8]),
            id(a[9]))


#: groups smaller than this run ``run_lkf`` per configuration (a batch pads to whole blocks)
MIN_BATCH = 3


def _stack(runs: Sequence[LkfResult]) -> LkfBatch:
    """run_lkf results of C configurations in ``LkfBatch``'s layout."""
    r0 = runs[0]
    return LkfBatch(nav_all=np.ascontiguousarray(np.stack([r.nav.T for r in runs], axis=1)),
                    P_ne_all=np.ascontiguousarray(np.stack([r.P_diag[:, :2].T for r in runs],
                                                           axis=1)),
                    innov=np.stack([r.innov for r in runs], axis=2),
                    S_diag=np.stack([r.S_diag for r in runs], axis=2),
                    nis=np.stack([r.nis for r in runs], axis=1), meas_applied=r0.meas_applied,
                    start=r0.start, closed_loop=r0.closed_loop)


def score_group(prep: Any, cfgs: Sequence[FilterConfig], inps: Sequence[FilterInputs],
                out: LkfBatch | None = None) -> tuple[list[dict[str, Any]], LkfBatch]:
    """The figures of ``prep.score(cfg)`` for configurations of one ``batch_key``, from one
    batched filter call (``run_lkf`` each below ``MIN_BATCH``: the same numbers), scored by the
    same code whatever the group's size, so a row does not depend on the rows run with it.
    ``out``: a batch whose arrays are reused when they fit. Raises what the filter raises (the
    caller then scores them one by one, naming the failing one)."""
    inp0 = inps[0]
    nav0, i0, f_b, omega, dt, _, _, idx, shift, z, _ = inp0.args()
    closed = cfgs[0].loop == "closed"
    C = len(cfgs)
    cfg0 = cfgs[0]
    meas = inp0.meas
    tr = prep.track(cfg0.gps_solution)
    t = prep.t
    sc = prep._scored(cfg0.gps_solution)
    # outages (configured and the track's own gaps while filtering): max error inside
    natural = [(a, b) for a, b in tr.outages() if b > t[i0] and a < t[-1]]
    windows = []
    for a, b in meas.outages + natural:
        lo_i, hi_i = int(np.searchsorted(t, a, "left")), int(np.searchsorted(t, b, "right"))
        if hi_i > lo_i:
            windows.append(slice(lo_i, hi_i))
    worst: list[float | None] = [None] * C
    if len(cfgs) >= MIN_BATCH:
        P0 = np.stack([i.P0_diag for i in inps])
        qc = np.stack([i.qc_diag for i in inps])
        R = np.stack([i.R_diag for i in inps])
        # scored in the kernel (running sums in sample order, as _score_core): no per-sample
        # output but the scored horizontal errors (the percentile) and, for the withheld
        # epochs, the north and east tracks
        flags = np.zeros(t.size, dtype=np.int64)
        flags[sc] = SCORED
        for sl in windows:
            flags[sl] |= IN_OUTAGE
        res = run_lkf_batch(nav0, i0, f_b, omega, dt, P0, qc, idx, shift, z, R,
                            closed_loop=closed, out=out,
                            record="ne" if prep.ref_kind == "carrier_phase" else "none",
                            scoring=Scoring(flags, prep.ref, prep.ref_psi))
        assert res.e_h is not None and res.acc is not None
        e_h, acc = res.e_h, res.acc  # (ns, C), (C, N_ACC)
        if windows:
            for r in np.flatnonzero(acc[:, 9] >= 0.0).tolist():
                worst[r] = float(acc[r, 9])
    else:  # too few to fill a block: run_lkf each (the same numbers), scored the same way
        one: Any = run_lkf  # (the 11 positional inputs of FilterInputs.args)
        res = _stack([one(*i.args(), closed_loop=closed) for i in inps])
        nav, P_ne = res.nav, res.P_ne  # (5, C, n), (2, C, n)
        # one pass of a kernel over the scored samples (the sums of the batched kernel)
        e_h_c = np.empty((C, sc.size))
        acc = np.empty((C, 9))
        _score_core(nav, P_ne, np.ascontiguousarray(sc, dtype=np.int64), prep.ref,
                    prep.ref_psi, e_h_c, acc)
        e_h = e_h_c
        for sl in windows:
            e_w = np.hypot(nav[0, :, sl] - prep.ref[sl, 0], nav[1, :, sl] - prep.ref[sl, 1])
            fin_w = np.isfinite(e_w)
            w_max = np.max(np.where(fin_w, e_w, -np.inf), axis=1)
            for r in np.flatnonzero(fin_w.any(axis=1)).tolist():
                worst[r] = max(worst[r] or 0.0, float(w_max[r]))
    h_rms: list[float | None] = [None] * C
    h_p95: list[float | None] = [None] * C
    h_max: list[float | None] = [None] * C
    psi_rms: list[float | None] = [None] * C
    v_rms: list[float | None] = [None] * C
    p95 = np.empty(C)
    _p95_columns(e_h, C, p95)
    for r in range(C):
        if acc[r, 1] > 0:
            h_rms[r] = math.sqrt(acc[r, 0] / acc[r, 1])
            h_max[r] = float(acc[r, 2])
            h_p95[r] = float(p95[r])
        if acc[r, 4] > 0:
            psi_rms[r] = math.sqrt(acc[r, 3] / acc[r, 4])
        if acc[r, 6] > 0:
            v_rms[r] = math.sqrt(acc[r, 5] / acc[r, 6])
    within = [float(acc[r, 7] / acc[r, 8]) if acc[r, 8] > 0 else None for r in range(C)]
    # NIS against chi^2 bounds of each update's dimension
    nis_t = np.ascontiguousarray(res.nis.T)  # (C, m)
    dof = meas.dof
    nis_ratio: list[float | None] = [None] * C
    frac: list[float | None] = [None] * C
    okn = np.isfinite(nis_t) & (dof > 0)
    if (okn == okn[:1]).all():
        if np.any(okn[0]):
            v, d = nis_t[:, okn[0]], dof[okn[0]]
            lo, hi = prep._chi2_bounds(d)
            md = np.mean(d)
            out_95 = np.count_nonzero((v < lo) | (v > hi), axis=1)
            # the mean row by row: a 2-D reduction may sum in another order than a 1-D one
            nis_ratio = [float(np.mean(v[r]) / md) for r in range(C)]
            frac = [float(x) / v.shape[1] for x in out_95]
    else:
        for r in range(C):
            if np.any(okn[r]):
                v, d = nis_t[r, okn[r]], dof[okn[r]]
                lo, hi = prep._chi2_bounds(d)
                nis_ratio[r] = float(np.mean(v) / np.mean(d))
                frac[r] = float(np.mean((v < lo) | (v > hi)))
    # innovation log-likelihood (the diagonal log det, as innovation_log_likelihood)
    ll: list[float | None] = [None] * C
    ok = np.isfinite(nis_t)
    innov_t = np.ascontiguousarray(np.moveaxis(res.innov, 2, 0))  # (C, m, 5)
    S_t = np.ascontiguousarray(np.moveaxis(res.S_diag, 2, 0))
    for r in range(C):
        if not np.any(ok[r]):
            continue
        obs = np.isfinite(innov_t[r][ok[r]])
        d = np.sum(obs, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            logdet = np.sum(np.where(obs, np.log(np.where(obs, S_t[r][ok[r]], 1.0)), 0.0),
                            axis=1)
        val = -0.5 * float(np.sum(logdet + nis_t[r][ok[r]] + d * LOG_2PI))
        ll[r] = val if np.isfinite(val) else None
    rows = []
    for r in range(C):
        wh, wh_fwd = prep._withheld(cfgs[r], meas, res.nav_of(r), None)
        rows.append({
            "withheld_rms_m": wh,
            "withheld_forward_rms_m": wh_fwd,
            "horizontal_rms_m": h_rms[r],
            "horizontal_p95_m": h_p95[r],
            "horizontal_max_m": h_max[r],
            "heading_rms_deg": psi_rms[r],
            "velocity_rms_m_s": v_rms[r],
            "outage_max_error_m": worst[r],
            "nis_mean_over_dof": nis_ratio[r],
            "nis_fraction_outside_95": frac[r],
            "within_2_sigma": within[r],
            "log_likelihood": ll[r],
            "n_updates": int(meas.idx.size),
        })
    return rows, res


@njit(cache=True)
def _score_core(nav, P_ne, sc, ref, ref_psi, e_h_out, acc) -> None:
    """One pass over the scored samples of every configuration: the horizontal errors into
    ``e_h_out`` (C, ns) (NaN where the reference is), and per configuration in ``acc`` (C, 9):
    sum and count of e_h^2 where finite, max e_h, sum and count of the heading error^2 (deg)
    and of the velocity error^2 there, and the counts of |error / sigma| <= 2 and of usable
    north/east sigmas (``PreparedRecording.score``'s figures)."""
    C = nav.shape[1]
    ns = sc.shape[0]
    deg = 180.0 / math.pi
    two_pi = 2.0 * math.pi
    for c in range(C):
        s_h = 0.0
        n_h = 0
        mx = -1.0
        s_psi = 0.0
        n_psi = 0
        s_v = 0.0
        n_v = 0
        n_in = 0
        n_ok = 0
        for a in range(ns):
            k = sc[a]
            en = nav[0, c, k] - ref[k, 0]
            ee = nav[1, c, k] - ref[k, 1]
            eh = math.sqrt(en * en + ee * ee)
            e_h_out[c, a] = eh
            if math.isfinite(eh):
                s_h += eh * eh
                n_h += 1
                if eh > mx:
                    mx = eh
                x = nav[4, c, k] - ref_psi[k]
                ep = abs(x - two_pi * math.floor((x + math.pi) / two_pi)) * deg
                if math.isfinite(ep):
                    s_psi += ep * ep
                    n_psi += 1
                evn = nav[2, c, k] - ref[k, 2]
                eve = nav[3, c, k] - ref[k, 3]
                ev = math.sqrt(evn * evn + eve * eve)
                if math.isfinite(ev):
                    s_v += ev * ev
                    n_v += 1
            for i in range(2):
                err = en if i == 0 else ee
                sd = math.sqrt(max(P_ne[i, c, k], 0.0))
                if math.isfinite(err) and math.isfinite(sd) and sd > 0.0:
                    n_ok += 1
                    if abs(err / sd) <= 2.0:
                        n_in += 1
        acc[c, 0] = s_h
        acc[c, 1] = n_h
        acc[c, 2] = mx
        acc[c, 3] = s_psi
        acc[c, 4] = n_psi
        acc[c, 5] = s_v
        acc[c, 6] = n_v
        acc[c, 7] = n_in
        acc[c, 8] = n_ok


#: the order-preserving radix of the selection in ``_p95_columns`` (sign, exponent and the
#: top 4 mantissa bits of a non-negative float64)
_RADIX_SHIFT = 48


@njit(cache=True)
def _p95_columns(e_h, n_cols, out) -> None:
    """``np.percentile(x, 95)`` (numpy's "linear" method, its interpolation to the bit) of the
    finite values x of each of the first n_cols rows of ``e_h`` (>= n_cols, ns), NaN when
    none: the two order statistics by a radix selection (the errors are >= 0, so their bits
    sort as the values) instead of a partition of a copy."""
    ns = e_h.shape[1]
    hist = np.zeros(1 << (63 - _RADIX_SHIFT), dtype=np.int64)
    buf = np.empty(ns)
    for c in range(n_cols):
        col = e_h[c]
        bits = col.view(np.int64)
        hist[:] = 0
        n = 0
        for a in range(ns):
            if abs(col[a]) < math.inf:
                hist[bits[a] >> _RADIX_SHIFT] += 1
                n += 1
        if n == 0:
            out[c] = math.nan
            continue
        v = (n - 1) * 0.95  # numpy's virtual index of q = 95 / 100
        lo = int(math.floor(v))
        g = v - math.floor(v)
        r_lo = n - 1 if v >= n - 1 else lo
        r_hi = n - 1 if v >= n - 1 else lo + 1
        below = 0  # values in bins before b_lo
        b = 0
        while below + hist[b] <= r_lo:
            below += hist[b]
            b += 1
        b_lo = b
        cum = below
        while cum + hist[b] <= r_hi:
            cum += hist[b]
            b += 1
        b_hi = b
        m = 0
        for a in range(ns):
            x = col[a]
            if abs(x) < math.inf:
                key = bits[a] >> _RADIX_SHIFT
                if key >= b_lo and key <= b_hi:
                    buf[m] = x
                    m += 1
        sel = np.sort(buf[:m])
        xa = sel[r_lo - below]
        xb = sel[r_hi - below]
        d = xb - xa
        out[c] = xb - d * (1.0 - g) if g >= 0.5 else xa + d * g
