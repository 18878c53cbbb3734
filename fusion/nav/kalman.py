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
* Observations eq. (18, 19): direct observations of any subset of the states, ``H`` = rows of I,
  with a diagonal R. The numba core updates component by component (sequential scalar updates,
  each in the Joseph form), which is the matrix update to rounding, and holds the symmetric P as
  its 15 unique scalars (the paper enforces symmetry; here it holds by construction). The
  oracle does the matrix update with filterpy and symmetrises P after each step.
* The reference heading's cosine and sine are carried from step to step by the rotation the
  mechanisation applies (a short series for the small turn of one step), recomputed from the
  heading after every update and every ``TRIG_REFRESH_STEPS``: the same numbers as the library
  functions to rounding, without four library calls per step.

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


#: below this |angle| (rad) ``_sincos_small`` uses its series (exact to rounding there)
SMALL_ANGLE_RAD = 0.125
#: the rotated cosine and sine of the reference heading are recomputed from the heading at
#: least this often (and after every update); in between they drift by rounding only
TRIG_REFRESH_STEPS = 256


_THIRD = 1.0 / 3.0
_SIXTH = 1.0 / 6.0
_TWENTIETH = 1.0 / 20.0


#: Taylor coefficients of sin (a^3 .. a^13) and cos (a^2 .. a^12): (-1)^k / (2k+1)!, / (2k)!
_S3, _S5, _S7, _S9, _S11, _S13 = (-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0,
                                  -1.0 / 39916800.0, 1.0 / 6227020800.0)
_C2, _C4, _C6, _C8, _C10, _C12 = (-0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0,
                                  -1.0 / 3628800.0, 1.0 / 479001600.0)


@njit(cache=True)
def _sincos_small(a: float) -> tuple[float, float]:
    """(cos a, sin a): Taylor series to a^13 (Horner, no division) for |a| < SMALL_ANGLE_RAD,
    where the truncation is below 1e-21 relative; else the library functions."""
    if abs(a) < SMALL_ANGLE_RAD:
        a2 = a * a
        s = a + a * a2 * (_S3 + a2 * (_S5 + a2 * (_S7 + a2 * (_S9 + a2 * (_S11 + a2 * _S13)))))
        c = 1.0 + a2 * (_C2 + a2 * (_C4 + a2 * (_C6 + a2 * (_C8 + a2 * (_C10 + a2 * _C12)))))
        return c, s
    return math.cos(a), math.sin(a)


@njit(cache=True)
def _put_sym(out, k, p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24, p33, p34,
             p44) -> None:
    """Write the symmetric 5x5 of the 15 unique scalars into out[k]."""
    out[k, 0, 0] = p00
    out[k, 0, 1] = out[k, 1, 0] = p01
    out[k, 0, 2] = out[k, 2, 0] = p02
    out[k, 0, 3] = out[k, 3, 0] = p03
    out[k, 0, 4] = out[k, 4, 0] = p04
    out[k, 1, 1] = p11
    out[k, 1, 2] = out[k, 2, 1] = p12
    out[k, 1, 3] = out[k, 3, 1] = p13
    out[k, 1, 4] = out[k, 4, 1] = p14
    out[k, 2, 2] = p22
    out[k, 2, 3] = out[k, 3, 2] = p23
    out[k, 2, 4] = out[k, 4, 2] = p24
    out[k, 3, 3] = p33
    out[k, 3, 4] = out[k, 4, 3] = p34
    out[k, 4, 4] = p44


