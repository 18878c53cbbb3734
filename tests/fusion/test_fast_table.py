"""fusion.io._common._fast_table: numpy for small tables, pandas for large, the same answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusion.io import _common


def _numpy(text: str, sep: str) -> np.ndarray | None:
    return _common._fast_table(text, sep)  # small texts take numpy's path


def test_small_texts_take_numpy_and_large_ones_pandas(monkeypatch: pytest.MonkeyPatch) -> None:
    text = "1 2\n3 4\n"
    assert len(text) <= _common.NUMPY_TABLE_MAX_CHARS
    monkeypatch.setattr(_common, "NUMPY_TABLE_MAX_CHARS", 3)
    calls: list[str] = []
    real = _common._pandas_table
    monkeypatch.setattr(_common, "_pandas_table",
                        lambda t, s: calls.append(s) or real(t, s))
    assert np.array_equal(_common._fast_table(text, r"\s+"), [[1, 2], [3, 4]])
    assert calls == [r"\s+"]


def test_sample_daq_values_are_the_same_through_both(sample_dir: Path) -> None:
    text = (sample_dir / "daq.txt").read_text()
    body = _common.blank_comments(text)
    a = _numpy(body, r"\s+")
    b = _common._pandas_table(body, r"\s+")
    assert a is not None and b is not None and a.shape == (17945, 8)
    assert np.array_equal(a, b)  # bit for bit


@pytest.mark.parametrize("token", ["1_0", "0x1", "1d5", "1.5e", "\u0661", "nan", "inf",
                                   "1e999", "NA", "true", "1.0.0", "", "+.5", "-0", "2.5E-3"])
@pytest.mark.parametrize("sep", [r"\s+", ",", ";"])
def test_the_same_tokens_pass_and_fail_through_both(token: str, sep: str) -> None:
    d = " " if sep == r"\s+" else sep
    text = f"1{d}2\n{token}{d}3\n"
    a = _numpy(text, sep)
    b = _common._pandas_table(text, sep)
    assert (a is None) == (b is None)
    if a is not None:
        assert np.array_equal(a, b)
