"""Shared test fixtures: where the (optional) shared field data lives."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

FIELD_DATA = Path(os.environ.get("FIELD_DATA_DIR", "/work/shared/field-data"))


def field_data_path(*parts: str) -> Path:
    """A path inside the shared field data, or skip the test with the reason."""
    p = FIELD_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared field data not found at {p} (set FIELD_DATA_DIR): test skipped")
    return p


@pytest.fixture(scope="session")
def sample_run_dir() -> Path:
    """The shared simulated sample run with its truth (skips when absent)."""
    return field_data_path("samples", "theresienwiese-1998")


@pytest.fixture(scope="session")
def real_drive_dir() -> Path:
    """The shared real drive (drive_0708, BSD-3, see its LICENSE; skips when absent)."""
    return field_data_path("real", "drive_0708")
