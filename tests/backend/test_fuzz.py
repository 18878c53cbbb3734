"""Property-based fuzzing of the whole REST API from its own OpenAPI document (schemathesis):
a few generated requests per operation against the real app and database (the conftest
fixtures: SQLite, and PostgreSQL when TEST_POSTGRES_URL is set); no response may be a 5xx, and
every response must match the documented status codes, content types and schemas."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.main import create_app

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis not installed "
                                   "(pip install -e '.[dev]')")
from hypothesis import HealthCheck, Phase, given  # noqa: E402
from hypothesis import settings as hsettings  # noqa: E402

EXAMPLES_PER_OPERATION = 4


def test_api_fuzz(settings: Settings, db: Database, sim_dir: Path) -> None:
    app = create_app(settings, db)
    with TestClient(app) as c:  # one real recording, so that list endpoints return items
        files = [("files", (p.name, p.read_bytes())) for p in sorted(sim_dir.iterdir())]
        assert c.post("/api/v1/recordings", files=files).status_code == 201
        schema = schemathesis.openapi.from_asgi("/api/v1/openapi.json", app)
        failures: list[str] = []
        n_ops = 0
        for result in schema.get_all_operations():
            op = result.ok()
            n_ops += 1

            @given(case=op.as_strategy())
            @hsettings(max_examples=EXAMPLES_PER_OPERATION, deadline=None, derandomize=True,
                       phases=[Phase.explicit, Phase.generate], database=None,
                       suppress_health_check=list(HealthCheck))
            def run(case: schemathesis.Case) -> None:
                case.call_and_validate()

            try:
                run()
            except Exception as exc:  # collect every operation's failure, report them all
                failures.append(f"{op.label}: {type(exc).__name__}: {exc}"[:3000])
    assert n_ops > 20
    assert not failures, "\n\n".join(failures)
