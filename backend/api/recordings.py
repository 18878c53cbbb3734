"""Recordings: upload, list, get, patch, delete, original files, preprocessed series."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse

from backend import auth, blobs, ingest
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
    split_fields,
)
from backend.api.series_body import SERIES_RESPONSES, Accept, series_body
from backend.auth import CurrentUser, Viewer
from backend.errors import not_found
from backend.jobs.dispatch import notify
from backend.models import Job
from backend.results import parquet_columns
from backend.schemas import Page, RecordingPublic, RecordingUpdate, Series, SeriesColumns
from backend.storage import get_store, keys
from backend.store import recordings as store

router = APIRouter(prefix="/recordings", tags=["recordings"])


UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {"multipart/form-data": {"schema": {
            "type": "object",
            "properties": {
                "files": {"type": "array", "items": {"type": "string", "format": "binary"},
                          "description": "every file of the recording folder"},
                "name": {"type": "string"},
                "tags": {"type": "string", "description": "comma separated or a JSON list"},
            },
            # per registered format (GET /formats: upload_field, e.g. run_json): the metadata
            # document when it is not among files
            "additionalProperties": {"type": "string", "description": "a format's metadata "
                                     "document (GET /formats: upload_field)"},
            "required": ["files"],
        }}},
    }
}


@router.post("", response_model=RecordingPublic, status_code=201, openapi_extra=UPLOAD_BODY,
             responses={200: {"model": RecordingPublic,
                              "description": "the same bundle was uploaded before"},
                        **err(400, 413, 415, 422)})
async def upload(request: Request, p: CurrentUser, db: DbDep,
                 settings: SettingsDep) -> JSONResponse:
    staged = await ingest.receive_multipart(request, settings)
    try:
        tags = ingest.parse_tags(staged.fields.get("tags"))
        checked = await run_in_threadpool(ingest.validate_staged, staged)
        rec_id, created = await run_in_threadpool(
            ingest.store_recording, db, settings, staged, checked,
            staged.fields.get("name") or None, tags, p.user_id)
    finally:
        staged.cleanup()
    if created:
        with db.session() as s:
            job_ids = [j.id for j in s.query(Job).filter(Job.recording_id == rec_id)]
        notify(settings, job_ids)
    rec = store.get(db, rec_id)
    return JSONResponse(status_code=201 if created else 200, content=rec.model_dump(mode="json"))


@router.get("", response_model=Page[RecordingPublic], responses=err(422))
def list_recordings(
    p: Viewer, db: DbDep, limit: Limit = 50, offset: Offset = 0,
    sort: Annotated[str, Query(json_schema_extra={"pattern": "^-?(created_at|name|duration)$"},
                               description="created_at|-created_at|name|-name|duration|"
                                           "-duration")] = "-created_at",
    q: Annotated[str | None, Query(description="name contains (case-insensitive)")] = None,
    tag: str | None = None,
    status: Annotated[str | None, Query(pattern="^(pending|processing|ready|failed)$")] = None,
) -> Page[RecordingPublic]:
    return store.list_(db, limit, offset, sort, q, tag, status, auth.recording_clause(p))


@router.get("/{rec_id}", response_model=RecordingPublic, responses=err(404))
def get_recording(rec_id: str, p: Viewer, db: DbDep) -> RecordingPublic:
    auth.require(db, p, "recording", rec_id)
    return store.get(db, rec_id)


@router.patch("/{rec_id}", response_model=RecordingPublic, responses=err(403, 404, 422))
def patch_recording(rec_id: str, body: RecordingUpdate, p: CurrentUser,
                    db: DbDep, settings: SettingsDep) -> RecordingPublic:
    auth.require(db, p, "recording", rec_id, "write")
    ingest.check_name(body.name, settings)
    if body.tags is not None:  # the upload's limits; tags are trimmed and de-duplicated
        body = body.model_copy(update={"tags": sorted({t.strip() for t in body.tags
                                                       if t.strip()})})
        ingest.check_tags(body.tags or [], settings)
    return store.update_(db, rec_id, body)


@router.delete("/{rec_id}", status_code=204, response_class=Response,
               responses=err(403, 404))
def delete_recording(rec_id: str, p: CurrentUser, db: DbDep, settings: SettingsDep) -> Response:
    auth.require(db, p, "recording", rec_id, "owner")
    store.delete(db, settings, rec_id)
    return Response(status_code=204)


@router.get("/{rec_id}/files/{name}", response_class=FileResponse,
            responses={200: {"content": {"application/octet-stream": {}}}, **err(404)})
def download_file(rec_id: str, name: str, p: Viewer, db: DbDep,
                  settings: SettingsDep) -> FileResponse:
    auth.require(db, p, "recording", rec_id)
    sha, _ = store.file_sha(db, rec_id, name)
    try:
        path = blobs.local_path(get_store(settings), sha)
    except FileNotFoundError:
        raise not_found("file", name) from None
    return FileResponse(path, filename=name, media_type="application/octet-stream")


def _series_path(db: DbDep, settings: SettingsDep, rec_id: str, series: str):  # type: ignore[no-untyped-def]
    rec = store.exists(db, rec_id)
    if series not in (rec.series_names or []):
        raise not_found("series", series)
    try:
        return get_store(settings).local_path(keys.processed(rec_id, f"{series}.parquet"))
    except FileNotFoundError:
        raise not_found("series", series) from None


@router.get("/{rec_id}/series/{series}", response_model=Series, responses=SERIES_RESPONSES)
def get_series(rec_id: str, series: str, p: Viewer, db: DbDep, settings: SettingsDep,
               response: Response, t0: T0 = None, t1: T1 = None, max_points: MaxPoints = 2000,
               fields: Fields = None, accept: Accept = None) -> Series | Response:
    auth.require(db, p, "recording", rec_id)
    path = _series_path(db, settings, rec_id, series)
    return series_body(path, split_fields(fields), t0, t1, max_points, accept, response)


@router.get("/{rec_id}/series/{series}/columns", response_model=SeriesColumns,
            responses=err(404))
def get_series_columns(rec_id: str, series: str, p: Viewer, db: DbDep,
                       settings: SettingsDep) -> SeriesColumns:
    auth.require(db, p, "recording", rec_id)
    cols, n = parquet_columns(_series_path(db, settings, rec_id, series))
    return SeriesColumns(columns=cols, n_rows=n)
