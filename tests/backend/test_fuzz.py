"""Property-based fuzzing of the whole REST API from its own OpenAPI document (schemathesis):
a few generated requests per operation against the real app and database (the conftest
fixtures: SQLite, and PostgreSQL when TEST_POSTGRES_URL is set); no response may be a 5xx, and
every response must match the documented status codes, content types and schemas."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any
from urllib.parse import quote, unquote

import pytest
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.main import create_app

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis not installed "
                                   "(pip install -e '.[dev]')")
from hypothesis import HealthCheck, Phase, given  # noqa: E402
from hypothesis import settings as hsettings  # noqa: E402
from schemathesis.specs.openapi.checks import positive_data_acceptance  # noqa: E402

EXAMPLES_PER_OPERATION = 8
# the content of a recording (PPS pulses, GPS overlap, ...) cannot be expressed in a schema: a
# schema-valid upload may rightly be refused with a 422, so that one check is off for it (all
# the others stay on: no 5xx, documented status codes, content types and response schemas)
CONTENT_CHECKED = {"POST /api/v1/recordings"}


_NOT_TEXT = re.compile(r"[\x00-\x1f\x7f\ud800-\udfff]")


def _printable(value: Any) -> Any:
    """Strings with control characters and surrogates replaced (same length): the API refuses
    those everywhere (docs/reliability.md "Limits"; tested in test_boundary.py), a rule the
    OpenAPI document does not repeat on every string."""
    if isinstance(value, str):
        return _NOT_TEXT.sub("_", value)
    if isinstance(value, dict):
        return {_printable(k): _printable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_printable(v) for v in value]
    return value


def _printable_case(case: Any) -> Any:
    if case.path_parameters:  # already percent-encoded by the generator
        case.path_parameters = {k: quote(_printable(unquote(v)), safe="")
                                if isinstance(v, str) else v
                                for k, v in case.path_parameters.items()}
    for attr in ("query", "body"):
        v = getattr(case, attr, None)
        if isinstance(v, dict | list | str):
            setattr(case, attr, _printable(v))
    return case


def fuzz_operation(op: Any) -> str | None:
    """Run the generated cases of one operation; the failure text or None."""
    excluded = [positive_data_acceptance] if op.label in CONTENT_CHECKED else []

    @given(case=op.as_strategy().map(_printable_case))
    @hsettings(max_examples=EXAMPLES_PER_OPERATION, deadline=None, derandomize=True,
               phases=[Phase.explicit, Phase.generate], database=None,
               suppress_health_check=list(HealthCheck))
    def run(case: Any) -> None:
        case.call_and_validate(excluded_checks=excluded)

    try:
        run()
    except (Exception, BaseExceptionGroup) as exc:  # collect every operation's failure
        return f"{op.label}: {type(exc).__name__}: {exc}"[:3000]
    return None


def test_api_fuzz(settings: Settings, db: Database, sim_dir: Path) -> None:
    app = create_app(settings, db)
    with TestClient(app) as c:  # one real recording, so that list endpoints return items
        files = [("files", (p.name, p.read_bytes())) for p in sorted(sim_dir.iterdir())]
        assert c.post("/api/v1/recordings", files=files).status_code == 201
        schema = schemathesis.openapi.from_asgi("/api/v1/openapi.json", app)
        ops = [result.ok() for result in schema.get_all_operations()]
        failures = [f for f in map(fuzz_operation, ops) if f]
    assert len(ops) > 20
    assert not failures, "\n\n".join(failures)