@njit(cache=True)
def _lkf_core(nav0, start, f_b, omega, dt, P0, qc, meas_idx, meas_shift, meas_z, meas_R,  # noqa: C901
              closed_loop, store, nav_out, ref_out, Pd_out, innov, S_diag, nis, applied,
              nav_prior, P_prior, P_post, Phi_out) -> int:
    """Returns -1 on success, else the index of the measurement whose S was not PD.

    Structure exploited (same filter as the dense form to rounding):
    * P is symmetric: held as its 15 unique scalars ``pij`` (i <= j), in registers;
    * Phi = I + F dt (eq. 17) has 4 off-diagonal entries (eq. 16): the predict
      ``P = Phi P Phi^T + Q`` is written out on the 15 scalars;
    * R is diagonal and H = rows of I (eq. 18, 19): the update is a sequence of scalar updates
      (one per observed component, Joseph form each), which is the matrix update of section V
      to rounding; the innovation, S's diagonal and the NIS are those of the matrix update
      (the NIS as the sum of the sequential ``nu_a^2 / s_a``, the same quadratic form).
    Explicit scalar code, no slice assignments: numba compiles array expressions into loop nests
    of their own, which slows compilation.
    """
    n = f_b.shape[0]
    m = meas_idx.shape[0]
    q0, q1, q2, q3, q4 = qc[0], qc[1], qc[2], qc[3], qc[4]
    W = np.zeros((5, 5))  # P as a matrix during the (rare) updates
    dxa = np.zeros(5)
    dx0 = np.zeros(5)
    obs = np.zeros(5, dtype=np.int64)
    nu = np.zeros(5)
    kg = np.zeros(5)
    col = np.zeros(5)
    rates = np.zeros(5)
    for j in range(m):
        applied[j] = False
        nis[j] = np.nan
        for i in range(5):
            innov[j, i] = np.nan
            S_diag[j, i] = np.nan
    r0, r1, r2, r3, r4 = nav0[0], nav0[1], nav0[2], nav0[3], nav0[4]
    d0 = d1 = d2 = d3 = d4 = 0.0
    p00, p11, p22, p33, p44 = P0[0], P0[1], P0[2], P0[3], P0[4]
    p01 = p02 = p03 = p04 = p12 = p13 = p14 = p23 = p24 = p34 = 0.0

    for k in range(min(start, n)):
        for i in range(5):
            nav_out[k, i] = nav0[i]
            ref_out[k, i] = nav0[i]
            Pd_out[k, i] = P0[i]
        if store:
            for i in range(5):
                nav_prior[k, i] = nav0[i]
                for p in range(5):
                    Phi_out[k, i, p] = 1.0 if i == p else 0.0
            _put_sym(P_prior, k, p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24,
                     p33, p34, p44)
            _put_sym(P_post, k, p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24,
                     p33, p34, p44)

    j = 0
    while j < m and meas_idx[j] < start:
        j += 1
    # cos and sin of the reference heading r4, carried from step to step by the rotation of
    # the mechanisation (one library call per update instead of four per step)
    c = math.cos(r4)
    s = math.sin(r4)
    refresh = 0

    for k in range(start, n):
        if store:
            nav_prior[k, 0] = r0 + d0
            nav_prior[k, 1] = r1 + d1
            nav_prior[k, 2] = r2 + d2
            nav_prior[k, 3] = r3 + d3
            nav_prior[k, 4] = r4 + d4
            _put_sym(P_prior, k, p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24,
                     p33, p34, p44)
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
            W[0, 0] = p00
            W[0, 1] = W[1, 0] = p01
            W[0, 2] = W[2, 0] = p02
            W[0, 3] = W[3, 0] = p03
            W[0, 4] = W[4, 0] = p04
            W[1, 1] = p11
            W[1, 2] = W[2, 1] = p12
            W[1, 3] = W[3, 1] = p13
            W[1, 4] = W[4, 1] = p14
            W[2, 2] = p22
            W[2, 3] = W[3, 2] = p23
            W[2, 4] = W[4, 2] = p24
            W[3, 3] = p33
            W[3, 4] = W[4, 3] = p34
            W[4, 4] = p44
            dxa[0], dxa[1], dxa[2], dxa[3], dxa[4] = d0, d1, d2, d3, d4
            e4 = r4 + d4
            ce = math.cos(e4)
            se = math.sin(e4)
            # the fix was taken meas_shift BEFORE sample k: move it forward with the rates
            rates[0] = r2 + d2
            rates[1] = r3 + d3
            rates[2] = ce * f_b[k, 0] - se * f_b[k, 1]  # eq. (14)
            rates[3] = se * f_b[k, 0] + ce * f_b[k, 1]
            rates[4] = omega[k]
            shift = meas_shift[j]
            for a in range(mo):
                i = obs[a]
                if i == 0:
                    est = r0 + d0
                elif i == 1:
                    est = r1 + d1
                elif i == 2:
                    est = r2 + d2
                elif i == 3:
                    est = r3 + d3
                else:
                    est = e4
                v = meas_z[j, i] + rates[i] * shift - est
                if i == 4:
                    v = _wrap_pi(v)
                nu[a] = v
                innov[j, i] = v
                S_diag[j, i] = W[i, i] + meas_R[j, i]  # diag of S = H P H^T + R
            for i in range(5):
                dx0[i] = dxa[i]
            acc_nis = 0.0
            for a in range(mo):
                i = obs[a]
                r = meas_R[j, i]
                s_a = W[i, i] + r
                if not s_a > 0.0:
                    return j
                # the innovation left after the earlier scalar updates of this measurement
                v = nu[a] - (dxa[i] - dx0[i])
                acc_nis += v * v / s_a
                for p in range(5):
                    col[p] = W[p, i]
                    kg[p] = col[p] / s_a
                for p in range(5):
                    dxa[p] += kg[p] * v
                # Joseph form for h = e_i: (I - k h) P (I - k h)^T + k r k^T
                #   = P - k P_i^T - P_i k^T + (P_ii + r) k k^T
                for p in range(5):
                    for q in range(p, 5):
                        val = W[p, q] - kg[p] * col[q] - col[p] * kg[q] + s_a * kg[p] * kg[q]
                        W[p, q] = val
                        W[q, p] = val
            nis[j] = acc_nis
            p00, p01, p02, p03, p04 = W[0, 0], W[0, 1], W[0, 2], W[0, 3], W[0, 4]
            p11, p12, p13, p14 = W[1, 1], W[1, 2], W[1, 3], W[1, 4]
            p22, p23, p24 = W[2, 2], W[2, 3], W[2, 4]
            p33, p34 = W[3, 3], W[3, 4]
            p44 = W[4, 4]
            d0, d1, d2, d3, d4 = dxa[0], dxa[1], dxa[2], dxa[3], dxa[4]
            if closed_loop:  # the correction goes into the strapdown reference
                r0 += d0
                r1 += d1
                r2 += d2
                r3 += d3
                r4 += d4
                d0 = d1 = d2 = d3 = d4 = 0.0
            applied[j] = True
            refresh = 0
            j += 1
        if refresh == 0:
            c = math.cos(r4)
            s = math.sin(r4)
            refresh = TRIG_REFRESH_STEPS
        refresh -= 1
        # ---- record
        nav_out[k, 0] = r0 + d0
        nav_out[k, 1] = r1 + d1
        nav_out[k, 2] = r2 + d2
        nav_out[k, 3] = r3 + d3
        nav_out[k, 4] = r4 + d4
        ref_out[k, 0] = r0
        ref_out[k, 1] = r1
        ref_out[k, 2] = r2
        ref_out[k, 3] = r3
        ref_out[k, 4] = r4
        Pd_out[k, 0] = p00
        Pd_out[k, 1] = p11
        Pd_out[k, 2] = p22
        Pd_out[k, 3] = p33
        Pd_out[k, 4] = p44
        if store:
            _put_sym(P_post, k, p00, p01, p02, p03, p04, p11, p12, p13, p14, p22, p23, p24,
                     p33, p34, p44)
        if k == n - 1:
            if store:
                for i in range(5):
                    for p in range(5):
                        Phi_out[k, i, p] = 1.0 if i == p else 0.0
            break
        # ---- predict to k+1: eq. (16), (17), van Loan Q
        h = dt[k]
        fx = f_b[k, 0]
        fy = f_b[k, 1]
        w = omega[k]
        b1 = -(s * fx + c * fy)  # F[2, 4] = -f_e, eq. (14), (16)
        b2 = c * fx - s * fy  # F[3, 4] = f_n
        g1 = b1 * h  # Phi[2, 4], eq. (17)
        g2 = b2 * h  # Phi[3, 4]
        # closed-form van Loan Q (see _q_closed_form; F^3 = 0), the powers of h and their
        # constant divisors folded into one product each (no division in the loop)
        hh = h * h
        h3 = hh * h
        t2 = 0.5 * hh  # h^2 / 2
        t3 = h3 * _THIRD  # h^3 / 3
        t3s = h3 * _SIXTH  # h^3 / 6
        t4 = 0.125 * hh * hh  # h^4 / 8
        t5 = hh * h3 * _TWENTIETH  # h^5 / 20
        u11 = b1 * b1 * q4
        u22 = b2 * b2 * q4
        u12 = b1 * b2 * q4
        Q00 = q0 * h + q2 * t3 + u11 * t5
        Q11 = q1 * h + q3 * t3 + u22 * t5
        Q01 = u12 * t5
        Q02 = q2 * t2 + u11 * t4
        Q13 = q3 * t2 + u22 * t4
        Q03 = u12 * t4
        Q04 = b1 * q4 * t3s
        Q14 = b2 * q4 * t3s
        Q22 = q2 * h + u11 * t3
        Q33 = q3 * h + u22 * t3
        Q23 = u12 * t3
        Q24 = b1 * q4 * t2
        Q34 = b2 * q4 * t2
        Q44 = q4 * h
        # dx = Phi dx
        d0 += h * d2
        d1 += h * d3
        d2 += g1 * d4
        d3 += g2 * d4
        # A = Phi P (the entries the upper triangle of A Phi^T needs)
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
        # P = A Phi^T + Q (upper triangle)
        p00 = a00 + h * a02 + Q00
        p01 = a01 + h * a03 + Q01
        p11 = a11 + h * a13 + Q11
        p02 = a02 + g1 * a04 + Q02
        p12 = a12 + g1 * a14 + Q03  # Q[1, 2] = Q[0, 3]
        p22 = a22 + g1 * a24 + Q22
        p03 = a03 + g2 * a04 + Q03
        p13 = a13 + g2 * a14 + Q13
        p23 = a23 + g2 * a24 + Q23
        p33 = a33 + g2 * a34 + Q33
        p04 = a04 + Q04
        p14 = a14 + Q14
        p24 = a24 + Q24
        p34 = a34 + Q34
        p44 = p44 + Q44
        if store:
            for i in range(5):
                for p in range(5):
                    Phi_out[k, i, p] = 1.0 if i == p else 0.0
            Phi_out[k, 0, 2] = h
            Phi_out[k, 1, 3] = h
            Phi_out[k, 2, 4] = g1
            Phi_out[k, 3, 4] = g2
        # strapdown reference, Fig. 6 (as fusion.nav.strapdown.mechanise_step)
        # the mid-interval heading r4 + w h / 2 by rotating (c, s) by half the turn
        ca, sa = _sincos_small(0.5 * w * h)
        cm = c * ca - s * sa
        sm = s * ca + c * sa
        f_n = cm * fx - sm * fy
        f_e = sm * fx + cm * fy
        vn = r2 + f_n * h
        ve = r3 + f_e * h
        r0 += 0.5 * (r2 + vn) * h
        r1 += 0.5 * (r3 + ve) * h
        r2 = vn
        r3 = ve
        r4 = r4 + w * h
        cb = ca * ca - sa * sa  # the whole turn w h (double angle)
        sb = 2.0 * sa * ca
        c, s = c * cb - s * sb, s * cb + c * sb
    return -1


