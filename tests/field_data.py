"""Where the shared field data lives for the tests: ``FIELD_DATA_DIR``, by default the
``shared/field-data`` folder beside the repository (``../shared/field-data`` from its root).

Only tests use it; the project never needs it. A test whose data is absent is skipped with the
path in the message.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIELD_DATA = Path(os.environ.get("FIELD_DATA_DIR", REPO.parent / "shared" / "field-data"))


def field_data_path(*parts: str) -> Path:
    """A path inside the shared field data, or skip the test with the reason."""
    p = FIELD_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared field data not found at {p} (set FIELD_DATA_DIR): test skipped")
    return p
