"""Jobs: list, get, cancel, retry, server-sent progress events."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse

from backend import auth
from backend.api.deps import DbDep, Limit, Offset, SettingsDep, err
from backend.auth import CurrentUser, Viewer
from backend.jobs import state
from backend.jobs.dispatch import notify
from backend.models import FINISHED, JobKind
from backend.schemas import JobPublic, Page
from backend.store import jobs as store

router = APIRouter(prefix="/jobs", tags=["jobs"])
EVENTS_POLL_S = 0.5


@router.get("", response_model=Page[JobPublic], responses=err(422))
def list_jobs(
    p: Viewer, db: DbDep, limit: Limit = 50, offset: Offset = 0,
    status: Annotated[str | None,
                      Query(pattern="^(queued|running|succeeded|failed|cancelled)$")] = None,
    kind: JobKind | None = None,
    recording_id: str | None = None,
) -> Page[JobPublic]:
    return store.list_(db, limit, offset, status, kind, recording_id, auth.job_clause(p))


@router.get("/{job_id}", response_model=JobPublic, responses=err(404))
def get_job(job_id: str, p: Viewer, db: DbDep) -> JobPublic:
    auth.require(db, p, "job", job_id)
    return store.get(db, job_id)


@router.post("/{job_id}/cancel", response_model=JobPublic, responses=err(403, 404, 409))
def cancel_job(job_id: str, p: CurrentUser, db: DbDep) -> JobPublic:
    auth.require(db, p, "job", job_id, "write")
    state.cancel(db, job_id)
    return store.get(db, job_id)


@router.post("/{job_id}/retry", response_model=JobPublic, status_code=202,
             responses=err(403, 404, 409))
def retry_job(job_id: str, p: CurrentUser, db: DbDep, settings: SettingsDep) -> JobPublic:
    auth.require(db, p, "job", job_id, "write")
    new_id = state.retry(db, job_id)
    notify(settings, [new_id])
    return store.get(db, new_id)


@router.get("/{job_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "event 'job' on every change, 'end' when final"},
                       **err(404)})
async def job_events(job_id: str, request: Request, p: Viewer, db: DbDep) -> StreamingResponse:
    await run_in_threadpool(auth.require, db, p, "job", job_id)
    first = await run_in_threadpool(store.get, db, job_id)  # 404 before the stream starts

    async def gen() -> AsyncIterator[bytes]:
        job, last = first, None
        while True:
            data = json.dumps(job.model_dump(mode="json"))
            if job.status in FINISHED:
                yield f"event: end\ndata: {data}\n\n".encode()
                return
            if data != last:
                yield f"event: job\ndata: {data}\n\n".encode()
                last = data
            if await request.is_disconnected():
                return
            await asyncio.sleep(EVENTS_POLL_S)
            job = await run_in_threadpool(store.get, db, job_id)

    return StreamingResponse(gen(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