# ---------------------------------------------------------------------------------------------
# Python API
# ---------------------------------------------------------------------------------------------


def _first_bad(ok: NDArray[np.bool_] | np.bool_) -> int:
    return int(np.flatnonzero(~ok)[0])


def _prepare(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_diag, qc_diag, meas_idx,
             meas_shift_s, meas_z, meas_R_diag) -> tuple:
    """The boundary: shapes, finiteness and signs checked once per call, vectorised (one
    reduction per array on the good path; the index of the first bad value only on failure)."""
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
    # one pass per array: the sum of a finite array is finite unless it overflows, which the
    # exact check then decides
    fb_s, w_s, dt_s_ = f_b[start:], omega[start:], dt[start:n - 1]
    if not math.isfinite(float(np.add.reduce(fb_s, axis=None))):
        ok = np.isfinite(fb_s).all(axis=1)
        if not ok.all():
            raise ValueError(f"f_b_m_s2 is not finite at sample {start + _first_bad(ok)}")
    if not math.isfinite(float(np.add.reduce(w_s))):
        ok = np.isfinite(w_s)
        if not ok.all():
            raise ValueError(f"omega_z_rad_s is not finite at sample {start + _first_bad(ok)}")
    if dt_s_.size and not (float(dt_s_.min()) > 0.0 and math.isfinite(float(dt_s_.max()))):
        ok = np.isfinite(dt_s_)
        if not ok.all():
            raise ValueError(f"dt_s is not finite at sample {start + _first_bad(ok)}")
        k = start + _first_bad(dt_s_ > 0.0)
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
        _check_measurements(n, idx, shift, z, R)
    return nav0_a, start, f_b, omega, dt, P0, qc, idx, shift, z, R


