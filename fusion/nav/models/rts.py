"""Rauch-Tung-Striebel fixed-interval smoother for an n-state filter (numba).

Works on TOTAL states about the stored reference, so the closed-loop resets do not matter::

    x_post[k]  total estimate after the updates at k   (reference + dx_post, dx_post = 0 closed)
    x_prior[k] total prediction at k before its updates
    C_k   = P_post[k] Phi_k^T P_prior[k+1]^-1          (Phi_k: transition k -> k+1)
    x_s[k] = x_post[k] + C_k (x_s[k+1] - x_prior[k+1])
    P_s[k] = P_post[k] + C_k (P_s[k+1] - P_prior[k+1]) C_k^T

The differences ``x_s[k+1] - x_prior[k+1]`` are error states about the point the filter
linearised at (component ``angle_idx`` wrapped to [-pi, pi)). For a linear model this is exactly
``filterpy.kalman.rts_smoother`` (tests/fusion/test_augmented.py checks it to 1e-9).
Rows before ``start`` take the smoothed values of ``start``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from fusion.errors import ProcessingError
from fusion.nav.nblinalg import chol_solve as _chol_solve
from fusion.nav.nblinalg import cholesky as _chol

__all__ = ["rts_smooth_total"]


@njit(cache=True)
def _rts_core(x_post, x_prior, P_post, P_prior, Phi, start, angle_idx, x_s, P_s_diag,
              P_s_last) -> int:
    n, nx = x_post.shape
    # explicit loops, no slice assignments: numba compiles those slowly
    Ps = np.empty((nx, nx))
    for i in range(nx):
        for j in range(nx):
            Ps[i, j] = P_post[n - 1, i, j]
    Pn = np.zeros((nx, nx))
    L = np.zeros((nx, nx))
    B = np.zeros((nx, nx))
    C = np.zeros((nx, nx))
    E = np.zeros((nx, nx))
    col = np.zeros(nx)
    dz = np.zeros(nx)
    for i in range(nx):
        x_s[n - 1, i] = x_post[n - 1, i]
        P_s_diag[n - 1, i] = Ps[i, i]
    for k in range(n - 2, start - 1, -1):
        if not _chol(P_prior[k + 1], nx, L):
            return k + 1
        # B = Phi_k P_post[k]; C^T = P_prior[k+1]^-1 B
        for i in range(nx):
            for j in range(nx):
                acc = 0.0
                for q in range(nx):
                    acc += Phi[k, i, q] * P_post[k, q, j]
                B[i, j] = acc
        for j in range(nx):
            for i in range(nx):
                col[i] = B[i, j]
            _chol_solve(L, nx, col, col)
            for i in range(nx):
                C[j, i] = col[i]
        for i in range(nx):
            dz[i] = x_s[k + 1, i] - x_prior[k + 1, i]
        if angle_idx >= 0:
            a = dz[angle_idx]
            dz[angle_idx] = a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))
        for i in range(nx):
            acc = 0.0
            for q in range(nx):
                acc += C[i, q] * dz[q]
            x_s[k, i] = x_post[k, i] + acc
        for i in range(nx):
            for j in range(nx):
                acc = 0.0
                for q in range(nx):
                    acc += C[i, q] * (Ps[q, j] - P_prior[k + 1, q, j])
                E[i, j] = acc
        for i in range(nx):
            for j in range(nx):
                acc = P_post[k, i, j]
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
    for i in range(nx):
        for j in range(nx):
            P_s_last[i, j] = Ps[i, j]
    for k in range(start):
        for i in range(nx):
            x_s[k, i] = x_s[start, i]
            P_s_diag[k, i] = P_s_diag[start, i]
    return -1


def rts_smooth_total(x_post: NDArray, x_prior: NDArray, P_post: NDArray, P_prior: NDArray,
                     Phi: NDArray, start: int = 0, angle_idx: int = -1
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Smooth (n, nx) total states; returns ``(x_s, P_s_diag, P_s[start])``.

    ``Phi[k]`` is the transition from sample k to k+1 (``Phi[n-1]`` unused), ``P_prior[k]`` /
    ``P_post[k]`` the covariances before / after the updates at k.
    """
    f = np.ascontiguousarray
    xp = f(x_post, dtype=np.float64)
    n, nx = xp.shape
    for name, a, shape in (("x_prior", x_prior, (n, nx)), ("P_post", P_post, (n, nx, nx)),
                           ("P_prior", P_prior, (n, nx, nx)), ("Phi", Phi, (n, nx, nx))):
        if np.shape(a) != shape:
            raise ValueError(f"{name} must have shape {shape}, got {np.shape(a)}")
    if not 0 <= start < n:
        raise ValueError(f"start={start} outside 0..{n - 1}")
    x_s = np.empty((n, nx))
    P_s_diag = np.empty((n, nx))
    P_first = np.empty((nx, nx))
    bad = _rts_core(xp, f(x_prior, dtype=np.float64), f(P_post, dtype=np.float64),
                    f(P_prior, dtype=np.float64), f(Phi, dtype=np.float64), int(start),
                    int(angle_idx), x_s, P_s_diag, P_first)
    if bad >= 0:
        raise ProcessingError(f"prior covariance not positive definite at sample {bad}: "
                              "the smoother needs process noise on every state")
    return x_s, P_s_diag, P_first
