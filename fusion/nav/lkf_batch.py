"""The paper's 5-state LKF (``fusion.nav.kalman``) for many noise settings at once.

Sweeps and tuning run the same measurements with different P0, Qc and R. ``run_lkf_batch`` runs
C such configurations in one kernel call: the inputs (IMU, measurement epochs and values, the
alignment) are shared, the configuration axis is the inner loop, so the predict (eq. 16, 17 and
van Loan's Q, written out on the 15 unique scalars of P as in ``fusion.nav.kalman._lkf_core``)
is a branch-free loop over configurations that the compiler vectorises. Every configuration
does exactly the arithmetic of ``run_lkf`` in the same order (the per-step quantities that do
not depend on the configuration, such as the powers of dt and the small rotation of one step,
are computed once for all), so column c equals ``run_lkf`` with that configuration's P0, Qc and
R bit for bit.

With ``scoring`` the kernel also accumulates a sweep row's error sums per configuration
(``_score_block``) and ``record`` can drop the per-sample outputs.

The configurations run in blocks of ``BLOCK`` (the vectorised inner loop; the last block padded).
The per-sample outputs are one contiguous series per component and configuration (what scoring
across configurations reads), the per-measurement ones have the configuration axis last (see
``LkfBatch``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fusion.nav.kalman import (
    _SIXTH,
    _THIRD,
    _TWENTIETH,
    TRIG_REFRESH_STEPS,
    _prepare,
    _sincos_small,
    _wrap_pi,
)

__all__ = ["IN_OUTAGE", "N_ACC", "SCORED", "LkfBatch", "Scoring", "run_lkf_batch"]

# rows of the state of a block (row r of configuration c at r * BLOCK + c): P's 15 unique
# entries, dx, the reference, cos and sin of the reference heading
_P00, _P01, _P02, _P03, _P04, _P11, _P12, _P13, _P14 = 0, 1, 2, 3, 4, 5, 6, 7, 8
_P22, _P23, _P24, _P33, _P34, _P44 = 9, 10, 11, 12, 13, 14
_D0, _R0, _COS, _SIN = 15, 20, 25, 26
N_ROWS = 27
#: configurations per block: the vectorised inner loop (a multiple of the SIMD width)
BLOCK = 16


@dataclass
class LkfBatch:
    """What ``run_lkf_batch`` produces for C configurations.

    nav (5, C, n): the fused state, one contiguous series per component and configuration
    (``nav_of(c)`` is run_lkf's (n, 5) ``nav`` as a view); P_ne (2, C, n): the north and east
    variances (``P_diag[:, :2]`` of run_lkf); innov, S_diag (m, 5, C); nis (m, C);
    meas_applied (m,) (the same for every configuration). ``nav_all``/``P_ne_all`` hold whole
    blocks (the padding of the last block after column C).
    """

    nav_all: NDArray[np.float64]
    P_ne_all: NDArray[np.float64]
    innov: NDArray[np.float64]
    S_diag: NDArray[np.float64]
    nis: NDArray[np.float64]
    meas_applied: NDArray[np.bool_]
    start: int
    closed_loop: bool
    #: with ``scoring``: the horizontal errors at the scored samples (C padded to whole
    #: blocks, ns) and the running sums (C, N_ACC) of ``_score_block``
    e_h: NDArray[np.float64] | None = None
    acc: NDArray[np.float64] | None = None

    @property
    def n_configs(self) -> int:
        return int(self.nis.shape[1])

    @property
    def nav(self) -> NDArray[np.float64]:
        return self.nav_all[:, :self.n_configs]

    @property
    def P_ne(self) -> NDArray[np.float64]:  # noqa: N802 (the filter's symbol)
        return self.P_ne_all[:, :self.n_configs]

    def nav_of(self, c: int) -> NDArray[np.float64]:
        return self.nav_all[:, c, :].T


@njit(cache=True)
def _batch_update(st, c0, j, k, mo, obs, f_b, omega, meas_shift, meas_z, meas_R, closed_loop,
                  innov, S_diag, nis, pack_i, pack_j, W, dxa, dx0, nu, kg, col) -> int:
    """The updates of measurement j at sample k for the block of configurations c0.. (the
    arithmetic of ``_lkf_core``'s updates); returns -1 or the configuration that failed."""
    for c in range(BLOCK):
        cc = c0 + c
        for q in range(15):
            W[pack_i[q], pack_j[q]] = st[(q) * BLOCK + c]
            W[pack_j[q], pack_i[q]] = st[(q) * BLOCK + c]
        for i in range(5):
            dxa[i] = st[(_D0 + i) * BLOCK + c]
        e4 = st[(_R0 + 4) * BLOCK + c] + dxa[4]
        ce = math.cos(e4)
        se = math.sin(e4)
        rate2 = ce * f_b[k, 0] - se * f_b[k, 1]  # eq. (14)
        rate3 = se * f_b[k, 0] + ce * f_b[k, 1]
        shift = meas_shift[j]
        for a in range(mo):
            i = obs[a]
            if i == 0:
                rate = st[(_R0 + 2) * BLOCK + c] + dxa[2]
            elif i == 1:
                rate = st[(_R0 + 3) * BLOCK + c] + dxa[3]
            elif i == 2:
                rate = rate2
            elif i == 3:
                rate = rate3
            else:
                rate = omega[k]
            est = e4 if i == 4 else st[(_R0 + i) * BLOCK + c] + dxa[i]
            v = meas_z[j, i] + rate * shift - est
            if i == 4:
                v = _wrap_pi(v)
            nu[a] = v
            innov[j, i, cc] = v
            S_diag[j, i, cc] = W[i, i] + meas_R[j, i, cc]
        for i in range(5):
            dx0[i] = dxa[i]
        acc_nis = 0.0
        for a in range(mo):
            i = obs[a]
            r = meas_R[j, i, cc]
            s_a = W[i, i] + r
            if not s_a > 0.0:
                return cc
            v = nu[a] - (dxa[i] - dx0[i])
            acc_nis += v * v / s_a
            for p in range(5):
                col[p] = W[p, i]
                kg[p] = col[p] / s_a
            for p in range(5):
                dxa[p] += kg[p] * v
            for p in range(5):  # Joseph form, as _lkf_core
                for q in range(p, 5):
                    val = W[p, q] - kg[p] * col[q] - col[p] * kg[q] + s_a * kg[p] * kg[q]
                    W[p, q] = val
                    W[q, p] = val
        nis[j, cc] = acc_nis
        for q in range(15):
            st[(q) * BLOCK + c] = W[pack_i[q], pack_j[q]]
        if closed_loop:
            for i in range(5):
                st[(_R0 + i) * BLOCK + c] += dxa[i]
                st[(_D0 + i) * BLOCK + c] = 0.0
        else:
            for i in range(5):
                st[(_D0 + i) * BLOCK + c] = dxa[i]
    return -1


@njit(cache=True)
def _batch_predict(st, h, fx, fy, w, q, nb) -> None:
    """One predict (eq. 16, 17, van Loan Q) and mechanisation step of a block of BLOCK
    configurations. ``st`` (N_ROWS * BLOCK,) row-major: row r of configuration c at
    ``r * BLOCK + c``; ``q`` (5 * BLOCK,) the same for Qc. The flat index with the constant
    BLOCK lets the compiler prove the rows apart, so the branch-free loop over the block is
    vectorised (a 2-D index has a run-time stride and is not)."""
    hh = h * h
    h3 = hh * h
    t2 = 0.5 * hh
    t3 = h3 * _THIRD
    t3s = h3 * _SIXTH
    t4 = 0.125 * hh * hh
    t5 = hh * h3 * _TWENTIETH
    ca, sa = _sincos_small(0.5 * w * h)
    cb = ca * ca - sa * sa
    sb = 2.0 * sa * ca
    for c in range(nb):  # nb = BLOCK, a run-time trip count: the loop stays a loop
        q0 = q[0 * BLOCK + c]
        q1 = q[1 * BLOCK + c]
        q2 = q[2 * BLOCK + c]
        q3 = q[3 * BLOCK + c]
        q4 = q[4 * BLOCK + c]
        co = st[(_COS) * BLOCK + c]
        si = st[(_SIN) * BLOCK + c]
        b1 = -(si * fx + co * fy)
        b2 = co * fx - si * fy
        g1 = b1 * h
        g2 = b2 * h
        u11 = b1 * b1 * q4
        u22 = b2 * b2 * q4
        u12 = b1 * b2 * q4
        p00 = st[(_P00) * BLOCK + c]
        p01 = st[(_P01) * BLOCK + c]
        p02 = st[(_P02) * BLOCK + c]
        p03 = st[(_P03) * BLOCK + c]
        p04 = st[(_P04) * BLOCK + c]
        p11 = st[(_P11) * BLOCK + c]
        p12 = st[(_P12) * BLOCK + c]
        p13 = st[(_P13) * BLOCK + c]
        p14 = st[(_P14) * BLOCK + c]
        p22 = st[(_P22) * BLOCK + c]
        p23 = st[(_P23) * BLOCK + c]
        p24 = st[(_P24) * BLOCK + c]
        p33 = st[(_P33) * BLOCK + c]
        p34 = st[(_P34) * BLOCK + c]
        p44 = st[(_P44) * BLOCK + c]
        d2 = st[(_D0 + 2) * BLOCK + c]
        d3 = st[(_D0 + 3) * BLOCK + c]
        d4 = st[(_D0 + 4) * BLOCK + c]
        st[(_D0) * BLOCK + c] = st[(_D0) * BLOCK + c] + h * d2
        st[(_D0 + 1) * BLOCK + c] = st[(_D0 + 1) * BLOCK + c] + h * d3
        st[(_D0 + 2) * BLOCK + c] = d2 + g1 * d4
        st[(_D0 + 3) * BLOCK + c] = d3 + g2 * d4
        a00 = p00 + h * p02
        a01 = p01 + h * p12
        a02 = p02 + h * p22
        a03 = p03 + h * p23
        a04 = p04 + h * p24
        a11 = p11 + h * p13
        a12 = p12 + h * p23
        a13 = p13 + h * p33
        a14 = p14 + h * p34
        a22 = p22 + g1 * p24
        a23 = p23 + g1 * p34
        a24 = p24 + g1 * p44
        a33 = p33 + g2 * p34
        a34 = p34 + g2 * p44
        st[(_P00) * BLOCK + c] = a00 + h * a02 + (q0 * h + q2 * t3 + u11 * t5)
        st[(_P01) * BLOCK + c] = a01 + h * a03 + u12 * t5
        st[(_P11) * BLOCK + c] = a11 + h * a13 + (q1 * h + q3 * t3 + u22 * t5)
        st[(_P02) * BLOCK + c] = a02 + g1 * a04 + (q2 * t2 + u11 * t4)
        st[(_P12) * BLOCK + c] = a12 + g1 * a14 + u12 * t4
        st[(_P22) * BLOCK + c] = a22 + g1 * a24 + (q2 * h + u11 * t3)
        st[(_P03) * BLOCK + c] = a03 + g2 * a04 + u12 * t4
        st[(_P13) * BLOCK + c] = a13 + g2 * a14 + (q3 * t2 + u22 * t4)
        st[(_P23) * BLOCK + c] = a23 + g2 * a24 + u12 * t3
        st[(_P33) * BLOCK + c] = a33 + g2 * a34 + (q3 * h + u22 * t3)
        st[(_P04) * BLOCK + c] = a04 + b1 * q4 * t3s
        st[(_P14) * BLOCK + c] = a14 + b2 * q4 * t3s
        st[(_P24) * BLOCK + c] = a24 + b1 * q4 * t2
        st[(_P34) * BLOCK + c] = a34 + b2 * q4 * t2
        st[(_P44) * BLOCK + c] = p44 + q4 * h
        # strapdown reference, Fig. 6
        r2 = st[(_R0 + 2) * BLOCK + c]
        r3 = st[(_R0 + 3) * BLOCK + c]
        cm = co * ca - si * sa
        sm = si * ca + co * sa
        vn = r2 + (cm * fx - sm * fy) * h
        ve = r3 + (sm * fx + cm * fy) * h
        st[(_R0) * BLOCK + c] = st[(_R0) * BLOCK + c] + 0.5 * (r2 + vn) * h
        st[(_R0 + 1) * BLOCK + c] = st[(_R0 + 1) * BLOCK + c] + 0.5 * (r3 + ve) * h
        st[(_R0 + 2) * BLOCK + c] = vn
        st[(_R0 + 3) * BLOCK + c] = ve
        st[(_R0 + 4) * BLOCK + c] = st[(_R0 + 4) * BLOCK + c] + w * h
        st[(_COS) * BLOCK + c] = co * cb - si * sb
        st[(_SIN) * BLOCK + c] = si * cb + co * sb

#: running sums per configuration of the in-kernel scoring (see ``_score_block``)
N_ACC = 10
SCORED, IN_OUTAGE = 1, 2


#: scored samples whose errors a block keeps (sample-major, as the state) before storing them
#: configuration-major in e_h_out
E_TILE = 256


@njit(cache=True)
def _flush_tile(e_tile, e_h_out, c0, a0, na) -> None:
    """The errors of the scored samples a0 .. a0 + na - 1 of a block from its tile to
    e_h_out (C, ns): one contiguous run per configuration."""
    for c in range(BLOCK):
        for a in range(na):
            e_h_out[c0 + c, a0 + a] = e_tile[a * BLOCK + c]


@njit(cache=True)
def _score_block(sa, st, k, fl, a, ref, ref_psi, e_tile, nb) -> None:
    """Sample k of a block (the state in ``st``) into its running sums ``sa`` (N_ACC * BLOCK,
    row r of configuration c at ``r * BLOCK + c``): ``PreparedRecording.score``'s figures in
    sample order. When ``fl`` has SCORED (the a-th scored sample): its horizontal error into
    ``e_tile[a * BLOCK + c]``, sum and count of e_h^2 where finite (rows 0, 1), max e_h (2), sum
    and count of the heading error^2 in degrees (3, 4) and of the velocity error^2 (5, 6) there,
    the counts of |error / sigma| <= 2 and of usable north/east sigmas (7, 8); when it has
    IN_OUTAGE, the max of the finite horizontal errors (hypot) in the outages (9, -1: none).
    Branch-free over the block (a skipped term adds 0.0 to a sum >= 0: the same bits)."""
    inf = math.inf
    two_pi = 2.0 * math.pi
    deg = 180.0 / math.pi
    rn = ref[k, 0]
    re = ref[k, 1]
    if fl & SCORED:
        rvn = ref[k, 2]
        rve = ref[k, 3]
        rpsi = ref_psi[k]
        for c in range(nb):
            en = st[_R0 * BLOCK + c] + st[_D0 * BLOCK + c] - rn
            ee = st[(_R0 + 1) * BLOCK + c] + st[(_D0 + 1) * BLOCK + c] - re
            eh = math.sqrt(en * en + ee * ee)
            e_tile[a * BLOCK + c] = eh
            fin = abs(eh) < inf
            sa[0 * BLOCK + c] += eh * eh if fin else 0.0
            sa[1 * BLOCK + c] += 1.0 if fin else 0.0
            mx = sa[2 * BLOCK + c]
            sa[2 * BLOCK + c] = eh if fin and eh > mx else mx
            x = st[(_R0 + 4) * BLOCK + c] + st[(_D0 + 4) * BLOCK + c] - rpsi
            ep = abs(x - two_pi * math.floor((x + math.pi) / two_pi)) * deg
            fp = fin and abs(ep) < inf
            sa[3 * BLOCK + c] += ep * ep if fp else 0.0
            sa[4 * BLOCK + c] += 1.0 if fp else 0.0
            evn = st[(_R0 + 2) * BLOCK + c] + st[(_D0 + 2) * BLOCK + c] - rvn
            eve = st[(_R0 + 3) * BLOCK + c] + st[(_D0 + 3) * BLOCK + c] - rve
            ev = math.sqrt(evn * evn + eve * eve)
            fv = fin and abs(ev) < inf
            sa[5 * BLOCK + c] += ev * ev if fv else 0.0
            sa[6 * BLOCK + c] += 1.0 if fv else 0.0
            sd_n = math.sqrt(max(st[_P00 * BLOCK + c], 0.0))
            sd_e = math.sqrt(max(st[_P11 * BLOCK + c], 0.0))
            ok_n = abs(en) < inf and sd_n < inf and sd_n > 0.0
            ok_e = abs(ee) < inf and sd_e < inf and sd_e > 0.0
            sa[8 * BLOCK + c] += (1.0 if ok_n else 0.0) + (1.0 if ok_e else 0.0)
            sa[7 * BLOCK + c] += ((1.0 if ok_n and abs(en / sd_n) <= 2.0 else 0.0)
                                  + (1.0 if ok_e and abs(ee / sd_e) <= 2.0 else 0.0))
    if fl & IN_OUTAGE:
        for c in range(nb):
            en = st[_R0 * BLOCK + c] + st[_D0 * BLOCK + c] - rn
            ee = st[(_R0 + 1) * BLOCK + c] + st[(_D0 + 1) * BLOCK + c] - re
            ew = math.hypot(en, ee)
            if abs(ew) < inf and ew > sa[9 * BLOCK + c]:
                sa[9 * BLOCK + c] = ew


@njit(cache=True)
def _lkf_batch_core(nav0, start, f_b, omega, dt, P0, qb, meas_idx, meas_shift, meas_z, meas_R,
                    closed_loop, st, nav_out, Pd_out, innov, S_diag, nis, applied, flags, ref,
                    ref_psi, e_h_out, acc) -> int:
    """All blocks of BLOCK configurations, one after the other. ``P0`` (5, C), ``qb``
    (C / BLOCK, 5 * BLOCK) Qc per block (row-major as ``st``), ``meas_R`` (m, 5, C); C a
    multiple of BLOCK. Records: nav_out (r, C, n) the first r components of the state (none
    when its last axis is not n), Pd_out (2, C, n) (or not recorded, the same). Scores when
    ``flags`` has n entries (``_score_block``): e_h_out (C, ns), acc (C, N_ACC). Returns -1,
    or j * C + c for the first measurement j whose S was not positive definite in
    configuration c."""
    n = f_b.shape[0]
    n_rec = nav_out.shape[0] if nav_out.shape[2] == n else 0
    rec_p = Pd_out.shape[2] == n
    do_score = flags.shape[0] == n
    sa = np.empty(N_ACC * BLOCK)
    e_tile = np.empty(E_TILE * BLOCK)
    m = meas_idx.shape[0]
    C = P0.shape[1]
    W = np.zeros((5, 5))
    dxa = np.zeros(5)
    dx0 = np.zeros(5)
    obs = np.zeros(5, dtype=np.int64)
    nu = np.zeros(5)
    kg = np.zeros(5)
    col = np.zeros(5)
    pack_i = np.zeros(15, dtype=np.int64)
    pack_j = np.zeros(15, dtype=np.int64)
    q = 0
    for i in range(5):
        for p in range(i, 5):
            pack_i[q] = i
            pack_j[q] = p
            q += 1
    for j in range(m):
        applied[j] = False
        for i in range(5):
            for c in range(C):
                innov[j, i, c] = np.nan
                S_diag[j, i, c] = np.nan
        for c in range(C):
            nis[j, c] = np.nan
    for blk in range(C // BLOCK):
        c0 = blk * BLOCK
        qc = qb[blk]
        for q in range(N_ROWS * BLOCK):
            st[q] = 0.0
        for c in range(BLOCK):
            for i in range(5):
                st[(_R0 + i) * BLOCK + c] = nav0[i]
            st[_P00 * BLOCK + c] = P0[0, c0 + c]
            st[_P11 * BLOCK + c] = P0[1, c0 + c]
            st[_P22 * BLOCK + c] = P0[2, c0 + c]
            st[_P33 * BLOCK + c] = P0[3, c0 + c]
            st[_P44 * BLOCK + c] = P0[4, c0 + c]
        for q in range(N_ACC * BLOCK):
            sa[q] = 0.0
        for c in range(BLOCK):
            sa[2 * BLOCK + c] = -1.0
            sa[9 * BLOCK + c] = -1.0
        a_sc = 0
        for k in range(min(start, n)):
            for c in range(BLOCK):
                for i in range(n_rec):
                    nav_out[i, c0 + c, k] = nav0[i]
                if rec_p:
                    Pd_out[0, c0 + c, k] = P0[0, c0 + c]
                    Pd_out[1, c0 + c, k] = P0[1, c0 + c]
            if do_score and flags[k] != 0:  # the state is nav0 (+ dx = 0) and P0 here
                _score_block(sa, st, k, flags[k], a_sc % E_TILE, ref, ref_psi, e_tile, BLOCK)
                a_sc += flags[k] & SCORED
                if (flags[k] & SCORED) and a_sc % E_TILE == 0:
                    _flush_tile(e_tile, e_h_out, c0, a_sc - E_TILE, E_TILE)
        j = 0
        while j < m and meas_idx[j] < start:
            j += 1
        refresh = 0
        for k in range(start, n):
            while j < m and meas_idx[j] == k:
                mo = 0
                for i in range(5):
                    if not math.isnan(meas_z[j, i]):
                        obs[mo] = i
                        mo += 1
                if mo == 0:
                    j += 1
                    continue
                bad = _batch_update(st, c0, j, k, mo, obs, f_b, omega, meas_shift, meas_z,
                                    meas_R, closed_loop, innov, S_diag, nis, pack_i, pack_j, W,
                                    dxa, dx0, nu, kg, col)
                if bad >= 0:
                    return j * C + bad
                applied[j] = True
                refresh = 0
                j += 1
            if refresh == 0:
                for c in range(BLOCK):
                    st[_COS * BLOCK + c] = math.cos(st[(_R0 + 4) * BLOCK + c])
                    st[_SIN * BLOCK + c] = math.sin(st[(_R0 + 4) * BLOCK + c])
                refresh = TRIG_REFRESH_STEPS
            refresh -= 1
            # records: one contiguous series per component and configuration
            for i in range(n_rec):
                for c in range(BLOCK):
                    nav_out[i, c0 + c, k] = st[(_R0 + i) * BLOCK + c] + st[(_D0 + i) * BLOCK + c]
            if rec_p:
                for c in range(BLOCK):
                    Pd_out[0, c0 + c, k] = st[_P00 * BLOCK + c]
                    Pd_out[1, c0 + c, k] = st[_P11 * BLOCK + c]
            if do_score and flags[k] != 0:
                _score_block(sa, st, k, flags[k], a_sc % E_TILE, ref, ref_psi, e_tile, BLOCK)
                a_sc += flags[k] & SCORED
                if (flags[k] & SCORED) and a_sc % E_TILE == 0:
                    _flush_tile(e_tile, e_h_out, c0, a_sc - E_TILE, E_TILE)
            if k == n - 1:
                break
            _batch_predict(st, dt[k], f_b[k, 0], f_b[k, 1], omega[k], qc, BLOCK)
        if do_score:
            _flush_tile(e_tile, e_h_out, c0, a_sc - a_sc % E_TILE, a_sc % E_TILE)
            for c in range(BLOCK):
                for i in range(N_ACC):
                    acc[c0 + c, i] = sa[i * BLOCK + c]
    return -1


@dataclass(frozen=True)
class Scoring:
    """What ``run_lkf_batch`` scores in the kernel: ``flags`` (n,) per sample, SCORED and/or
    IN_OUTAGE bits; ``ref`` (n, >= 4) the reference north, east, v_n, v_e; ``ref_psi`` (n,)
    its heading (rad)."""

    flags: NDArray[np.int64]
    ref: NDArray[np.float64]
    ref_psi: NDArray[np.float64]


def _fits(a: NDArray | None, shape: tuple[int, ...], dtype: type = np.float64) -> bool:
    return (a is not None and a.shape == shape and a.dtype == dtype
            and bool(a.flags.c_contiguous) and bool(a.flags.writeable))


def run_lkf_batch(nav0: NDArray, start: int, f_b_m_s2: NDArray, omega_z_rad_s: NDArray,
                  dt_s: NDArray, P0_diag: NDArray, qc_diag: NDArray, meas_idx: NDArray,
                  meas_shift_s: NDArray, meas_z: NDArray, meas_R_diag: NDArray,
                  closed_loop: bool = True, out: LkfBatch | None = None,
                  record: str = "all", scoring: Scoring | None = None) -> LkfBatch:
    """``run_lkf`` for C configurations at once: ``P0_diag`` (C, 5), ``qc_diag`` (C, 5) and
    ``meas_R_diag`` (C, m, 5) per configuration, everything else shared (as ``run_lkf``).

    ``record``: the per-sample outputs written: "all" (nav and P_ne), "ne" (nav's north and
    east only, no P_ne) or "none" (empty along the sample axis). ``scoring``: score in the
    kernel against a reference (``Scoring``): ``e_h`` and ``acc`` of the result.

    ``out``: an earlier batch whose arrays are overwritten when their shapes fit. Raises
    ``ProcessingError`` naming the configuration whose innovation covariance was not positive
    definite (``run_lkf`` of that configuration raises the same).
    """
    P0 = np.asarray(P0_diag, dtype=np.float64)
    qc = np.asarray(qc_diag, dtype=np.float64)
    R = np.asarray(meas_R_diag, dtype=np.float64)
    if P0.ndim != 2 or P0.shape[1] != 5 or qc.shape != P0.shape or R.ndim != 3 \
            or R.shape[0] != P0.shape[0] or R.shape[2] != 5:
        raise ValueError(f"P0_diag and qc_diag must be (C, 5) and meas_R_diag (C, m, 5); got "
                         f"{P0.shape}, {qc.shape}, {R.shape}")
    C = P0.shape[0]
    if C == 0:
        raise ValueError("no configuration to run")
    # the boundary checks of run_lkf (on the first configuration), then the settings of all
    args = _prepare(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0[0], qc[0], meas_idx,
                    meas_shift_s, meas_z, R[0])
    nav0_a, start, f_b, omega, dt, _, _, idx, shift, z, _ = args
    if not (np.isfinite(P0).all() and np.isfinite(qc).all() and (P0 > 0.0).all()
            and (qc >= 0.0).all()):
        c = int(np.flatnonzero(~(np.isfinite(P0) & np.isfinite(qc) & (P0 > 0.0)
                                 & (qc >= 0.0)).all(axis=1))[0])
        raise ValueError(f"configuration {c}: P0_diag must be finite and > 0 and qc_diag "
                         f"finite and >= 0, got {P0[c]}, {qc[c]}")
    if R.shape[1] != idx.shape[0]:
        raise ValueError(f"meas_R_diag has {R.shape[1]} measurements, meas_idx {idx.shape[0]}")
    with np.errstate(invalid="ignore"):
        bad = ~np.isnan(z)[None] & ~((R > 0.0) & np.isfinite(R))
    if bad.any():
        from fusion.nav.kalman import _check_measurements

        c = int(np.argwhere(bad)[0][0])
        try:
            _check_measurements(f_b.shape[0], idx, shift, z, np.ascontiguousarray(R[c]))
        except ValueError as exc:
            raise ValueError(f"configuration {c}: {exc}") from exc
    n, m = omega.shape[0], idx.shape[0]
    nb = -(-C // BLOCK)
    cp = nb * BLOCK
    if record not in ("all", "ne", "none"):
        raise ValueError(f"record must be 'all', 'ne' or 'none', got {record!r}")
    nav_shape = (5, cp, n) if record == "all" else (2, cp, n) if record == "ne" else (5, cp, 0)
    p_shape = (2, cp, n) if record == "all" else (2, cp, 0)
    if out is not None and all((
            _fits(out.nav_all, nav_shape), _fits(out.P_ne_all, p_shape),
            _fits(out.innov, (m, 5, C)), _fits(out.S_diag, (m, 5, C)), _fits(out.nis, (m, C)),
            _fits(out.meas_applied, (m,), np.bool_))):
        res = out
        res.start, res.closed_loop = start, bool(closed_loop)
    else:
        res = LkfBatch(nav_all=np.empty(nav_shape), P_ne_all=np.empty(p_shape),
                       innov=np.empty((m, 5, C)), S_diag=np.empty((m, 5, C)),
                       nis=np.empty((m, C)), meas_applied=np.empty(m, dtype=np.bool_),
                       start=start, closed_loop=bool(closed_loop))
    # whole blocks: the last one padded with copies of the last configuration
    pad = np.r_[np.arange(C), np.full(cp - C, C - 1)]
    if cp == C:
        innov, S_diag, nis = res.innov, res.S_diag, res.nis
    else:
        innov, S_diag, nis = np.empty((m, 5, cp)), np.empty((m, 5, cp)), np.empty((m, cp))
    qb = np.ascontiguousarray(qc[pad].reshape(nb, BLOCK, 5).transpose(0, 2, 1)
                              ).reshape(nb, 5 * BLOCK)
    st = np.empty(N_ROWS * BLOCK)
    if scoring is None:
        flags, ref, ref_psi = np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0)
        e_h, acc = np.zeros((0, 0)), np.zeros((0, N_ACC))
    else:
        if scoring.flags.shape != (n,) or scoring.ref.shape[0] != n \
                or scoring.ref_psi.shape != (n,):
            raise ValueError(f"scoring arrays must have the {n} samples")
        flags = np.ascontiguousarray(scoring.flags, dtype=np.int64)
        ref = np.ascontiguousarray(scoring.ref[:, :4], dtype=np.float64)
        ref_psi = np.ascontiguousarray(scoring.ref_psi, dtype=np.float64)
        e_h = np.empty((cp, int(np.count_nonzero(flags & SCORED))))
        acc = np.empty((cp, N_ACC))
    bad_jc = _lkf_batch_core(nav0_a, start, f_b, omega, dt, np.ascontiguousarray(P0[pad].T),
                             qb, idx, shift, z,
                             np.ascontiguousarray(R[pad].transpose(1, 2, 0)), bool(closed_loop),
                             st, res.nav_all, res.P_ne_all, innov, S_diag, nis,
                             res.meas_applied, flags, ref, ref_psi, e_h, acc)
    if bad_jc >= 0:
        from fusion.errors import ProcessingError

        j, c = divmod(int(bad_jc), cp)
        raise ProcessingError(f"innovation covariance not positive definite at measurement "
                              f"{j} (sample {idx[j]}) in configuration {c}")
    if cp != C:
        res.innov[...] = innov[..., :C]
        res.S_diag[...] = S_diag[..., :C]
        res.nis[...] = nis[..., :C]
    if scoring is not None:
        res.e_h, res.acc = e_h, acc[:C]
    else:
        res.e_h = res.acc = None
    return res
