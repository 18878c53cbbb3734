"""The paper's 5-state linearized Kalman filter (section V) about the strapdown reference.

Error state ``dx = [ds_n_m, ds_e_m, dv_n_m_s, dv_e_m_s, dpsi_rad]`` (eq. 10: ``dx = x - x*``)
about the reference trajectory ``x*`` of the 2-D mechanisation (``fusion.nav.strapdown``, eq. 9).

Model
-----
* Continuous error dynamics, eq. (16) with x = north, y = east and the FULL horizontal specific
  force ``(f_n, f_e) = C_b^n(psi_k) f^b`` (eq. 14) at the current reference heading::

      F[0, 2] = F[1, 3] = 1,   F[2, 4] = -f_e,   F[3, 4] = f_n

  (``d(C_b^n f)/dpsi = (-f_e, f_n)``). Eq. (3)'s ``a^b`` with the centripetal part removed would
  lose the heading coupling in turns (see the navigation-traps guide).
* Transition eq. (17): ``Phi_k = I + F dt``.
* Process noise by van Loan [18]: ``Q_k = int_0^dt e^{F tau} Qc e^{F tau}^T dtau`` for the
  continuous white-noise spectral density ``Qc = diag(qc_diag)``. F is nilpotent (F^3 = 0), so
  ``e^{F tau} = I + F tau + F^2 tau^2 / 2`` exactly and ``Q_k`` is the closed-form polynomial in
  ``dt`` of ``_q_closed_form`` (derived with sympy, checked against ``scipy.linalg.expm``).
* Observations eq. (18, 19): direct observations of any subset of the states, ``H`` = rows of I.
  Update with a Cholesky solve (no inverse) and the Joseph form; P is symmetrised after every
  predict and update (the paper enforces symmetry).

Paper values: ``PAPER_QC_DIAG`` (sigma 5 m, 2 m/s, 0.01 rad, squared), ``PAPER_R_DIAG``
(0.01 m, 0.01 m/s, 0.001 rad, squared), ``PAPER_P0_DIAG``.

Two implementations with the same signature: ``run_lkf`` (numba core) and ``run_lkf_filterpy``
(plain filterpy/numpy/scipy, the test oracle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fusion.nav.nblinalg import chol_solve as _chol_solve
from fusion.nav.nblinalg import cholesky as _cholesky
from fusion.nav.strapdown import mechanise_step

__all__ = [
    "PAPER_P0_DIAG",
    "PAPER_QC_DIAG",
    "PAPER_R_DIAG",
    "STATE_FIELDS",
    "LkfResult",
    "discrete_q",
    "error_dynamics",
    "run_lkf",
    "run_lkf_filterpy",
    "van_loan_q",
    "wrap_pi",
]

#: names of the error-state components, in order
STATE_FIELDS = ("ds_n_m", "ds_e_m", "dv_n_m_s", "dv_e_m_s", "dpsi_rad")

#: section V: Q "sigma" values 5 m, 5 m, 2 m/s, 2 m/s, 0.01 rad, used as Qc = sigma^2 (per s)
PAPER_QC_DIAG = np.array([5.0, 5.0, 2.0, 2.0, 0.01]) ** 2
#: section V: R sigma 0.01 m, 0.01 m, 0.01 m/s, 0.01 m/s, 0.001 rad, squared
PAPER_R_DIAG = np.array([0.01, 0.01, 0.01, 0.01, 0.001]) ** 2
#: section V: P0^- = diag(0.01; 0.01; 0.0001; 0.0001; 0.00001)
PAPER_P0_DIAG = np.array([0.01, 0.01, 1e-4, 1e-4, 1e-5])


@dataclass
class LkfResult:
    """What a filter run produces. Row k of the (n, ...) arrays belongs to IMU sample k.

    nav         (n, 5) fused total state ``ref + dx`` after the updates at sample k
    ref         (n, 5) reference (strapdown) trajectory actually used, after the updates at k
                (closed loop: corrected; open loop: pure INS)
    P_diag      (n, 5) diagonal of the posterior error covariance at k
    innov       (m, 5) innovation per measurement (NaN where unobserved or not applied)
    S_diag      (m, 5) diagonal of the innovation covariance (NaN where unobserved)
    nis         (m,) normalised innovation squared ``nu^T S^-1 nu`` (NaN if not applied)
    meas_applied (m,) bool: the measurement was applied (its sample lies in start..n-1 and it
                observes at least one component)
    start, closed_loop: the run's settings
    Only with ``store_smoother=True`` (else None):
    nav_prior   (n, 5) total-state prediction at k (before the updates at k)
    P_prior     (n, 5, 5), P_post (n, 5, 5) prior and posterior error covariances at k
    Phi         (n, 5, 5) transition from k to k+1 (identity for k < start and k = n-1)
    """

    nav: NDArray[np.float64]
    ref: NDArray[np.float64]
    P_diag: NDArray[np.float64]
    innov: NDArray[np.float64]
    S_diag: NDArray[np.float64]
    nis: NDArray[np.float64]
    meas_applied: NDArray[np.bool_]
    start: int
    closed_loop: bool
    nav_prior: NDArray[np.float64] | None = None
    P_prior: NDArray[np.float64] | None = None
    P_post: NDArray[np.float64] | None = None
    Phi: NDArray[np.float64] | None = None

    @property
    def dx_post(self) -> NDArray[np.float64]:
        """(n, 5) error state after the updates (zero in closed loop)."""
        return self.nav - self.ref


# ---------------------------------------------------------------------------------------------
# model pieces
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _wrap_pi(x: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return x - 2.0 * math.pi * math.floor((x + math.pi) / (2.0 * math.pi))


def wrap_pi(x_rad: NDArray | float) -> NDArray[np.float64]:
    """Wrap angles to [-pi, pi)."""
    x = np.asarray(x_rad, dtype=np.float64)
    return x - 2.0 * np.pi * np.floor((x + np.pi) / (2.0 * np.pi))


def error_dynamics(f_n_m_s2: float, f_e_m_s2: float) -> NDArray[np.float64]:
    """Continuous error-state matrix F of eq. (16) for nav-frame specific force (f_n, f_e)."""
    F = np.zeros((5, 5))
    F[0, 2] = F[1, 3] = 1.0
    F[2, 4] = -f_e_m_s2
    F[3, 4] = f_n_m_s2
    return F


@njit(cache=True)
def _q_closed_form(b1: float, b2: float, qc: NDArray[np.float64], dt: float,
                   Q: NDArray[np.float64]) -> None:
    """van Loan Q_k for F with F[0,2]=F[1,3]=1, F[2,4]=b1, F[3,4]=b2 (exact, F^3 = 0)."""
    q0, q1, q2, q3, q4 = qc[0], qc[1], qc[2], qc[3], qc[4]
    dt2 = dt * dt
    dt3 = dt2 * dt
    dt4 = dt3 * dt
    dt5 = dt4 * dt
    Q[0, 0] = q0 * dt + q2 * dt3 / 3.0 + b1 * b1 * q4 * dt5 / 20.0
    Q[1, 1] = q1 * dt + q3 * dt3 / 3.0 + b2 * b2 * q4 * dt5 / 20.0
    Q[0, 1] = b1 * b2 * q4 * dt5 / 20.0
    Q[0, 2] = q2 * dt2 / 2.0 + b1 * b1 * q4 * dt4 / 8.0
    Q[1, 3] = q3 * dt2 / 2.0 + b2 * b2 * q4 * dt4 / 8.0
    Q[0, 3] = b1 * b2 * q4 * dt4 / 8.0
    Q[1, 2] = Q[0, 3]
    Q[0, 4] = b1 * q4 * dt3 / 6.0
    Q[1, 4] = b2 * q4 * dt3 / 6.0
    Q[2, 2] = q2 * dt + b1 * b1 * q4 * dt3 / 3.0
    Q[3, 3] = q3 * dt + b2 * b2 * q4 * dt3 / 3.0
    Q[2, 3] = b1 * b2 * q4 * dt3 / 3.0
    Q[2, 4] = b1 * q4 * dt2 / 2.0
    Q[3, 4] = b2 * q4 * dt2 / 2.0
    Q[4, 4] = q4 * dt
    for i in range(5):
        for j in range(i):
            Q[i, j] = Q[j, i]


def discrete_q(f_n_m_s2: float, f_e_m_s2: float, qc_diag: NDArray, dt_s: float
               ) -> NDArray[np.float64]:
    """Closed-form van Loan ``Q_k`` (5, 5) for eq. (16)'s F and ``Qc = diag(qc_diag)``."""
    Q = np.empty((5, 5))
    _q_closed_form(-float(f_e_m_s2), float(f_n_m_s2),
                   np.ascontiguousarray(qc_diag, dtype=np.float64), float(dt_s), Q)
    return Q


