"""Augmented error-state filter: the paper's conclusion carried out (sensor errors as states,
EKF, car constraints, smoothing, lever arm).

State (error = true - estimate, as eq. (10) ``dx = x - x*``)::

    dx = [dp_n, dp_e, dv_n, dv_e, dpsi, db_ax, db_ay, db_gz (, ds_gz, ds_ax)]

Sensor model (bias = additive error of the measurement, scale factor = relative error)::

    f_x,meas = (1 + s_ax) f_x + b_ax,   f_y,meas = f_y + b_ay,   w_meas = (1 + s_gz) w + b_gz

and the corrected inputs used by the strapdown (``fusion.nav.strapdown.mechanise_step``, eq. 3/14)
are ``f_x = (f_x,meas - b_ax^) / (1 + s_ax^)``, ``f_y = f_y,meas - b_ay^``,
``w = (w_meas - b_gz^) / (1 + s_gz^)``. Then ``f_true - f_corr = -(db + ds f)`` to first order,
so the continuous error dynamics (eq. 16 extended) are::

    dp'  = dv
    dv'  = [-f_e, f_n]^T dpsi - C_b^n(psi) [db_ax + ds_ax f_x, db_ay]^T + w_a
    dpsi' = -db_gz - ds_gz w + w_g
    db'  = -db / tau + w_b          (Gauss-Markov, q = 2 sigma^2 / tau)
    db'  = w_b                       (random walk,  q = sigma^2 / tau: sigma reached after tau)
    ds'  = w_s                       (random constant with a slow walk: sigma^2 / 3600 s)

``w_a``, ``w_g``: accelerometer / gyro white noise (velocity / angle random walk), the
"physical" Q; a small white noise on position keeps the prior covariance positive definite for
the smoother. The sign test of ``-C db`` is in tests/fusion/test_augmented.py (a known bias is
recovered with its sign).

Inputs: IMU samples are instantaneous values, and ``mechanise_step`` holds the inputs of sample k
over [k, k+1]. That rectangle rule delays the heading by half a sample in turns (20 ms at
25 Hz: 0.26 deg heading RMS and 2.8 cm instead of 1.1 cm on the shared sample, 4 s updates + RTS).
With ``interval_mean_inputs`` (default) the mechanisation gets the trapezoidal interval means
``(x_k + x_{k+1}) / 2``.

Discretisation per IMU interval h (F is not nilpotent with the Gauss-Markov terms)::

    Phi = I + F h + F^2 h^2/2 + F^3 h^3/6
    Q   = Qc h + (F Qc + Qc F^T) h^2/2 + (F^2 Qc + 2 F Qc F^T + Qc F^2T) h^3/6

the third-order series of van Loan's integral (checked against ``scipy.linalg.expm``).

Observations
------------
* GPS (eq. 18, 19): position of the antenna centre ``p + C_b^n(psi) l_b`` (lever arm ``l_b``),
  H with the dpsi column ``dC/dpsi l_b``; velocity ``v + w dC/dpsi l_b``; baseline heading psi.
  The fix was taken ``meas_shift_s`` before its IMU sample and is moved forward with the current
  rates (as ``fusion.nav.kalman``).
* NHC: zero lateral body velocity ``v_y^b = -sin(psi) v_n + cos(psi) v_e = 0`` every
  ``nhc_every_s`` while moving (H = [0, 0, -sin psi, cos psi, -v_x^b, 0...]).
* ZUPT: ``v = 0`` while the IMU test of ``fusion.nav.models.constraints.detect_standstill`` says
  standing and the filter's speed is below ``zupt_max_speed_m_s``, every ``zupt_every_s``; with
  it a zero yaw-rate update: the mean raw gyro z over the last ``zupt_every_s`` observes b_gz.
Updates are batch per epoch, Cholesky solve, Joseph form; P is symmetrised after every predict
and update.

EKF versus LKF (``formulation``)
--------------------------------
``"ekf"`` is the closed-loop error-state filter: after every update the estimate is fed back
into the strapdown reference AND into the sensor corrections used for the following samples,
and the error state is reset to zero. F, Phi and H are therefore evaluated at the corrected
estimate at every step, and the predicted total state is the mechanisation of the corrected
estimate: this is exactly the extended Kalman filter on the total state (prediction
``x^-_{k+1} = f(x^+_k)``, Jacobians at ``x^+_k`` / ``x^-_k``, update ``x += K (z - h(x^-))``),
written in error coordinates; the only difference to a textbook total-state EKF is the
reset Jacobian (identity here, exact for additive errors). A separate total-state
implementation would compute the same numbers, so none is provided.
``"lkf"`` is the paper's choice: the error state is linearised about the free-running INS
(no feedback into the reference nor into the sensors); ``nav = ref + dx``. It is the linearised
KF in the strict sense (H at the reference, ``nu = z - h(ref) - H dx``) and degrades when the
INS drifts far from the truth.

Smoothing: the RTS of ``fusion.nav.models.rts.rts_smooth_total`` on total states about the stored
reference (closed-loop resets handled), in ``_rts_aug_core``: the forward pass keeps each
predict's linearisation point and, at the samples with an update only, the packed posterior and
the prior state; the backward pass recomputes Phi_k, Q_k, the priors and the posteriors between
updates with the forward's own code (the same numbers), one stretch between updates at a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fusion.errors import ProcessingError
from fusion.nav.models.constraints import detect_standstill
from fusion.nav.models.settings import AugmentedSettings
from fusion.nav.nblinalg import chol_solve as _solve2
from fusion.nav.nblinalg import cholesky as _chol2
from fusion.nav.strapdown import mechanise_step

__all__ = ["STATE_NAMES", "AugmentedResult", "discretise", "error_dynamics", "run_augmented"]

STATE_NAMES = ("dp_n_m", "dp_e_m", "dv_n_m_s", "dv_e_m_s", "dpsi_rad", "db_ax_m_s2",
               "db_ay_m_s2", "db_gz_rad_s", "ds_gz", "ds_ax")


@dataclass
class AugmentedResult:
    """One run of ``run_augmented``; row k of (n, ...) arrays belongs to IMU sample k.

    nav (n, 5) forward fused [p_n, p_e, v_n, v_e, psi] after the updates at k; ref (n, 5) the
    strapdown reference (== nav for "ekf"); P_diag (n, nx) forward posterior variances;
    sensor (n, ns) estimated sensor errors [b_ax, b_ay, b_gz (, s_gz, s_ax)];
    nav_smoothed / sensor_smoothed / P_smoothed_diag: RTS results (None without smoother);
    innov / S_diag (m, 5), nis (m,), meas_applied (m,) per GPS measurement as in
    ``fusion.nav.kalman.LkfResult``; n_nhc / n_zupt / n_yaw_rate: pseudo-measurements applied;
    standstill (n,) the IMU standstill test.
    """

    nav: NDArray[np.float64]
    ref: NDArray[np.float64]
    P_diag: NDArray[np.float64]
    sensor: NDArray[np.float64]
    innov: NDArray[np.float64]
    S_diag: NDArray[np.float64]
    nis: NDArray[np.float64]
    meas_applied: NDArray[np.bool_]
    n_nhc: int
    n_zupt: int
    n_yaw_rate: int
    standstill: NDArray[np.bool_]
    start: int
    settings: AugmentedSettings
    nav_smoothed: NDArray[np.float64] | None = None
    sensor_smoothed: NDArray[np.float64] | None = None
    P_smoothed_diag: NDArray[np.float64] | None = None

    @property
    def state_names(self) -> tuple[str, ...]:
        return STATE_NAMES[: self.P_diag.shape[1]]

    @property
    def bias(self) -> NDArray[np.float64]:
        """(n, 3) forward [b_ax_m_s2, b_ay_m_s2, b_gz_rad_s]."""
        return self.sensor[:, :3]

    @property
    def bias_smoothed(self) -> NDArray[np.float64] | None:
        return None if self.sensor_smoothed is None else self.sensor_smoothed[:, :3]

    @property
    def separation(self) -> NDArray[np.float64] | None:
        """(n, 5) forward minus smoothed nav (heading wrapped), or None."""
        if self.nav_smoothed is None:
            return None
        d = self.nav - self.nav_smoothed
        d[:, 4] = (d[:, 4] + np.pi) % (2 * np.pi) - np.pi
        return d


# ---------------------------------------------------------------------------------- model


@njit(cache=True)
def _fill_F(F, psi, fx, fy, w, beta, nx) -> None:
    """Continuous error dynamics at heading psi, corrected f = (fx, fy), yaw rate w."""
    for i in range(nx):
        for j in range(nx):
            F[i, j] = 0.0
    c = math.cos(psi)
    s = math.sin(psi)
    f_n = c * fx - s * fy  # eq. (14)
    f_e = s * fx + c * fy
    F[0, 2] = 1.0
    F[1, 3] = 1.0
    F[2, 4] = -f_e  # eq. (16)
    F[3, 4] = f_n
    F[2, 5] = -c  # -C_b^n db
    F[2, 6] = s
    F[3, 5] = -s
    F[3, 6] = -c
    F[4, 7] = -1.0
    if nx > 8:
        F[4, 8] = -w
        F[2, 9] = -c * fx
        F[3, 9] = -s * fx
    for i in range(5, nx):
        F[i, i] = -beta[i]


@njit(cache=True)
def _sparse_mul(F, M, out, nx) -> None:
    """out = F @ M skipping the zeros of F."""
    for i in range(nx):
        for j in range(nx):
            out[i, j] = 0.0
        for q in range(nx):
            a = F[i, q]
            if a != 0.0:
                for j in range(nx):
                    out[i, j] += a * M[q, j]


@njit(cache=True)
def _discretise(F, qc, h, nx, Phi, Q, F2, F3, A, FA) -> None:
    """Third-order series of Phi = e^{F h} and van Loan's Q (module docstring)."""
    _sparse_mul(F, F, F2, nx)
    _sparse_mul(F, F2, F3, nx)
    h2 = h * h / 2.0
    h3 = h * h * h / 6.0
    for i in range(nx):
        for j in range(nx):
            Phi[i, j] = F[i, j] * h + F2[i, j] * h2 + F3[i, j] * h3
        Phi[i, i] += 1.0
    # A = F Qc (Qc diagonal)
    for i in range(nx):
        for j in range(nx):
            A[i, j] = F[i, j] * qc[j]
    _sparse_mul(F, A, FA, nx)  # F^2 Qc
    for i in range(nx):
        for j in range(i, nx):
            afat = 0.0  # (A F^T)[i, j] = sum_q A[i, q] F[j, q]
            for q in range(nx):
                afat += A[i, q] * F[j, q]
            v = (A[i, j] + A[j, i]) * h2 + (FA[i, j] + FA[j, i] + 2.0 * afat) * h3
            if i == j:
                v += qc[i] * h
            Q[i, j] = v
            Q[j, i] = v


