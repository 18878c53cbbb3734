"""A series route's body: JSON (the Series schema) or, when the Accept header asks for it, the
compact binary body of ``backend.series_view`` (float32 columns, t_gps_s as float64)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from fastapi import Header, Response

from backend.api.deps import err
from backend.schemas import Series
from backend.series_view import SERIES_MEDIA_TYPE, series_window, to_binary, to_json, wants_binary

Accept = Annotated[str | None, Header(description=(
    f"`{SERIES_MEDIA_TYPE}` for the binary body (a uint32 LE header length, a JSON header "
    "naming the columns, padding to 8 bytes, then the columns little-endian: t_gps_s float64, "
    "the others float32, NaN for missing); anything else gets JSON"))]

SERIES_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {SERIES_MEDIA_TYPE: {"schema": {"type": "string", "format": "binary"}}},
          "description": "the window, as JSON (Series) or binary (Accept: "
                         f"{SERIES_MEDIA_TYPE})"},
    **err(404, 422),
}


def series_body(path: Path, fields: list[str] | None, t0: float | None, t1: float | None,
                max_points: int, accept: str | None, response: Response) -> Series | Response:
    w = series_window(path, fields, t0, t1, max_points)
    if wants_binary(accept):
        return Response(to_binary(w), media_type=SERIES_MEDIA_TYPE, headers={"Vary": "Accept"})
    response.headers["Vary"] = "Accept"
    return Series.model_validate(to_json(w))
