"""Rauch-Tung-Striebel fixed-interval smoother over an LKF run (``fusion.nav.kalman.run_lkf``).

Closed loop resets the error state after every update (the correction goes into the strapdown
reference), so the smoother cannot work on the stored ``dx`` alone. It works on total-state
estimates about the stored reference instead, which covers both loop modes:

    x_post[k]  = ref[k] + dx_post[k]          (``LkfResult.nav``)
    x_prior[k] = mechanised reference + Phi dx (``LkfResult.nav_prior``)
    C_k        = P_post[k] Phi_k^T P_prior[k+1]^-1
    x_s[k]     = x_post[k] + C_k (x_s[k+1] - x_prior[k+1])
    P_s[k]     = P_post[k] + C_k (P_s[k+1] - P_prior[k+1]) C_k^T

The difference ``x_s[k+1] - x_prior[k+1]`` is an error state about the reference the filter
linearised at (eq. 10), so this is the error-state RTS of the linearised model (and exactly the
linear RTS when the model is linear). Rows before the run's ``start`` (vehicle at rest) take the
smoothed state and covariance of ``start``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fusion.errors import ProcessingError
from fusion.nav.kalman import LkfResult
from fusion.nav.nblinalg import chol_solve as _chol_solve
from fusion.nav.nblinalg import cholesky as _cholesky

__all__ = ["SmoothResult", "rts_smooth"]


@dataclass
class SmoothResult:
    """nav (n, 5) smoothed total state; P_diag (n, 5) diagonal of the smoothed covariance."""

    nav: NDArray[np.float64]
    P_diag: NDArray[np.float64]


@njit(cache=True)
def _rts_core(nav_post, nav_prior, P_post, P_prior, Phi, start, x_s, P_s_diag) -> int:
    """Returns -1, or the sample k+1 whose prior covariance is not positive definite."""
    n = nav_post.shape[0]
    # explicit loops, no slice assignments: numba compiles those slowly
    Ps = np.empty((5, 5))  # smoothed covariance of sample k+1
    for i in range(5):
        for j in range(5):
            Ps[i, j] = P_post[n - 1, i, j]
    Pn = np.zeros((5, 5))
    L = np.zeros((5, 5))
    B = np.zeros((5, 5))
    C = np.zeros((5, 5))
    D = np.zeros((5, 5))
    E = np.zeros((5, 5))
    col = np.zeros(5)
    dz = np.zeros(5)
    for i in range(5):
        x_s[n - 1, i] = nav_post[n - 1, i]
        P_s_diag[n - 1, i] = Ps[i, i]
    for k in range(n - 2, start - 1, -1):
        if not _cholesky(P_prior[k + 1], 5, L):
            return k + 1
        # B = Phi_k P_post[k] = (P_post[k] Phi_k^T)^T ; C^T = P_prior[k+1]^-1 B
        for i in range(5):
            for j in range(5):
                acc = 0.0
                for q in range(5):
                    acc += Phi[k, i, q] * P_post[k, q, j]
                B[i, j] = acc
        for j in range(5):
            for i in range(5):
                col[i] = B[i, j]
            _chol_solve(L, 5, col, col)
            for i in range(5):
                C[j, i] = col[i]
        for i in range(5):
            dz[i] = x_s[k + 1, i] - nav_prior[k + 1, i]
        for i in range(5):
            acc = 0.0
            for q in range(5):
                acc += C[i, q] * dz[q]
            x_s[k, i] = nav_post[k, i] + acc
        for i in range(5):
            for j in range(5):
                D[i, j] = Ps[i, j] - P_prior[k + 1, i, j]
        for i in range(5):
            for j in range(5):
                acc = 0.0
                for q in range(5):
                    acc += C[i, q] * D[q, j]
                E[i, j] = acc
        for i in range(5):
            for j in range(5):
                acc = P_post[k, i, j]
                for q in range(5):
                    acc += E[i, q] * C[j, q]
                Pn[i, j] = acc
        for i in range(5):
            for j in range(i):
                a = 0.5 * (Pn[i, j] + Pn[j, i])
                Pn[i, j] = a
                Pn[j, i] = a
        for i in range(5):
            for j in range(5):
                Ps[i, j] = Pn[i, j]
            P_s_diag[k, i] = Ps[i, i]
    for k in range(start):
        for i in range(5):
            x_s[k, i] = x_s[start, i]
            P_s_diag[k, i] = P_s_diag[start, i]
    return -1


def rts_smooth(result: LkfResult) -> SmoothResult:
    """Smooth a ``run_lkf(..., store_smoother=True)`` result (closed or open loop)."""
    if result.P_prior is None or result.P_post is None or result.Phi is None \
            or result.nav_prior is None:
        raise ValueError("rts_smooth needs an LKF run with store_smoother=True")
    n = result.nav.shape[0]
    x_s = np.empty((n, 5))
    P_s_diag = np.empty((n, 5))
    f = np.ascontiguousarray
    bad = _rts_core(f(result.nav, dtype=np.float64), f(result.nav_prior, dtype=np.float64),
                    f(result.P_post, dtype=np.float64), f(result.P_prior, dtype=np.float64),
                    f(result.Phi, dtype=np.float64), int(result.start), x_s, P_s_diag)
    if bad >= 0:
        raise ProcessingError(f"prior covariance not positive definite at sample {bad}; "
                              "a zero process noise (qc_diag) cannot be smoothed")
    if not math.isfinite(float(x_s[result.start:].sum())):
        raise ProcessingError("smoother produced non-finite states")
    return SmoothResult(nav=x_s, P_diag=P_s_diag)