def error_dynamics(psi_rad: float, f_x_m_s2: float, f_y_m_s2: float, omega_z_rad_s: float,
                   beta_diag: NDArray, n_states: int = 8) -> NDArray[np.float64]:
    """Continuous F (n_states, n_states); ``beta_diag[i]`` = 1/tau of sensor state i (or 0)."""
    F = np.zeros((n_states, n_states))
    _fill_F(F, float(psi_rad), float(f_x_m_s2), float(f_y_m_s2), float(omega_z_rad_s),
            np.ascontiguousarray(beta_diag, dtype=np.float64), n_states)
    return F


def discretise(F: NDArray, qc_diag: NDArray, dt_s: float
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(Phi, Q)`` of the series in the module docstring for Qc = diag(qc_diag)."""
    F = np.ascontiguousarray(F, dtype=np.float64)
    nx = F.shape[0]
    out = [np.empty((nx, nx)) for _ in range(6)]
    _discretise(F, np.ascontiguousarray(qc_diag, dtype=np.float64), float(dt_s), nx, *out)
    return out[0], out[1]


# ---------------------------------------------------------------------------------- core


@njit(cache=True)
def _update(dx, P, H, nu, Rd, mo, nx, S, L, K, col, y, IKH, A) -> float:
    """Batch update with Cholesky solve and Joseph form; returns NIS (-1 if S not PD)."""
    for a in range(mo):
        for b in range(mo):
            acc = 0.0
            for i in range(nx):
                hi = H[a, i]
                if hi != 0.0:
                    for j in range(nx):
                        acc += hi * P[i, j] * H[b, j]
            S[a, b] = acc
        S[a, a] += Rd[a]
    if not _chol2(S, mo, L):
        return -1.0
    for i in range(nx):  # K[i, :] = S^-1 (H P)[:, i]
        for a in range(mo):
            acc = 0.0
            for j in range(nx):
                acc += H[a, j] * P[j, i]
            col[a] = acc
        _solve2(L, mo, col, col)
        for a in range(mo):
            K[i, a] = col[a]
    _solve2(L, mo, nu, y)
    nis = 0.0
    for a in range(mo):
        nis += nu[a] * y[a]
    for i in range(nx):
        acc = 0.0
        for a in range(mo):
            acc += K[i, a] * nu[a]
        dx[i] += acc
    for i in range(nx):
        for p in range(nx):
            acc = 1.0 if i == p else 0.0
            for a in range(mo):
                acc -= K[i, a] * H[a, p]
            IKH[i, p] = acc
    for i in range(nx):
        for p in range(nx):
            acc = 0.0
            for q in range(nx):
                acc += IKH[i, q] * P[q, p]
            A[i, p] = acc
    for i in range(nx):
        for p in range(i, nx):
            acc = 0.0
            for q in range(nx):
                acc += A[i, q] * IKH[p, q]
            for a in range(mo):
                acc += K[i, a] * Rd[a] * K[p, a]
            P[i, p] = acc
            P[p, i] = acc
    return nis


@njit(cache=True)
def _wrap(a: float) -> float:
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@njit(cache=True)
def _corrected(f_b, omega, k, sens, nx):
    """Sensor inputs corrected with the current total sensor-error estimate."""
    fx = f_b[k, 0] - sens[0]
    fy = f_b[k, 1] - sens[1]
    w = omega[k] - sens[2]
    if nx > 8:
        w = w / (1.0 + sens[3])
        fx = fx / (1.0 + sens[4])
    return fx, fy, w


@njit(cache=True)
def _pack(P, out, k, nx) -> None:
    """Upper triangle of the symmetric P into out[k] (row by row)."""
    q = 0
    for i in range(nx):
        for j in range(i, nx):
            out[k, q] = P[i, j]
            q += 1


@njit(cache=True)
def _unpack(pk, k, nx, P) -> None:
    q = 0
    for i in range(nx):
        for j in range(i, nx):
            P[i, j] = pk[k, q]
            P[j, i] = pk[k, q]
            q += 1


@njit(cache=True)
def _predict_P(F, Phi, Q, F2, F3, A, FA, lin, dt, qc, beta, k, nx, P_in, P_out) -> None:
    """The forward's predict from k: Phi_k, Q_k from the stored linearisation point, then
    P_out = Phi P_in Phi^T + Q with the forward's arithmetic (the same numbers)."""
    _fill_F(F, lin[k, 0], lin[k, 1], lin[k, 2], lin[k, 3], beta, nx)
    _discretise(F, qc, dt[k], nx, Phi, Q, F2, F3, A, FA)
    for i in range(nx):
        for p in range(nx):
            acc = 0.0
            for q in range(nx):
                acc += Phi[i, q] * P_in[q, p]
            A[i, p] = acc
    for i in range(nx):
        for p in range(i, nx):
            acc = Q[i, p]
            for q in range(nx):
                acc += A[i, q] * Phi[p, q]
            P_out[i, p] = acc
            P_out[p, i] = acc


@njit(cache=True)
def _fill_segment(ck_P, s, seg_start, seg_end, F, Phi, Q, F2, F3, A, FA, lin, dt, qc, beta, nx,
                  seg) -> None:
    """Posteriors of samples seg_start..seg_end-1 into seg: the checkpoint, then predicts."""
    _unpack(ck_P, s, nx, seg[0])
    for t in range(1, seg_end - seg_start):
        _predict_P(F, Phi, Q, F2, F3, A, FA, lin, dt, qc, beta, seg_start + t - 1, nx,
                   seg[t - 1], seg[t])


@njit(cache=True)
def _rts_aug_core(nav, sens, ck_idx, ck_P, ck_x, n_ck, lin, dt, qc, beta, start, angle_idx,  # noqa: C901
                  seg, x_s, P_s_diag) -> int:
    """RTS over the forward pass (``fusion.nav.models.rts._rts_core``'s equations) without
    stored priors, transitions or per-sample covariances: going back one stretch between
    checkpoints at a time, the posteriors of the stretch are the checkpoint's followed by the
    forward's predicts (recomputed from ``lin`` with the forward's code: the same numbers, the
    posterior equals the prior where nothing was updated), P_prior[k+1] is the predict of
    P_post[k], and x_post is the recorded (nav, sensor) state. ``seg`` holds the longest
    stretch."""
    n = nav.shape[0]
    ns = sens.shape[1]
    nx = 5 + ns
    F = np.zeros((nx, nx))
    Phi = np.eye(nx)
    Q = np.zeros((nx, nx))
    F2 = np.zeros((nx, nx))
    F3 = np.zeros((nx, nx))
    A = np.zeros((nx, nx))
    FA = np.zeros((nx, nx))
    Pp = np.zeros((nx, nx))
    Ps = np.zeros((nx, nx))
    Pn = np.zeros((nx, nx))
    L = np.zeros((nx, nx))
    B = np.zeros((nx, nx))
    C = np.zeros((nx, nx))
    E = np.zeros((nx, nx))
    col = np.zeros(nx)
    dz = np.zeros(nx)
    s = n_ck - 1
    seg_start = ck_idx[s]
    seg_end = n
    _fill_segment(ck_P, s, seg_start, seg_end, F, Phi, Q, F2, F3, A, FA, lin, dt, qc, beta, nx,
                  seg)
    for i in range(nx):
        for j in range(nx):
            Ps[i, j] = seg[n - 1 - seg_start, i, j]
    for i in range(5):
        x_s[n - 1, i] = nav[n - 1, i]
    for i in range(ns):
        x_s[n - 1, 5 + i] = sens[n - 1, i]
    for i in range(nx):
        P_s_diag[n - 1, i] = Ps[i, i]
    for k in range(n - 2, start - 1, -1):
        if k < seg_start:
            s -= 1
            seg_end = seg_start
            seg_start = ck_idx[s]
            _fill_segment(ck_P, s, seg_start, seg_end, F, Phi, Q, F2, F3, A, FA, lin, dt, qc,
                          beta, nx, seg)
        Pk = seg[k - seg_start]
        # P_prior[k+1] = Phi_k P_post[k] Phi_k^T + Q_k (leaves Phi = Phi_k)
        _predict_P(F, Phi, Q, F2, F3, A, FA, lin, dt, qc, beta, k, nx, Pk, Pp)
        if not _chol2(Pp, nx, L):
            return k + 1
        # B = Phi_k P_post[k]; C^T = P_prior[k+1]^-1 B
        for i in range(nx):
            for j in range(nx):
                acc = 0.0
                for q in range(nx):
                    acc += Phi[i, q] * Pk[q, j]
                B[i, j] = acc
        for j in range(nx):
            for i in range(nx):
                col[i] = B[i, j]
            _solve2(L, nx, col, col)
            for i in range(nx):
                C[j, i] = col[i]
        # x_prior[k+1]: the checkpoint's where k+1 was updated, else the posterior
        if k + 1 == seg_end:
            for i in range(nx):
                dz[i] = x_s[k + 1, i] - ck_x[s + 1, i]
        else:
            for i in range(5):
                dz[i] = x_s[k + 1, i] - nav[k + 1, i]
            for i in range(ns):
                dz[5 + i] = x_s[k + 1, 5 + i] - sens[k + 1, i]
        if angle_idx >= 0:
            a = dz[angle_idx]
            dz[angle_idx] = a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))
        for i in range(nx):
            acc = 0.0
            for q in range(nx):
                acc += C[i, q] * dz[q]
            x_s[k, i] = (nav[k, i] if i < 5 else sens[k, i - 5]) + acc
        for i in range(nx):
            for j in range(nx):
                acc = 0.0
                for q in range(nx):
                    acc += C[i, q] * (Ps[q, j] - Pp[q, j])
                E[i, j] = acc
        for i in range(nx):
            for j in range(nx):
                acc = Pk[i, j]
                for q in range(nx):
                    acc += E[i, q] * C[j, q]
                Pn[i, j] = acc
        for i in range(nx):
            for j in range(i):
                a = 0.5 * (Pn[i, j] + Pn[j, i])
                Pn[i, j] = a
                Pn[j, i] = a
        for i in range(nx):
            for j in range(nx):
                Ps[i, j] = Pn[i, j]
            P_s_diag[k, i] = Ps[i, i]
    for k in range(start):
        for i in range(nx):
            x_s[k, i] = x_s[start, i]
            P_s_diag[k, i] = P_s_diag[start, i]
    return -1