def van_loan_q(F: NDArray, Qc: NDArray, dt_s: float) -> NDArray[np.float64]:
    """General van Loan [18] with ``scipy.linalg.expm``: ``int_0^dt e^{F t} Qc e^{F t}^T dt``."""
    from scipy.linalg import expm

    n = F.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, :n] = -F * dt_s
    A[:n, n:] = Qc * dt_s
    A[n:, n:] = F.T * dt_s
    B = expm(A)
    Phi = B[n:, n:].T
    return Phi @ B[:n, n:]


# ---------------------------------------------------------------------------------------------
# numba core
# ---------------------------------------------------------------------------------------------


@njit(cache=True)
def _symmetrise(P: NDArray[np.float64]) -> None:
    for i in range(5):
        for j in range(i):
            a = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = a
            P[j, i] = a


@njit(cache=True)
def _lkf_core(nav0, start, f_b, omega, dt, P0, qc, meas_idx, meas_shift, meas_z, meas_R,  # noqa: C901
              closed_loop, store, nav_out, ref_out, Pd_out, innov, S_diag, nis, applied,
              nav_prior, P_prior, P_post, Phi_out) -> int:
    """Returns -1 on success, else the index of the measurement whose S was not PD."""
    # explicit loops instead of whole-row slice assignments and np.eye: numba compiles each
    # array-expression assignment into its own broadcasting loop nest, which made this kernel
    # take seconds longer to compile (same arithmetic, same results)
    n = f_b.shape[0]
    m = meas_idx.shape[0]
    ref = np.empty(5)
    dx = np.zeros(5)
    P = np.zeros((5, 5))
    Phi = np.zeros((5, 5))
    for i in range(5):
        ref[i] = nav0[i]
        P[i, i] = P0[i]
        Phi[i, i] = 1.0
    Q = np.zeros((5, 5))
    A = np.zeros((5, 5))
    IKH = np.zeros((5, 5))
    K = np.zeros((5, 5))
    S = np.zeros((5, 5))
    L = np.zeros((5, 5))
    obs = np.zeros(5, dtype=np.int64)
    nu = np.zeros(5)
    y = np.zeros(5)
    col = np.zeros(5)
    rates = np.zeros(5)
    est = np.zeros(5)

    for k in range(min(start, n)):
        for i in range(5):
            nav_out[k, i] = nav0[i]
            ref_out[k, i] = nav0[i]
            Pd_out[k, i] = P0[i]
        if store:
            for i in range(5):
                nav_prior[k, i] = nav0[i]
                for p in range(5):
                    P_prior[k, i, p] = P[i, p]
                    P_post[k, i, p] = P[i, p]
                    Phi_out[k, i, p] = 1.0 if i == p else 0.0

    j = 0
    while j < m and meas_idx[j] < start:
        j += 1

    for k in range(start, n):
        if store:
            for i in range(5):
                nav_prior[k, i] = ref[i] + dx[i]
                for p in range(5):
                    P_prior[k, i, p] = P[i, p]
        # ---- updates at sample k (eq. 18, 19 and the update equations of section V)
        while j < m and meas_idx[j] == k:
            mo = 0
            for i in range(5):
                if not math.isnan(meas_z[j, i]):
                    obs[mo] = i
                    mo += 1
            if mo == 0:
                j += 1
                continue
            for i in range(5):
                est[i] = ref[i] + dx[i]
            c = math.cos(est[4])
            s = math.sin(est[4])
            # the fix was taken meas_shift BEFORE sample k: move it forward with the rates
            rates[0] = est[2]
            rates[1] = est[3]
            rates[2] = c * f_b[k, 0] - s * f_b[k, 1]  # eq. (14)
            rates[3] = s * f_b[k, 0] + c * f_b[k, 1]
            rates[4] = omega[k]
            shift = meas_shift[j]
            for a in range(mo):
                i = obs[a]
                v = meas_z[j, i] + rates[i] * shift - est[i]
                if i == 4:
                    v = _wrap_pi(v)
                nu[a] = v
                innov[j, i] = v
            # S = H P H^T + R
            for a in range(mo):
                for b in range(mo):
                    S[a, b] = P[obs[a], obs[b]]
                S[a, a] += meas_R[j, obs[a]]
                S_diag[j, obs[a]] = S[a, a]
            if not _cholesky(S, mo, L):
                return j
            # K = P H^T S^-1 (row by row: S K[i, :]^T = (H P)[:, i])
            for i in range(5):
                for a in range(mo):
                    col[a] = P[i, obs[a]]
                _chol_solve(L, mo, col, col)
                for a in range(mo):
                    K[i, a] = col[a]
            _chol_solve(L, mo, nu, y)
            acc = 0.0
            for a in range(mo):
                acc += nu[a] * y[a]
            nis[j] = acc
            for i in range(5):
                acc = 0.0
                for a in range(mo):
                    acc += K[i, a] * nu[a]
                dx[i] += acc
            # Joseph form: P = (I - K H) P (I - K H)^T + K R K^T
            for i in range(5):
                for p in range(5):
                    IKH[i, p] = 1.0 if i == p else 0.0
                for a in range(mo):
                    IKH[i, obs[a]] -= K[i, a]
            for i in range(5):
                for p in range(5):
                    acc = 0.0
                    for q in range(5):
                        acc += IKH[i, q] * P[q, p]
                    A[i, p] = acc
            for i in range(5):
                for p in range(5):
                    acc = 0.0
                    for q in range(5):
                        acc += A[i, q] * IKH[p, q]
                    for a in range(mo):
                        acc += K[i, a] * meas_R[j, obs[a]] * K[p, a]
                    P[i, p] = acc
            _symmetrise(P)
            if closed_loop:
                for i in range(5):
                    ref[i] += dx[i]
                    dx[i] = 0.0
            applied[j] = True
            j += 1
        # ---- record
        for i in range(5):
            nav_out[k, i] = ref[i] + dx[i]
            ref_out[k, i] = ref[i]
            Pd_out[k, i] = P[i, i]
        if store:
            for i in range(5):
                for p in range(5):
                    P_post[k, i, p] = P[i, p]
        if k == n - 1:
            if store:
                for i in range(5):
                    for p in range(5):
                        Phi_out[k, i, p] = 1.0 if i == p else 0.0
            break
        # ---- predict to k+1: eq. (16), (17), van Loan Q
        h = dt[k]
        c = math.cos(ref[4])
        s = math.sin(ref[4])
        f_n = c * f_b[k, 0] - s * f_b[k, 1]
        f_e = s * f_b[k, 0] + c * f_b[k, 1]
        b1 = -f_e
        b2 = f_n
        Phi[0, 2] = h
        Phi[1, 3] = h
        Phi[2, 4] = b1 * h
        Phi[3, 4] = b2 * h
        _q_closed_form(b1, b2, qc, h, Q)
        dx[0] += h * dx[2]
        dx[1] += h * dx[3]
        dx[2] += b1 * h * dx[4]
        dx[3] += b2 * h * dx[4]
        # P = Phi P Phi^T + Q with Phi = I + F dt (only 4 off-diagonal entries)
        for p in range(5):
            A[0, p] = P[0, p] + h * P[2, p]
            A[1, p] = P[1, p] + h * P[3, p]
            A[2, p] = P[2, p] + b1 * h * P[4, p]
            A[3, p] = P[3, p] + b2 * h * P[4, p]
            A[4, p] = P[4, p]
        for i in range(5):
            P[i, 0] = A[i, 0] + h * A[i, 2] + Q[i, 0]
            P[i, 1] = A[i, 1] + h * A[i, 3] + Q[i, 1]
            P[i, 2] = A[i, 2] + b1 * h * A[i, 4] + Q[i, 2]
            P[i, 3] = A[i, 3] + b2 * h * A[i, 4] + Q[i, 3]
            P[i, 4] = A[i, 4] + Q[i, 4]
        _symmetrise(P)
        if store:
            for i in range(5):
                for p in range(5):
                    Phi_out[k, i, p] = Phi[i, p]
        mechanise_step(ref, f_b[k, 0], f_b[k, 1], omega[k], h)
    return -1


