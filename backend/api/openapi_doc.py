"""The errors every operation can return, added to the OpenAPI document in one place.

Routes document their own errors (``err(...)`` in backend/api/deps.py); the ones that follow
from the app's layers rather than from the route are added here to every operation, so a new
route cannot forget them:

- 503 ``database_unavailable`` with a ``Retry-After`` header (backend/errors.py), on every
  operation: any of them may meet a database that is down;
- 422 ``validation_error`` on every operation that takes input (path, query or body):
  control characters and over-long values are refused at the boundary (backend/security.py);
- 401 on every operation that needs a user (AUTH_MODE=accounts), 403 on every unsafe one of
  them (a read-only token or link, a cookie session without the CSRF header).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from fastapi import APIRouter, FastAPI
from fastapi.routing import APIRoute

from backend import auth
from backend.errors import DB_RETRY_AFTER_S

ENVELOPE = {"$ref": "#/components/schemas/ErrorEnvelope"}
UNSAFE = frozenset({"POST", "PUT", "PATCH", "DELETE"})
ADDED: dict[int, str] = {
    401: "authentication required (AUTH_MODE=accounts): sign in or send a Bearer token",
    403: "forbidden: a read-only credential, a failed CSRF check or no permission",
    422: "validation error: a parameter or the body is refused (field, message)",
    503: "database unavailable: try again after Retry-After seconds",
}


def _error(status: int) -> dict[str, Any]:
    out: dict[str, Any] = {"description": ADDED[status],
                           "content": {"application/json": {"schema": ENVELOPE}}}
    if status == 503:
        out["headers"] = {"Retry-After": {
            "description": f"seconds to wait before retrying ({DB_RETRY_AFTER_S})",
            "schema": {"type": "integer"}}}
    return out


def add_common_errors(doc: dict[str, Any], prefix: str,
                      routes: list[APIRoute]) -> dict[str, Any]:
    """``doc`` with the common errors added to each operation of ``routes`` (their paths
    below ``prefix``), in place."""
    for route in routes:
        item = doc.get("paths", {}).get(prefix + route.path_format)
        if item is None:
            continue
        public = getattr(route.endpoint, auth.PUBLIC_ATTR, False)
        for method in route.methods or ():
            op = item.get(method.lower())
            if op is None:
                continue
            responses = op.setdefault("responses", {})
            codes = [503]
            if op.get("parameters") or "requestBody" in op:
                codes.append(422)
            if not public:
                codes.append(401)
                if method in UNSAFE:
                    codes.append(403)
            for code in codes:
                responses.setdefault(str(code), _error(code))
                if code == 503:
                    responses[str(code)].setdefault("headers", _error(503)["headers"])
    return doc


def install(app: FastAPI, prefix: str, routers: Iterable[APIRouter]) -> None:
    """``app.openapi()`` returns the document with the common errors of the operations of
    ``routers`` (included in ``app`` below ``prefix``)."""
    routes = [r for router in routers for r in router.routes
              if isinstance(r, APIRoute) and r.include_in_schema]

    build = app.openapi  # FastAPI's own: cached, built again when the routes change
    done: list[int] = []

    def openapi() -> dict[str, Any]:
        doc = build()
        if not done or done[-1] != id(doc):
            add_common_errors(doc, prefix, routes)
            done.append(id(doc))
        return doc

    app.openapi = openapi  # type: ignore[method-assign]
