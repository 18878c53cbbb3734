"""Shared fixtures of the fusion tests: the shared field data, skipped when absent."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from field_data import field_data_path

from fusion.errors import InputFormatError


@pytest.fixture(scope="session")
def sample_dir() -> Path:
    """The simulated sample run (with truth), or skip."""
    return field_data_path("samples", "theresienwiese-1998", "run.json").parent


@pytest.fixture(scope="session")
def real_dir() -> Path:
    """The real car drive of 2025-07-08 (IMU CSV, .tag, RTKLIB .pos), or skip."""
    return field_data_path("real", "drive_0708", "gnss_1934_sf.pos").parent


def _raises_at(
    call: Callable[[], Any],
    *,
    file: str,
    line: int | None = None,
    epoch: int | None = None,
    field: str | None = None,
    match: str | None = None,
) -> InputFormatError:
    """Run ``call``; it must raise InputFormatError with exactly these locations."""
    with pytest.raises(InputFormatError) as info:
        call()
    err = info.value
    assert err.file == file, str(err)
    assert err.line == line, str(err)
    assert err.epoch == epoch, str(err)
    assert err.field == field, str(err)
    text = str(err)
    assert file in text
    if line is not None:
        assert f"line {line}" in text
    if epoch is not None:
        assert f"epoch {epoch}" in text
    if field is not None:
        assert field in text
    if match is not None:
        assert match in err.message, err.message
    return err


@pytest.fixture
def raises_at() -> Callable[..., InputFormatError]:
    """``raises_at(call, file=, line=, epoch=, field=, match=)``: call must raise an
    InputFormatError with exactly these locations, all named in its message."""
    return _raises_at
