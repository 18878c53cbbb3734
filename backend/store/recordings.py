"""Recording queries."""

from __future__ import annotations

import logging
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, selectinload

from backend import blobs
from backend.config import Settings
from backend.db import Database
from backend.errors import AppError, not_found
from backend.models import Job, JobStatus, Recording, RecordingFile, Solution
from backend.schemas import Page, RecordingPublic, RecordingUpdate
from backend.storage import get_store, keys
from backend.store.convert import recording_public
from backend.store.shares import forget_shares

log = logging.getLogger(__name__)

SORTS: dict[str, tuple[Any, ...]] = {
    "created_at": (Recording.created_at.asc(),),
    "-created_at": (Recording.created_at.desc(),),
    "name": (Recording.name.asc(),),
    "-name": (Recording.name.desc(),),
    "duration": (Recording.duration_s.is_(None), Recording.duration_s.asc()),
    "-duration": (Recording.duration_s.is_(None), Recording.duration_s.desc()),
}


def _get(s: Session, rec_id: str) -> Recording:
    r = s.get(Recording, rec_id, options=[selectinload(Recording.files)])
    if r is None:
        raise not_found("recording", rec_id)
    return r


def get(db: Database, rec_id: str) -> RecordingPublic:
    with db.session() as s:
        return recording_public(s, _get(s, rec_id))


def exists(db: Database, rec_id: str) -> Recording:
    with db.session() as s:
        return _get(s, rec_id)


def list_(db: Database, limit: int, offset: int, sort: str, q: str | None, tag: str | None,
          status: str | None, where: Any = None) -> Page[RecordingPublic]:
    """``where``: the access rule (backend.auth.recording_clause) or None = all rows."""
    if sort not in SORTS:
        raise AppError(422, "validation_error",
                       f"sort: unknown value {sort!r} (allowed: {', '.join(SORTS)})",
                       [{"field": "sort", "message": f"unknown value {sort!r}"}])
    with db.session() as s:
        base = select(Recording)
        if where is not None:
            base = base.where(where)
        if q:
            base = base.where(func.lower(Recording.name).contains(q.lower(), autoescape=True))
        if status:
            base = base.where(Recording.status == status)
        if tag:
            # tags is a small JSON list; filter portably in Python on the id list
            ids = [rid for rid, tags in s.execute(select(Recording.id, Recording.tags))
                   if tag in (tags or [])]
            base = base.where(Recording.id.in_(ids))
        total = s.scalar(select(func.count()).select_from(base.subquery())) or 0
        rows = s.scalars(base.order_by(*SORTS[sort], Recording.id).limit(limit).offset(offset)
                         .options(selectinload(Recording.files))).all()
        items = [recording_public(s, r) for r in rows]
    return Page[RecordingPublic](items=items, total=total, limit=limit, offset=offset)


def update_(db: Database, rec_id: str, body: RecordingUpdate) -> RecordingPublic:
    with db.session() as s:
        r = _get(s, rec_id)
        if body.name is not None:
            r.name = body.name
        if body.tags is not None:
            r.tags = sorted({t.strip() for t in body.tags if t.strip()})
        s.flush()
        return recording_public(s, r)


def file_sha(db: Database, rec_id: str, name: str) -> tuple[str, int]:
    with db.session() as s:
        _get(s, rec_id)
        row = s.execute(select(RecordingFile.sha256, RecordingFile.size_bytes)
                        .where(RecordingFile.recording_id == rec_id,
                               RecordingFile.name == name)).first()
    if row is None:
        raise not_found("file", name)
    return row[0], row[1]


def delete(db: Database, settings: Settings, rec_id: str) -> None:
    """Delete a recording, its solutions, jobs, result files and unreferenced blobs."""
    with db.session() as s:
        r = _get(s, rec_id)
        shas = {f.sha256 for f in r.files}
        sol_ids = list(s.scalars(select(Solution.id).where(Solution.recording_id == rec_id)))
        # running jobs see their rows vanish (JobLostError) and stop at the next progress report
        s.execute(update(Job).where(Job.recording_id == rec_id,
                                               Job.status == JobStatus.running)
                  .values(cancel_requested=True))
        forget_shares(s, "recording", [rec_id])
        forget_shares(s, "solution", sol_ids)
        s.delete(r)
        s.flush()
        used = set(s.scalars(select(RecordingFile.sha256)
                             .where(RecordingFile.sha256.in_(shas))))
    store = get_store(settings)
    try:
        for sha in shas - used:
            blobs.remove(store, sha)
        store.delete_prefix(keys.processed(rec_id))
        for sid in sol_ids:
            store.delete_prefix(keys.result(sid))
    except OSError:  # the rows are gone: the garbage collector removes what is left
        log.warning("could not remove the stored files of recording %s now", rec_id,
                    exc_info=True)
