"""A series route's body: JSON (the Series schema) or, when the Accept header asks for it, the
compact binary body of ``backend.series_view`` (float32 columns, t_gps_s as float64)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

from fastapi import Header, Response

from backend.api.deps import err
from backend.errors import AppError
from backend.schemas import Series, SeriesBatch, SeriesWindowRequest
from backend.series_view import (
    SERIES_BATCH_MEDIA_TYPE,
    SERIES_MEDIA_TYPE,
    SeriesWindow,
    series_window,
    to_binary,
    to_binary_batch,
    to_json,
    wants_binary,
)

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


BatchAccept = Annotated[str | None, Header(description=(
    f"`{SERIES_BATCH_MEDIA_TYPE}` for the binary batch body (a uint32 LE item count, 4 zero "
    "bytes, then per item a uint32 LE length, 4 zero bytes, that many bytes of a binary series "
    "body and zero padding to a multiple of 8); anything else gets JSON"))]

SERIES_BATCH_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {SERIES_BATCH_MEDIA_TYPE: {"schema": {"type": "string",
                                                            "format": "binary"}}},
          "description": "the windows in request order, as JSON (SeriesBatch) or binary "
                         f"(Accept: {SERIES_BATCH_MEDIA_TYPE})"},
    **err(404, 422),
}


def series_body(path: Path, fields: list[str] | None, t0: float | None, t1: float | None,
                max_points: int, accept: str | None, response: Response) -> Series | Response:
    w = series_window(path, fields, t0, t1, max_points)
    if wants_binary(accept):
        return Response(to_binary(w), media_type=SERIES_MEDIA_TYPE, headers={"Vary": "Accept"})
    response.headers["Vary"] = "Accept"
    return Series.model_validate(to_json(w))


def series_batch_body(paths: Mapping[str, Path], items: list[SeriesWindowRequest],
                      accept: str | None, response: Response) -> SeriesBatch | Response:
    """Every item's window of its table (``paths`` by table name), in request order; a 422
    names the item (``items[i].fields``)."""
    windows: list[SeriesWindow] = []
    for i, it in enumerate(items):
        try:
            windows.append(series_window(paths[it.table], it.fields, it.t0, it.t1, it.max_points))
        except AppError as exc:
            raise AppError(exc.status, exc.code, f"items[{i}].{exc.message}",
                           [{**d, "field": f"items[{i}].{d.get('field', '')}"}
                            for d in exc.details]) from exc
    if wants_binary(accept, SERIES_BATCH_MEDIA_TYPE):
        return Response(to_binary_batch(windows), media_type=SERIES_BATCH_MEDIA_TYPE,
                        headers={"Vary": "Accept"})
    response.headers["Vary"] = "Accept"
    return SeriesBatch.model_validate({"items": [to_json(w) for w in windows]})