def _check_measurements(n: int, idx: NDArray[np.int64], shift: NDArray[np.float64],
                        z: NDArray[np.float64], R: NDArray[np.float64]) -> None:
    if idx.shape[0] > 1 and bool((idx[1:] < idx[:-1]).any()):
        j = _first_bad(idx[1:] >= idx[:-1]) + 1
        raise ValueError(f"meas_idx must be sorted: measurement {j} has {idx[j]} < "
                         f"{idx[j - 1]}")
    if idx[0] < 0 or idx[-1] >= n:
        raise ValueError(f"meas_idx outside 0..{n - 1}: {idx.min()}..{idx.max()}")
    if not math.isfinite(float(np.add.reduce(shift))):
        j = _first_bad(np.isfinite(shift))
        raise ValueError(f"meas_shift_s is not finite at measurement {j}")
    # every observed component (z not NaN) needs a finite z and a finite variance > 0
    with np.errstate(invalid="ignore"):
        good = np.isnan(z) | (np.isfinite(z) & (R > 0.0) & np.isfinite(R))
    if not good.all():
        j, i = np.argwhere(~good)[0]
        raise ValueError(f"measurement {j}, component {STATE_FIELDS[i]}: z={z[j, i]} needs "
                         f"a finite z and a finite variance > 0, got R={R[j, i]}")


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


