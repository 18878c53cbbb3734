"""Solutions: create (one or a batch), list, get, delete, series (one window or a batch), CSV
and Parquet downloads."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Response
from fastapi.responses import FileResponse, HTMLResponse, StreamingResponse

from backend import auth
from backend.api.deps import (
    T0,
    T1,
    DbDep,
    Fields,
    Limit,
    MaxPoints,
    Offset,
    SettingsDep,
    err,
    err_json,
    split_fields,
)
from backend.api.series_body import (
    SERIES_BATCH_RESPONSES,
    SERIES_RESPONSES,
    Accept,
    BatchAccept,
    series_batch_body,
    series_body,
)
from backend.auth import CurrentUser, Viewer
from backend.errors import AppError, fusion_error_body, not_found
from backend.jobs.dispatch import notify
from backend.jobs.tasks import code_version
from backend.report import solution_report_html, trajectory_geojson, trajectory_kml
from backend.results import TRAJECTORY_COLUMNS, csv_lines, parquet_columns
from backend.schemas import (
    Page,
    Series,
    SeriesBatch,
    SeriesBatchRequest,
    SeriesColumns,
    SolutionBatchCreate,
    SolutionCreate,
    SolutionList,
    SolutionPublic,
)
from backend.storage import get_store, keys
from backend.store import solutions as store

router = APIRouter(tags=["solutions"])


def _validated(items: list[SolutionCreate], batch: bool) -> list[tuple[str, dict[str, Any]]]:
    from fusion.errors import ConfigError
    from fusion.pipeline import parse_config

    out = []
    for i, it in enumerate(items):
        try:
            cfg = parse_config(it.config)
        except ConfigError as exc:
            inner = fusion_error_body(exc, prefix=f"configs[{i}]." if batch else "config.")
            raise AppError(422, inner["code"], inner["message"], inner["details"]) from exc
        out.append((it.name or "", cfg.to_dict()))
    return out


@router.post("/recordings/{rec_id}/solutions", response_model=SolutionPublic, status_code=202,
             responses=err(404, 409, 422))
def create_solution(rec_id: str, body: SolutionCreate, p: CurrentUser, db: DbDep,
                    settings: SettingsDep) -> SolutionPublic:
    auth.require(db, p, "recording", rec_id, "write")
    items = _validated([body], batch=False)
    sols, job_ids = store.create_many(db, settings, rec_id, items, code_version(), p.user_id,
                                      field_prefix="config.")
    notify(settings, job_ids)
    return store.get(db, sols[0].id)


@router.post("/recordings/{rec_id}/solutions:batch", response_model=SolutionList,
             status_code=202, responses=err(404, 409, 422))
def create_solutions(rec_id: str, body: SolutionBatchCreate, p: CurrentUser, db: DbDep,
                     settings: SettingsDep) -> SolutionList:
    auth.require(db, p, "recording", rec_id, "write")
    items = _validated(body.configs, batch=True)
    sols, job_ids = store.create_many(db, settings, rec_id, items, code_version(), p.user_id)
    notify(settings, job_ids)
    return SolutionList(items=[store.get(db, s.id) for s in sols])


@router.get("/solutions", response_model=Page[SolutionPublic], responses=err(422))
def list_solutions(
    p: Viewer, db: DbDep, limit: Limit = 50, offset: Offset = 0,
    sort: Annotated[str, Query(json_schema_extra={"pattern": r"^-?(created_at|name|metrics\.\w+)$"},
                               description="created_at|name|metrics.<key>, '-' = descending")]
    = "-created_at",
    recording_id: str | None = None,
    status: Annotated[str | None,
                      Query(pattern="^(queued|running|succeeded|failed|cancelled)$")] = None,
) -> Page[SolutionPublic]:
    return store.list_(db, limit, offset, sort, recording_id, status, auth.solution_clause(p))


@router.get("/solutions/{sol_id}", response_model=SolutionPublic, responses=err(404))
def get_solution(sol_id: str, p: Viewer, db: DbDep) -> SolutionPublic:
    auth.require(db, p, "solution", sol_id)
    return store.get(db, sol_id)


@router.delete("/solutions/{sol_id}", status_code=204, response_class=Response,
               responses=err(403, 404))
def delete_solution(sol_id: str, p: CurrentUser, db: DbDep, settings: SettingsDep) -> Response:
    auth.require(db, p, "solution", sol_id, "write")
    store.delete(db, settings, sol_id)
    return Response(status_code=204)


def _table(db: DbDep, settings: SettingsDep, sol_id: str, stem: str) -> Path:
    store.require_succeeded(db, sol_id)
    try:
        return get_store(settings).local_path(keys.result(sol_id, f"{stem}.parquet"))
    except FileNotFoundError:
        raise not_found("result table", stem) from None


def _series_route(stem: str):  # type: ignore[no-untyped-def]
    def route(sol_id: str, p: Viewer, db: DbDep, settings: SettingsDep, response: Response,
              t0: T0 = None, t1: T1 = None, max_points: MaxPoints = 2000,
              fields: Fields = None, accept: Accept = None) -> Series | Response:
        auth.require(db, p, "solution", sol_id)
        path = _table(db, settings, sol_id, stem)
        return series_body(path, split_fields(fields), t0, t1, max_points, accept, response)

    route.__name__ = f"get_solution_{stem}"
    return route


def _columns_route(stem: str):  # type: ignore[no-untyped-def]
    def route(sol_id: str, p: Viewer, db: DbDep, settings: SettingsDep) -> SeriesColumns:
        auth.require(db, p, "solution", sol_id)
        cols, n = parquet_columns(_table(db, settings, sol_id, stem))
        return SeriesColumns(columns=cols, n_rows=n)

    route.__name__ = f"get_solution_{stem}_columns"
    return route


for _stem in ("series", "gps", "innovations"):
    router.add_api_route(f"/solutions/{{sol_id}}/{_stem}/columns", _columns_route(_stem),
                         methods=["GET"], response_model=SeriesColumns, responses=err(404),
                         summary=f"Columns of the solution's {_stem} table (ask only for these)")

router.add_api_route("/solutions/{sol_id}/series", _series_route("series"), methods=["GET"],
                     response_model=Series, responses=SERIES_RESPONSES,
                     summary="Per-IMU-sample solution table (decimated)")
router.add_api_route("/solutions/{sol_id}/gps", _series_route("gps"), methods=["GET"],
                     response_model=Series, responses=SERIES_RESPONSES,
                     summary="GPS epochs of the aiding solution (decimated)")
router.add_api_route("/solutions/{sol_id}/innovations", _series_route("innovations"),
                     methods=["GET"], response_model=Series, responses=SERIES_RESPONSES,
                     summary="Filter innovations per update (decimated)")


@router.post("/solutions/{sol_id}/series:batch", response_model=SeriesBatch,
             responses=SERIES_BATCH_RESPONSES,
             summary="Several decimated windows of the solution's tables in one response")
@auth.reads_only
def solution_series_batch(sol_id: str, body: SeriesBatchRequest, p: Viewer, db: DbDep,
                          settings: SettingsDep, response: Response,
                          accept: BatchAccept = None) -> SeriesBatch | Response:
    """What the GET series, gps and innovations routes give, for up to 64 windows at once
    (a page's plots, each with its own columns, width and range): one round trip, one access
    check. Reading a POST does not change anything."""
    auth.require(db, p, "solution", sol_id)
    tables: dict[str, None] = dict.fromkeys(it.table for it in body.items)
    paths = {t: _table(db, settings, sol_id, t) for t in tables}
    return series_batch_body(paths, body.items, accept, response)


@router.get("/solutions/{sol_id}/trajectory.csv", response_class=StreamingResponse,
            responses={200: {"content": {"text/csv": {}}}, **err(404)})
def trajectory_csv(sol_id: str, p: Viewer, db: DbDep, settings: SettingsDep,
                   which: Literal["fused", "ins"] = "fused") -> StreamingResponse:
    auth.require(db, p, "solution", sol_id)
    path = _table(db, settings, sol_id, f"trajectory_{which}")
    return StreamingResponse(
        csv_lines(path, TRAJECTORY_COLUMNS), media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{sol_id}_{which}.csv"'})


@router.get("/solutions/{sol_id}/series.parquet", response_class=FileResponse,
            responses={200: {"content": {"application/vnd.apache.parquet": {}}}, **err(404)})
def series_parquet(sol_id: str, p: Viewer, db: DbDep, settings: SettingsDep) -> FileResponse:
    auth.require(db, p, "solution", sol_id)
    return FileResponse(_table(db, settings, sol_id, "series"),
                        media_type="application/vnd.apache.parquet",
                        filename=f"{sol_id}_series.parquet")


@router.get("/solutions/{sol_id}/report.html", response_class=HTMLResponse,
            responses={200: {"content": {"text/html": {}}}, **err_json(404)})
def solution_report(sol_id: str, p: Viewer, db: DbDep, settings: SettingsDep) -> HTMLResponse:
    """A self-contained HTML report (metrics, configuration, the paper's figures, diagnostics;
    plotly.js inline, so it opens offline from a file)."""
    auth.require(db, p, "solution", sol_id)
    return HTMLResponse(solution_report_html(db, settings, sol_id), headers={
        "Content-Disposition": f'attachment; filename="{sol_id}_report.html"'})


@router.get("/solutions/{sol_id}/trajectory.geojson", response_class=Response,
            responses={200: {"content": {"application/geo+json": {}}}, **err(404, 409)})
def trajectory_geojson_route(sol_id: str, p: Viewer, db: DbDep, settings: SettingsDep,
                             which: Literal["fused", "ins"] = "fused") -> Response:
    """The trajectory as a GeoJSON LineString in WGS-84 (lon, lat, h) for GIS tools."""
    auth.require(db, p, "solution", sol_id)
    return Response(trajectory_geojson(db, settings, sol_id, which),
                    media_type="application/geo+json", headers={
                        "Content-Disposition": f'attachment; filename="{sol_id}_{which}.geojson"'})


@router.get("/solutions/{sol_id}/trajectory.kml", response_class=Response,
            responses={200: {"content": {"application/vnd.google-earth.kml+xml": {}}},
                       **err(404, 409)})
def trajectory_kml_route(sol_id: str, p: Viewer, db: DbDep, settings: SettingsDep,
                         which: Literal["fused", "ins"] = "fused") -> Response:
    """The trajectory as KML (Google Earth)."""
    auth.require(db, p, "solution", sol_id)
    return Response(trajectory_kml(db, settings, sol_id, which),
                    media_type="application/vnd.google-earth.kml+xml", headers={
                        "Content-Disposition": f'attachment; filename="{sol_id}_{which}.kml"'})