# ---------------------------------------------------------------------------------------------
# Python API
# ---------------------------------------------------------------------------------------------


def _prepare(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_diag, qc_diag, meas_idx,
             meas_shift_s, meas_z, meas_R_diag) -> tuple:
    f = np.ascontiguousarray
    f_b = f(f_b_m_s2, dtype=np.float64)
    omega = f(omega_z_rad_s, dtype=np.float64)
    dt = f(dt_s, dtype=np.float64)
    n = omega.shape[0]
    if omega.ndim != 1 or n == 0:
        raise ValueError(f"omega_z_rad_s must be 1-D and non-empty, got shape {omega.shape}")
    if f_b.shape != (n, 2):
        raise ValueError(f"f_b_m_s2 must have shape ({n}, 2), got {f_b.shape}")
    if dt.shape != (n,):
        raise ValueError(f"dt_s must have shape ({n},), got {dt.shape}")
    nav0_a = f(nav0, dtype=np.float64)
    P0 = f(P0_diag, dtype=np.float64)
    qc = f(qc_diag, dtype=np.float64)
    for name, a in (("nav0", nav0_a), ("P0_diag", P0), ("qc_diag", qc)):
        if a.shape != (5,):
            raise ValueError(f"{name} must have shape (5,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} has non-finite values: {a}")
    if np.any(P0 <= 0.0) or np.any(qc < 0.0):
        raise ValueError(f"P0_diag must be > 0 and qc_diag >= 0, got {P0}, {qc}")
    start = int(start)
    if not 0 <= start < n:
        raise ValueError(f"start={start} outside 0..{n - 1}")
    span = slice(start, n - 1)
    for name, a in (("f_b_m_s2", f_b[start:]), ("omega_z_rad_s", omega[start:]),
                    ("dt_s", dt[span])):
        bad = np.flatnonzero(~np.isfinite(a).reshape(a.shape[0], -1).all(axis=1))
        if bad.size:
            raise ValueError(f"{name} is not finite at sample {start + int(bad[0])}")
    if np.any(dt[span] <= 0.0):
        k = start + int(np.flatnonzero(dt[span] <= 0.0)[0])
        raise ValueError(f"dt_s must be > 0, sample {k} has {dt[k]}")
    idx = f(meas_idx, dtype=np.int64)
    m = idx.shape[0]
    shift = f(meas_shift_s, dtype=np.float64)
    z = f(meas_z, dtype=np.float64)
    R = f(meas_R_diag, dtype=np.float64)
    if idx.ndim != 1 or shift.shape != (m,) or z.shape != (m, 5) or R.shape != (m, 5):
        raise ValueError(
            f"measurement arrays must have shapes (m,), (m,), (m, 5), (m, 5); got "
            f"meas_idx {idx.shape}, meas_shift_s {shift.shape}, meas_z {z.shape}, "
            f"meas_R_diag {R.shape}")
    if m:
        if np.any(np.diff(idx) < 0):
            j = int(np.flatnonzero(np.diff(idx) < 0)[0]) + 1
            raise ValueError(f"meas_idx must be sorted: measurement {j} has {idx[j]} < "
                             f"{idx[j - 1]}")
        if idx[0] < 0 or idx[-1] >= n:
            raise ValueError(f"meas_idx outside 0..{n - 1}: {idx.min()}..{idx.max()}")
        if not np.all(np.isfinite(shift)):
            j = int(np.flatnonzero(~np.isfinite(shift))[0])
            raise ValueError(f"meas_shift_s is not finite at measurement {j}")
        bad_zr = (~np.isnan(z) & ~(np.isfinite(R) & (R > 0.0))) | np.isinf(z)
        if np.any(bad_zr):
            j, i = np.argwhere(bad_zr)[0]
            raise ValueError(f"measurement {j}, component {STATE_FIELDS[i]}: z={z[j, i]} needs "
                             f"a finite z and a finite variance > 0, got R={R[j, i]}")
    return nav0_a, start, f_b, omega, dt, P0, qc, idx, shift, z, R


