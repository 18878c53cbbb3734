"""Every operation of the OpenAPI document lists the errors the app's layers can return:
503 with Retry-After (database down), 422 where it takes input, 401 / 403 where it needs a
user (backend/api/openapi_doc.py). A new route cannot forget them. (A real 503 with its
Retry-After, against a PostgreSQL that is stopped and started: test_db_outage.py.)"""

from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient

from backend import auth
from backend.errors import DB_RETRY_AFTER_S
from backend.main import API, ROUTERS

ENVELOPE = {"$ref": "#/components/schemas/ErrorEnvelope"}


def _operations(doc: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    return [(m.upper(), p, op) for p, item in doc["paths"].items() for m, op in item.items()]


def _public() -> set[tuple[str, str]]:
    """(method, path) of the routes marked ``auth.public``."""
    return {(m, API + r.path) for router in ROUTERS for r in router.routes
            if getattr(getattr(r, "endpoint", None), auth.PUBLIC_ATTR, False)
            for m in getattr(r, "methods", ())}


def test_every_operation_comes_from_the_listed_routers(client: TestClient) -> None:
    """The routers the errors are added from are all the app has (none forgotten)."""
    doc = client.get(f"{API}/openapi.json").json()
    listed = {(m, API + r.path) for router in ROUTERS for r in router.routes
              if getattr(r, "include_in_schema", False) for m in getattr(r, "methods", ())}
    assert {(m, p) for m, p, _ in _operations(doc)} == listed


def test_every_operation_documents_503_with_retry_after(client: TestClient) -> None:
    doc = client.get("/api/v1/openapi.json").json()
    ops = _operations(doc)
    assert len(ops) >= 80
    missing = [f"{m} {p}" for m, p, op in ops if "503" not in op["responses"]]
    assert missing == []
    for m, p, op in ops:
        r503 = op["responses"]["503"]
        assert r503["headers"]["Retry-After"]["schema"]["type"] == "integer", (m, p)
        if (m, p) == ("GET", "/api/v1/ready"):  # its own answer: "starting", never the database
            assert r503["content"]["application/json"]["schema"] == {
                "$ref": "#/components/schemas/Ready"}
            continue
        assert r503["content"]["application/json"]["schema"] == ENVELOPE, (m, p)
        assert str(DB_RETRY_AFTER_S) in r503["headers"]["Retry-After"]["description"]


def test_every_operation_with_input_documents_422_and_protected_ones_401_403(
        client: TestClient) -> None:
    doc = client.get("/api/v1/openapi.json").json()
    public = _public()
    assert ("POST", "/api/v1/auth/login") in public and ("GET", "/api/v1/health") in public
    no_422, no_401, no_403 = [], [], []
    for m, p, op in _operations(doc):
        codes = set(op["responses"])
        if (op.get("parameters") or "requestBody" in op) and "422" not in codes:
            no_422.append(f"{m} {p}")
        if (m, p) in public:
            continue
        if "401" not in codes:
            no_401.append(f"{m} {p}")
        if m in ("POST", "PUT", "PATCH", "DELETE") and "403" not in codes:
            no_403.append(f"{m} {p}")
    assert (no_422, no_401, no_403) == ([], [], [])
    # public operations do not claim a 401 they never give
    assert "401" not in doc["paths"]["/api/v1/health"]["get"]["responses"]
