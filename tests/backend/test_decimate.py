"""backend.decimate: bounds, extremes kept, order, NaN handling."""

from __future__ import annotations

import numpy as np
import pytest

from backend.decimate import minmax_indices, window


def test_short_series_is_returned_whole() -> None:
    x = np.arange(10.0)
    assert minmax_indices([x], 10).tolist() == list(range(10))


@pytest.mark.parametrize("n,max_points,k", [(100_000, 2000, 1), (18_001, 500, 3), (5000, 7, 2),
                                             (1001, 1000, 1)])
def test_bound_and_extremes(n: int, max_points: int, k: int) -> None:
    rng = np.random.default_rng(42)
    cols = [np.cumsum(rng.standard_normal(n)) for _ in range(k)]
    idx = minmax_indices(cols, max_points)
    assert 0 < len(idx) <= max_points
    assert np.all(np.diff(idx) > 0)  # strictly increasing: time order, no duplicates
    for c in cols:
        assert c[idx].min() == c.min()
        assert c[idx].max() == c.max()


def test_spike_survives() -> None:
    x = np.zeros(50_000)
    x[31_337] = 9.0
    x[12_345] = -4.0
    idx = minmax_indices([x], 100)
    assert 31_337 in idx and 12_345 in idx


def test_every_bucket_keeps_its_extremes() -> None:
    # sine with 20 periods: 2000-point budget, the decimated curve keeps every crest and trough
    t = np.linspace(0.0, 20.0, 200_001)
    x = np.sin(2 * np.pi * t)
    idx = minmax_indices([x], 2000)
    kept = x[idx]
    assert np.sum(kept > 0.9999) >= 20 and np.sum(kept < -0.9999) >= 20


def test_nan_ignored_and_all_nan_bucket() -> None:
    x = np.full(10_000, np.nan)
    x[5000:] = np.linspace(0, 1, 5000)
    idx = minmax_indices([x], 100)
    assert len(idx) <= 100
    assert np.nanmax(x[idx]) == 1.0 and np.nanmin(x[idx]) == 0.0


def test_more_fields_than_budget_falls_back_to_stride() -> None:
    cols = [np.arange(1000.0)] * 6
    idx = minmax_indices(cols, 10)
    assert len(idx) == 10 and idx[0] == 0 and idx[-1] == 999


def test_bad_max_points() -> None:
    with pytest.raises(ValueError, match="max_points"):
        minmax_indices([np.arange(5.0)], 0)


def test_window_inclusive() -> None:
    t = np.arange(0.0, 10.0, 0.5)
    sl = window(t, 2.0, 4.0)
    assert t[sl].tolist() == [2.0, 2.5, 3.0, 3.5, 4.0]
    assert t[window(t, None, None)].size == t.size
    assert t[window(t, 11.0, 12.0)].size == 0