@njit(cache=True)
def _aug_core(nav0, start, f_b, omega, dt, P0, qc, beta, meas_idx, meas_shift, meas_z,  # noqa: C901
              meas_R, lever, nhc_on, nhc_every, nhc_min_speed, nhc_R, zupt_mask, zupt_every,
              zupt_R, zupt_max_speed, yaw_on, yaw_z, yaw_R, closed, store,
              nav_out, ref_out, sens_out, Pd_out, innov, S_diag, nis, applied, counts,
              ck_idx, ck_P, ck_x, n_ck, lin) -> int:
    """-1 on success; j >= 0: GPS measurement j had S not PD; <= -2: constraint at -code-2.

    With ``store`` (for the smoother): checkpoints at ``start`` and at every sample with an
    update (GPS or pseudo-measurement): ck_idx (the sample), ck_P (the upper triangle of the
    posterior covariance; P is kept exactly symmetric), ck_x (the total prior state, before the
    updates), their number in n_ck[0]; lin (n, 4) the linearisation point of the predict from
    k (reference heading, corrected f_x, f_y, omega). Between checkpoints nothing changes P but
    the predicts, which ``_rts_aug_core`` repeats from lin with the same code; the posterior
    total state is the recorded nav and sensor estimate.
    """
    n = f_b.shape[0]
    m = meas_idx.shape[0]
    nx = P0.shape[0]
    ns = nx - 5
    ref = nav0.copy()
    sens = np.zeros(ns)  # total sensor-error estimate applied to the inputs (closed loop)
    dx = np.zeros(nx)
    P = np.zeros((nx, nx))
    for i in range(nx):
        P[i, i] = P0[i]
    F = np.zeros((nx, nx))
    Phi = np.eye(nx)
    Q = np.zeros((nx, nx))
    F2 = np.zeros((nx, nx))
    F3 = np.zeros((nx, nx))
    A = np.zeros((nx, nx))
    FA = np.zeros((nx, nx))
    IKH = np.zeros((nx, nx))
    K = np.zeros((nx, 5))
    H = np.zeros((5, nx))
    S = np.zeros((5, 5))
    L = np.zeros((5, 5))
    nu = np.zeros(5)
    Rd = np.zeros(5)
    y = np.zeros(5)
    col = np.zeros(5)
    dx_tmp = np.zeros(nx)
    lx = lever[0]
    ly = lever[1]

    for k in range(min(start, n)):
        nav_out[k, :] = nav0
        ref_out[k, :] = nav0
        sens_out[k, :] = 0.0
        Pd_out[k, :] = P0
        if store:
            for i in range(4):
                lin[k, i] = 0.0

    j = 0
    while j < m and meas_idx[j] < start:
        j += 1
    last_nhc = -(10**9)
    last_zupt = -(10**9)

    xp_k = np.zeros(nx)
    nc = 0
    for k in range(start, n):
        upd_k = k == start  # a checkpoint for the smoother
        if store:
            for i in range(5):
                xp_k[i] = ref[i] + dx[i]
            for i in range(ns):
                xp_k[5 + i] = sens[i] + dx[5 + i]
        # ---------------- GPS updates at k (eq. 18, 19 with lever arm and time shift)
        while j < m and meas_idx[j] == k:
            mo = 0
            for i in range(5):
                if not math.isnan(meas_z[j, i]):
                    mo += 1
            if mo == 0:
                j += 1
                continue
            # linearisation point: the reference (== estimate in closed loop)
            psi = ref[4]
            c = math.cos(psi)
            s = math.sin(psi)
            fx, fy, w = _corrected(f_b, omega, k, sens, nx)
            dl0 = -s * lx - c * ly  # dC/dpsi l
            dl1 = c * lx - s * ly
            cl0 = c * lx - s * ly  # C l
            cl1 = s * lx + c * ly
            a = 0
            for i in range(5):
                if math.isnan(meas_z[j, i]):
                    continue
                for q in range(nx):
                    H[a, q] = 0.0
                if i == 0:
                    h_i = ref[0] + cl0
                    rate = ref[2] + w * dl0
                    H[a, 0] = 1.0
                    H[a, 4] = dl0
                elif i == 1:
                    h_i = ref[1] + cl1
                    rate = ref[3] + w * dl1
                    H[a, 1] = 1.0
                    H[a, 4] = dl1
                elif i == 2:
                    h_i = ref[2] + w * dl0
                    rate = c * fx - s * fy
                    H[a, 2] = 1.0
                    H[a, 4] = -w * cl0
                elif i == 3:
                    h_i = ref[3] + w * dl1
                    rate = s * fx + c * fy
                    H[a, 3] = 1.0
                    H[a, 4] = -w * cl1
                else:
                    h_i = ref[4]
                    rate = w
                    H[a, 4] = 1.0
                v = meas_z[j, i] + rate * meas_shift[j] - h_i
                for q in range(nx):
                    v -= H[a, q] * dx[q]
                if i == 4:
                    v = _wrap(v)
                nu[a] = v
                Rd[a] = meas_R[j, i]
                innov[j, i] = v
                a += 1
            r = _update(dx, P, H, nu, Rd, mo, nx, S, L, K, col, y, IKH, A)
            if r < 0.0:
                return j
            nis[j] = r
            a = 0
            for i in range(5):
                if not math.isnan(meas_z[j, i]):
                    S_diag[j, i] = S[a, a]
                    a += 1
            applied[j] = True
            upd_k = True
            if closed:
                for i in range(5):
                    ref[i] += dx[i]
                for i in range(ns):
                    sens[i] += dx[5 + i]
                for i in range(nx):
                    dx[i] = 0.0
            j += 1
        # ---------------- car pseudo-measurements
        v_n = ref[2] + dx[2]
        v_e = ref[3] + dx[3]
        speed = math.sqrt(v_n * v_n + v_e * v_e)
        standing = zupt_mask[k] and speed < zupt_max_speed
        did = False
        if standing and k - last_zupt >= zupt_every:
            last_zupt = k
            mo = 2
            for q in range(nx):
                H[0, q] = 0.0
                H[1, q] = 0.0
                H[2, q] = 0.0
            H[0, 2] = 1.0
            H[1, 3] = 1.0
            nu[0] = -ref[2] - dx[2]
            nu[1] = -ref[3] - dx[3]
            Rd[0] = zupt_R
            Rd[1] = zupt_R
            if yaw_on:
                # at rest w_meas = b_gz: the mean raw gyro observes the bias state
                H[2, 7] = 1.0
                nu[2] = yaw_z[k] - sens[2] - dx[7]
                Rd[2] = yaw_R
                mo = 3
                counts[2] += 1
            if _update(dx, P, H, nu, Rd, mo, nx, S, L, K, col, y, IKH, A) < 0.0:
                return -k - 2
            counts[1] += 1
            did = True
        elif nhc_on and not zupt_mask[k] and speed > nhc_min_speed \
                and k - last_nhc >= nhc_every:
            last_nhc = k
            psi = ref[4]
            c = math.cos(psi)
            s = math.sin(psi)
            for q in range(nx):
                H[0, q] = 0.0
            H[0, 2] = -s
            H[0, 3] = c
            H[0, 4] = -c * ref[2] - s * ref[3]  # -v_x^b
            v = s * ref[2] - c * ref[3]  # 0 - v_y^b(ref)
            for q in range(nx):
                v -= H[0, q] * dx[q]
            nu[0] = v
            Rd[0] = nhc_R
            if _update(dx, P, H, nu, Rd, 1, nx, S, L, K, col, y, IKH, A) < 0.0:
                return -k - 2
            counts[0] += 1
            did = True
        if did:
            upd_k = True
        if did and closed:
            for i in range(5):
                ref[i] += dx[i]
            for i in range(ns):
                sens[i] += dx[5 + i]
            for i in range(nx):
                dx[i] = 0.0
        # ---------------- record
        for i in range(5):
            nav_out[k, i] = ref[i] + dx[i]
            ref_out[k, i] = ref[i]
        for i in range(ns):
            sens_out[k, i] = sens[i] + dx[5 + i]
        for i in range(nx):
            Pd_out[k, i] = P[i, i]
        if store and upd_k:
            ck_idx[nc] = k
            _pack(P, ck_P, nc, nx)
            for i in range(nx):
                ck_x[nc, i] = xp_k[i]
            nc += 1
            n_ck[0] = nc
        if k == n - 1:
            if store:
                for i in range(4):
                    lin[k, i] = 0.0
            break
        # ---------------- predict to k+1
        h = dt[k]
        fx, fy, w = _corrected(f_b, omega, k, sens, nx)
        _fill_F(F, ref[4], fx, fy, w, beta, nx)
        _discretise(F, qc, h, nx, Phi, Q, F2, F3, A, FA)
        if not closed:
            for i in range(nx):
                acc = 0.0
                for q in range(nx):
                    acc += Phi[i, q] * dx[q]
                dx_tmp[i] = acc
            dx[:] = dx_tmp
        # P = Phi P Phi^T + Q
        for i in range(nx):
            for p in range(nx):
                acc = 0.0
                for q in range(nx):
                    acc += Phi[i, q] * P[q, p]
                A[i, p] = acc
        for i in range(nx):
            for p in range(i, nx):
                acc = Q[i, p]
                for q in range(nx):
                    acc += A[i, q] * Phi[p, q]
                P[i, p] = acc
                P[p, i] = acc
        if store:
            lin[k, 0] = ref[4]
            lin[k, 1] = fx
            lin[k, 2] = fy
            lin[k, 3] = w
        mechanise_step(ref, fx, fy, w, h)
    return -1


