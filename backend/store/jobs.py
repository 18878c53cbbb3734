"""Job queries (transitions are in backend.jobs.state)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select

from backend.db import Database
from backend.errors import not_found
from backend.models import Job
from backend.schemas import JobPublic, Page
from backend.store.convert import job_public


def get(db: Database, job_id: str) -> JobPublic:
    with db.session() as s:
        j = s.get(Job, job_id)
        if j is None:
            raise not_found("job", job_id)
        out = job_public(j)
    assert out is not None
    return out


def list_(db: Database, limit: int, offset: int, status: str | None, kind: str | None,
          recording_id: str | None, where: Any = None) -> Page[JobPublic]:
    """``where``: the access rule (backend.auth.job_clause) or None = all rows."""
    with db.session() as s:
        base = select(Job)
        if where is not None:
            base = base.where(where)
        if status:
            base = base.where(Job.status == status)
        if kind:
            base = base.where(Job.kind == kind)
        if recording_id:
            base = base.where(Job.recording_id == recording_id)
        total = s.scalar(select(func.count()).select_from(base.subquery())) or 0
        rows = s.scalars(base.order_by(Job.created_at.desc(), Job.id).limit(limit)
                         .offset(offset)).all()
        items = [jp for jp in (job_public(j) for j in rows) if jp is not None]
    return Page[JobPublic](items=items, total=total, limit=limit, offset=offset)
