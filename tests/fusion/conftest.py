"""Shared fixtures of the fusion tests: the shared field data, skipped when absent."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from fusion.errors import InputFormatError

FIELD_DATA = Path(os.environ.get("FIELD_DATA_DIR", "/work/shared/field-data"))
SAMPLE_DIR = FIELD_DATA / "samples" / "theresienwiese-1998"
REAL_DIR = FIELD_DATA / "real" / "drive_0708"


@pytest.fixture(scope="session")
def sample_dir() -> Path:
    """The simulated sample run (with truth), or skip."""
    if not (SAMPLE_DIR / "run.json").is_file():
        pytest.skip(f"shared sample run not available at {SAMPLE_DIR}")
    return SAMPLE_DIR


@pytest.fixture(scope="session")
def real_dir() -> Path:
    """The real car drive of 2025-07-08 (IMU CSV, .tag, RTKLIB .pos), or skip."""
    if not (REAL_DIR / "gnss_1934_sf.pos").is_file():
        pytest.skip(f"shared real drive not available at {REAL_DIR}")
    return REAL_DIR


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