def _empty_result(n: int, m: int, start: int, closed_loop: bool, store: bool) -> LkfResult:
    return LkfResult(
        nav=np.empty((n, 5)), ref=np.empty((n, 5)), P_diag=np.empty((n, 5)),
        innov=np.full((m, 5), np.nan), S_diag=np.full((m, 5), np.nan),
        nis=np.full(m, np.nan), meas_applied=np.zeros(m, dtype=np.bool_),
        start=start, closed_loop=closed_loop,
        nav_prior=np.empty((n, 5)) if store else None,
        P_prior=np.empty((n, 5, 5)) if store else None,
        P_post=np.empty((n, 5, 5)) if store else None,
        Phi=np.empty((n, 5, 5)) if store else None,
    )


def run_lkf(nav0: NDArray, start: int, f_b_m_s2: NDArray, omega_z_rad_s: NDArray,
            dt_s: NDArray, P0_diag: NDArray, qc_diag: NDArray, meas_idx: NDArray,
            meas_shift_s: NDArray, meas_z: NDArray, meas_R_diag: NDArray,
            closed_loop: bool = True, store_smoother: bool = False) -> LkfResult:
    """Run the 5-state LKF (numba core) over IMU samples ``start..n-1``.

    nav0 (5,): nav state at sample ``start`` (and before it: vehicle at rest).
    f_b_m_s2 (n, 2), omega_z_rad_s (n,), dt_s (n,): IMU inputs as for
    ``fusion.nav.strapdown.integrate`` (``dt_s[k] = t[k+1] - t[k]``).
    P0_diag (5,): initial error variances; qc_diag (5,): diagonal of the continuous process-noise
    spectral density Qc (units^2 / s).
    meas_idx (m,) sorted sample indices; meas_shift_s (m,) = t_sample - t_fix (the fix was taken
    that long BEFORE sample meas_idx; it is moved to the sample time with the current estimate's
    velocity, specific force and yaw rate); meas_z (m, 5) = [p_n_m, p_e_m, v_n_m_s, v_e_m_s,
    psi_rad], NaN where not observed; meas_R_diag (m, 5) variances. Measurements before ``start``
    are not applied.
    closed_loop: feed the correction back into the strapdown reference after each update
    (else the reference stays the pure INS and ``nav = ref + dx``).
    store_smoother: keep what ``fusion.nav.smoother.rts_smooth`` needs.
    """
    args = _prepare(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_diag, qc_diag, meas_idx,
                    meas_shift_s, meas_z, meas_R_diag)
    nav0_a, start, f_b, omega, dt, P0, qc, idx, shift, z, R = args
    n, m = omega.shape[0], idx.shape[0]
    res = _empty_result(n, m, start, bool(closed_loop), bool(store_smoother))
    dummy2 = np.empty((0, 5))
    dummy3 = np.empty((0, 5, 5))
    bad = _lkf_core(nav0_a, start, f_b, omega, dt, P0, qc, idx, shift, z, R,
                    bool(closed_loop), bool(store_smoother), res.nav, res.ref, res.P_diag,
                    res.innov, res.S_diag, res.nis, res.meas_applied,
                    res.nav_prior if store_smoother else dummy2,
                    res.P_prior if store_smoother else dummy3,
                    res.P_post if store_smoother else dummy3,
                    res.Phi if store_smoother else dummy3)
    if bad >= 0:
        from fusion.errors import ProcessingError

        raise ProcessingError(f"innovation covariance not positive definite at measurement "
                              f"{bad} (sample {idx[bad]})")
    return res