# ---------------------------------------------------------------------------------- API


def _check_inputs(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_nav_diag, meas_idx,
                  meas_shift_s, meas_z, meas_R_diag) -> tuple:
    # the same checks as the paper's LKF (one definition of valid inputs)
    from fusion.nav.kalman import PAPER_QC_DIAG, _prepare

    out = _prepare(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_nav_diag, PAPER_QC_DIAG,
                   meas_idx, meas_shift_s, meas_z, meas_R_diag)
    nav0_a, start_i, f_b, omega, dt, P0, _, idx, shift, z, R = out
    return nav0_a, start_i, f_b, omega, dt, P0, idx, shift, z, R


def _noise_model(st: AugmentedSettings) -> tuple[NDArray, NDArray, NDArray]:
    """(P0 of the sensor states, Qc diagonal, beta = 1/tau) for the settings."""
    nx = st.n_states
    qc = np.zeros(nx)
    beta = np.zeros(nx)
    qc[0:2] = st.pos_noise_m_sqrt_hz**2
    qc[2:4] = st.acc_noise_m_s2_sqrt_hz**2
    qc[4] = st.gyro_noise_rad_s_sqrt_hz**2
    sig = np.array([st.acc_bias_sigma_m_s2, st.acc_bias_sigma_m_s2, st.gyro_bias_sigma_rad_s])
    tau = np.array([st.acc_bias_tau_s, st.acc_bias_tau_s, st.gyro_bias_tau_s])
    if st.bias_model == "gauss_markov":
        beta[5:8] = 1.0 / tau
        qc[5:8] = 2.0 * sig**2 / tau
    else:
        qc[5:8] = sig**2 / tau
    # initial sigma: the steady state, or wider (the turn-on bias without a rest phase)
    p0_sig = np.maximum(sig, [st.acc_bias_p0_m_s2, st.acc_bias_p0_m_s2, st.gyro_bias_p0_rad_s])
    p0 = list(p0_sig**2)
    if st.scale_factors:
        sf = np.array([st.gyro_scale_sigma, st.acc_scale_sigma])
        qc[8:10] = sf**2 / 3600.0
        p0 += list(sf**2)
    return np.array(p0), qc, beta


