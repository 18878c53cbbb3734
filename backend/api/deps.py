"""Dependencies as Annotated aliases, so routes read as typed parameters."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, Query, Request

from backend.config import Settings
from backend.db import Database
from backend.schemas import ErrorEnvelope


def _db(request: Request) -> Database:
    return request.app.state.db  # type: ignore[no-any-return]


def _settings(request: Request) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


DbDep = Annotated[Database, Depends(_db)]
SettingsDep = Annotated[Settings, Depends(_settings)]
Limit = Annotated[int, Query(ge=1, le=500, description="page size")]
Offset = Annotated[int, Query(ge=0, le=2**31 - 1, description="rows to skip")]
MaxPoints = Annotated[int, Query(ge=2, le=100_000, description="upper bound of returned points")]
T0 = Annotated[float | None, Query(description="window start, t_gps_s (inclusive)")]
T1 = Annotated[float | None, Query(description="window end, t_gps_s (inclusive)")]
Fields = Annotated[str | None, Query(description="comma separated column names")]


def err(*codes: int) -> dict[int | str, dict[str, Any]]:
    return {c: {"model": ErrorEnvelope} for c in codes}


def err_json(*codes: int) -> dict[int | str, dict[str, Any]]:
    """The error envelope of a route whose success is not JSON (an HTML or file download): the
    errors are still JSON, which ``model`` would document under the route's media type."""
    return {c: {"description": "error", "content": {"application/json": {
        "schema": {"$ref": "#/components/schemas/ErrorEnvelope"}}}} for c in codes}


def split_fields(fields: str | None) -> list[str] | None:
    if not fields:
        return None
    return [f.strip() for f in fields.split(",") if f.strip()]