def _fits(a: NDArray | None, shape: tuple[int, ...], dtype: type = np.float64) -> bool:
    return (a is not None and a.shape == shape and a.dtype == dtype
            and bool(a.flags.c_contiguous) and bool(a.flags.writeable))


def _reuse(out: LkfResult | None, n: int, m: int, start: int, closed_loop: bool,
           store: bool) -> LkfResult:
    """``out``'s arrays when they fit (the kernel overwrites every element), else fresh ones."""
    if out is None or not all((
            _fits(out.nav, (n, 5)), _fits(out.ref, (n, 5)), _fits(out.P_diag, (n, 5)),
            _fits(out.innov, (m, 5)), _fits(out.S_diag, (m, 5)), _fits(out.nis, (m,)),
            _fits(out.meas_applied, (m,), np.bool_))):
        return _empty_result(n, m, start, closed_loop, store)
    if store and not all(_fits(a, s) for a, s in (
            (out.nav_prior, (n, 5)), (out.P_prior, (n, 5, 5)), (out.P_post, (n, 5, 5)),
            (out.Phi, (n, 5, 5)))):
        return _empty_result(n, m, start, closed_loop, store)
    out.start, out.closed_loop = start, closed_loop
    if not store:
        out.nav_prior = out.P_prior = out.P_post = out.Phi = None
    return out


_DUMMY2 = np.empty((0, 5))
_DUMMY3 = np.empty((0, 5, 5))


def run_lkf(nav0: NDArray, start: int, f_b_m_s2: NDArray, omega_z_rad_s: NDArray,
            dt_s: NDArray, P0_diag: NDArray, qc_diag: NDArray, meas_idx: NDArray,
            meas_shift_s: NDArray, meas_z: NDArray, meas_R_diag: NDArray,
            closed_loop: bool = True, store_smoother: bool = False,
            out: LkfResult | None = None) -> LkfResult:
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
    out: a previous result whose arrays are overwritten when their shapes fit (a caller running
    many filters on inputs of one size allocates once); the returned result is ``out`` then.
    """
    args = _prepare(nav0, start, f_b_m_s2, omega_z_rad_s, dt_s, P0_diag, qc_diag, meas_idx,
                    meas_shift_s, meas_z, meas_R_diag)
    nav0_a, start, f_b, omega, dt, P0, qc, idx, shift, z, R = args
    n, m = omega.shape[0], idx.shape[0]
    store = bool(store_smoother)
    res = _reuse(out, n, m, start, bool(closed_loop), store)
    bad = _lkf_core(nav0_a, start, f_b, omega, dt, P0, qc, idx, shift, z, R,
                    bool(closed_loop), store, res.nav, res.ref, res.P_diag,
                    res.innov, res.S_diag, res.nis, res.meas_applied,
                    res.nav_prior if store else _DUMMY2,
                    res.P_prior if store else _DUMMY3,
                    res.P_post if store else _DUMMY3,
                    res.Phi if store else _DUMMY3)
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