def run_augmented(nav0: NDArray, start: int, f_b_m_s2: NDArray, omega_z_rad_s: NDArray,
                  dt_s: NDArray, P0_nav_diag: NDArray, meas_idx: NDArray,
                  meas_shift_s: NDArray, meas_z: NDArray, meas_R_diag: NDArray,
                  settings: AugmentedSettings | None = None, *,
                  smoother: bool = False) -> AugmentedResult:
    """Run the augmented filter (and the RTS smoother) over IMU samples ``start..n-1``.

    Inputs as ``fusion.nav.kalman.run_lkf`` (nav0 (5,), f_b_m_s2 (n, 2), omega_z_rad_s (n,),
    dt_s (n,), P0_nav_diag (5,) variances of the nav error states, meas_idx (m,),
    meas_shift_s (m,), meas_z (m, 5) [p_n, p_e, v_n, v_e, psi] NaN where unobserved,
    meas_R_diag (m, 5) variances); the sensor-error states start at zero with their
    steady-state variances from ``settings`` (or the wider ``acc_bias_p0_m_s2`` /
    ``gyro_bias_p0_rad_s``: turn-on biases that no rest phase measured). The inputs are
    integrated as given (the preparation stage has made them interval means when so
    configured); ``smoother`` runs the RTS smoother after the forward pass.
    """
    st = settings or AugmentedSettings()
    nav0_a, start_i, f_b, omega, dt, P0n, idx, shift, z, R = _check_inputs(
        nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_nav_diag, meas_idx, meas_shift_s,
        meas_z, meas_R_diag)
    n, m = omega.shape[0], idx.shape[0]
    p0_s, qc, beta = _noise_model(st)
    P0 = np.concatenate([P0n, p0_s])
    nx = P0.size
    step = float(np.median(dt[: max(n - 1, 1)]))
    if st.zupt:
        still = detect_standstill(f_b, omega, dt, st.zupt_window_s, st.zupt_acc_std_m_s2,
                                  st.zupt_gyro_std_rad_s, st.zupt_acc_mean_m_s2,
                                  st.zupt_gyro_mean_rad_s)
    else:
        still = np.zeros(n, dtype=bool)
    zupt_every = max(1, int(round(st.zupt_every_s / step)))
    nhc_every = max(1, int(round(st.nhc_every_s / step)))
    # mean raw yaw rate over the zupt_every samples ending at k (non-overlapping updates)
    c = np.concatenate([[0.0], np.cumsum(omega)])
    k_all = np.arange(n)
    lo = np.maximum(k_all + 1 - zupt_every, 0)
    yaw_z = (c[k_all + 1] - c[lo]) / (k_all + 1 - lo)
    yaw_R = st.gyro_noise_rad_s_sqrt_hz**2 / (zupt_every * step)
    store = bool(smoother)
    ns = nx - 5
    nav = np.empty((n, 5))
    ref = np.empty((n, 5))
    sens = np.empty((n, ns))
    Pd = np.empty((n, nx))
    innov = np.full((m, 5), np.nan)
    S_diag = np.full((m, 5), np.nan)
    nis = np.full(m, np.nan)
    applied = np.zeros(m, dtype=np.bool_)
    counts = np.zeros(3, dtype=np.int64)
    # smoother checkpoints: start and every sample with an update (the GPS epochs, ZUPTs at
    # most every zupt_every and NHCs every nhc_every samples; one per sample at most)
    span = n - start_i
    n_ck_max = min(int(np.unique(idx[idx >= start_i]).size) + span // zupt_every
                   + span // nhc_every + 3, span + 1) if store else 0
    ck_idx = np.empty(n_ck_max, dtype=np.int64)
    ck_P = np.empty((n_ck_max, nx * (nx + 1) // 2))
    ck_x = np.empty((n_ck_max, nx))
    n_ck = np.zeros(1, dtype=np.int64)
    lin = np.empty((n if store else 0, 4))
    closed = st.formulation == "ekf"
    bad = _aug_core(nav0_a, start_i, f_b, omega, dt, P0, qc, beta, idx, shift, z, R,
                    np.array(st.lever_arm_b_m, dtype=np.float64), bool(st.nhc), nhc_every,
                    float(st.nhc_min_speed_m_s), float(st.nhc_sigma_m_s**2), still, zupt_every,
                    float(st.zupt_sigma_m_s**2), float(st.zupt_max_speed_m_s),
                    bool(st.zupt_yaw_rate), yaw_z, float(yaw_R), closed, store,
                    nav, ref, sens, Pd, innov, S_diag, nis, applied, counts,
                    ck_idx, ck_P, ck_x, n_ck, lin)
    if bad >= 0:
        raise ProcessingError(f"innovation covariance not positive definite at GPS measurement "
                              f"{bad} (sample {idx[bad]})")
    if bad <= -2:
        raise ProcessingError(f"innovation covariance of a car constraint not positive "
                              f"definite at sample {-bad - 2}")
    res = AugmentedResult(nav=nav, ref=ref, P_diag=Pd, sensor=sens, innov=innov, S_diag=S_diag,
                          nis=nis, meas_applied=applied, n_nhc=int(counts[0]),
                          n_zupt=int(counts[1]), n_yaw_rate=int(counts[2]), standstill=still,
                          start=start_i, settings=st)
    if store:
        nc = int(n_ck[0])
        ends = np.append(ck_idx[1:nc], n)
        seg = np.empty((int(np.max(ends - ck_idx[:nc])), nx, nx))
        x_s = np.empty((n, nx))
        P_s_diag = np.empty((n, nx))
        bad = _rts_aug_core(nav, sens, ck_idx, ck_P, ck_x, nc, lin, dt, qc, beta, start_i, 4,
                            seg, x_s, P_s_diag)
        if bad >= 0:
            raise ProcessingError(f"prior covariance not positive definite at sample {bad}: "
                                  "the smoother needs process noise on every state")
        del ck_P, ck_x, lin, seg
        res.nav_smoothed = x_s[:, :5]
        res.sensor_smoothed = x_s[:, 5:]
        res.P_smoothed_diag = P_s_diag
    return res
