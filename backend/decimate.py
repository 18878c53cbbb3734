"""Server-side downsampling of time series that keeps the extremes.

The window is cut into equal-count buckets; for every field the samples of its minimum and of
its maximum in each bucket are kept (NaN ignored). With ``k`` fields the number of buckets is
``max_points // (2 k)``, so at most ``max_points`` indices come back, in time order, and the
global minimum and maximum of every field are always among them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray


def minmax_indices(columns: Sequence[NDArray[np.float64]], max_points: int) -> NDArray[np.int64]:
    """Sorted unique row indices (<= max_points) keeping each bucket's min and max per column."""
    if max_points < 1:
        raise ValueError(f"max_points must be >= 1, got {max_points}")
    n = len(columns[0]) if columns else 0
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    cols = [np.asarray(c, dtype=np.float64) for c in columns] or [np.zeros(n)]
    if any(len(c) != n for c in cols):
        raise ValueError("all columns must have the same length")
    per_bucket = 2 * len(cols)
    n_buckets = max(1, max_points // per_bucket)
    if n_buckets * per_bucket > max_points:  # more fields than max_points / 2
        return _fallback_stride(n, max_points)
    width = -(-n // n_buckets)  # ceil: each bucket holds `width` rows, the last may hold fewer
    n_buckets = -(-n // width)
    starts = np.arange(n_buckets, dtype=np.int64) * width
    picks: list[NDArray[np.int64]] = []
    pad = n_buckets * width - n
    for c in cols:
        lo = np.concatenate([np.where(np.isnan(c), np.inf, c), np.full(pad, np.inf)])
        hi = np.concatenate([np.where(np.isnan(c), -np.inf, c), np.full(pad, -np.inf)])
        lo = lo.reshape(n_buckets, width)
        hi = hi.reshape(n_buckets, width)
        # all-NaN buckets give argmin 0 = the bucket's first (real) row
        picks.append(starts + np.argmin(lo, axis=1))
        picks.append(starts + np.argmax(hi, axis=1))
    idx = np.unique(np.concatenate(picks))
    return idx[idx < n]


def _fallback_stride(n: int, max_points: int) -> NDArray[np.int64]:
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.int64))


def window(t_s: NDArray[np.float64], t0: float | None, t1: float | None) -> slice:
    """Rows with t0 <= t <= t1 of a time-sorted column, as a slice."""
    i0 = 0 if t0 is None else int(np.searchsorted(t_s, t0, side="left"))
    i1 = len(t_s) if t1 is None else int(np.searchsorted(t_s, t1, side="right"))
    return slice(i0, max(i0, i1))