def run_lkf_filterpy(nav0: NDArray, start: int, f_b_m_s2: NDArray, omega_z_rad_s: NDArray,
                     dt_s: NDArray, P0_diag: NDArray, qc_diag: NDArray, meas_idx: NDArray,
                     meas_shift_s: NDArray, meas_z: NDArray, meas_R_diag: NDArray,
                     closed_loop: bool = True, store_smoother: bool = False) -> LkfResult:
    """The same filter written plainly with ``filterpy.kalman.KalmanFilter`` (test oracle).

    Q from ``filterpy.common.van_loan_discretization`` (scipy ``expm``) at every step, the
    mechanisation in pure Python (``mechanise_step.py_func``). Slow: for tests and benchmarks.
    """
    from filterpy.common import van_loan_discretization
    from filterpy.kalman import KalmanFilter

    args = _prepare(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_diag, qc_diag, meas_idx,
                    meas_shift_s, meas_z, meas_R_diag)
    nav0_a, start, f_b, omega, dt, P0, qc, idx, shift, z, R = args
    n, m = omega.shape[0], idx.shape[0]
    res = _empty_result(n, m, start, bool(closed_loop), False)
    nav_prior = np.empty((n, 5))
    P_prior = np.empty((n, 5, 5))
    P_post = np.empty((n, 5, 5))
    Phi_all = np.empty((n, 5, 5))
    step = mechanise_step.py_func
    G = np.diag(np.sqrt(qc))
    kf = KalmanFilter(dim_x=5, dim_z=5)
    kf.x = np.zeros((5, 1))
    kf.P = np.diag(P0)
    ref = nav0_a.copy()
    eye5 = np.eye(5)
    res.nav[:start] = nav0_a
    res.ref[:start] = nav0_a
    res.P_diag[:start] = P0
    nav_prior[:start] = nav0_a
    P_prior[:start] = np.diag(P0)
    P_post[:start] = np.diag(P0)
    Phi_all[:start] = eye5
    j = int(np.searchsorted(idx, start, side="left"))
    for k in range(start, n):
        nav_prior[k] = ref + kf.x[:, 0]
        P_prior[k] = kf.P
        while j < m and idx[j] == k:
            obs = np.flatnonzero(~np.isnan(z[j]))
            if obs.size == 0:
                j += 1
                continue
            est = ref + kf.x[:, 0]
            C = np.array([[np.cos(est[4]), -np.sin(est[4])], [np.sin(est[4]), np.cos(est[4])]])
            rates = np.concatenate([est[2:4], C @ f_b[k], [omega[k]]])
            z_shifted = z[j] + rates * shift[j]
            z_err = z_shifted - ref  # observation of the error state, eq. (19)
            z_err[4] = kf.x[4, 0] + wrap_pi(z_shifted[4] - est[4])
            H = eye5[obs]
            R_j = np.diag(R[j, obs])
            kf.update(z_err[obs].reshape(-1, 1), R=R_j, H=H)
            kf.P = 0.5 * (kf.P + kf.P.T)
            res.innov[j, obs] = kf.y[:, 0]
            res.S_diag[j, obs] = np.diag(kf.S)
            res.nis[j] = float(kf.y[:, 0] @ np.linalg.solve(kf.S, kf.y[:, 0]))
            res.meas_applied[j] = True
            if closed_loop:
                ref = ref + kf.x[:, 0]
                kf.x = np.zeros((5, 1))
            j += 1
        res.nav[k] = ref + kf.x[:, 0]
        res.ref[k] = ref
        res.P_diag[k] = np.diag(kf.P)
        P_post[k] = kf.P
        Phi_all[k] = eye5
        if k == n - 1:
            break
        C = np.array([[np.cos(ref[4]), -np.sin(ref[4])], [np.sin(ref[4]), np.cos(ref[4])]])
        f_ne = C @ f_b[k]
        F = error_dynamics(f_ne[0], f_ne[1])  # eq. (16)
        Phi = eye5 + F * dt[k]  # eq. (17)
        _, Q = van_loan_discretization(F, G, dt[k])
        kf.F = Phi
        kf.Q = Q
        kf.predict()
        kf.P = 0.5 * (kf.P + kf.P.T)
        Phi_all[k] = Phi
        step(ref, f_b[k, 0], f_b[k, 1], omega[k], dt[k])
    if store_smoother:
        res.nav_prior, res.P_prior, res.P_post, res.Phi = nav_prior, P_prior, P_post, Phi_all
    return res
