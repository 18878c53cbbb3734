"""Small dense linear algebra for numba loops: Cholesky factor and solve of a leading block.

Shared by the Kalman filter (fusion.nav.kalman), the augmented model and the smoothers; the
matrices are 5x5 to 10x10, where these loops beat calls into LAPACK from a numba loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["chol_solve", "cholesky"]


@njit(cache=True)
def cholesky(S: NDArray[np.float64], m: int, L: NDArray[np.float64]) -> bool:
    """Lower Cholesky factor of S[:m, :m] into L; False if S is not positive definite."""
    for i in range(m):
        for j in range(i + 1):
            acc = S[i, j]
            for p in range(j):
                acc -= L[i, p] * L[j, p]
            if i == j:
                if not acc > 0.0:
                    return False
                L[i, i] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    return True


@njit(cache=True)
def chol_solve(L: NDArray[np.float64], m: int, b: NDArray[np.float64],
                x: NDArray[np.float64]) -> None:
    """Solve (L L^T) x = b for the leading m entries (b and x may be the same array)."""
    for i in range(m):
        acc = b[i]
        for p in range(i):
            acc -= L[i, p] * x[p]
        x[i] = acc / L[i, i]
    for i in range(m - 1, -1, -1):
        acc = x[i]
        for p in range(i + 1, m):
            acc -= L[p, i] * x[p]
        x[i] = acc / L[i, i]
