"""Sweep / autotune queries and their access rule (like solutions: the owner, or whoever may
read the recording; write needs ownership or write access to the recording)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import ColumnElement, delete, false, func, or_, select, true, update
from sqlalchemy.orm import Session, undefer

from backend import auth
from backend.config import Settings
from backend.db import Database
from backend.errors import AppError, conflict, not_found
from backend.jobs.chunks import all_chunk_targets
from backend.models import Job, JobKind, JobStatus, Recording, RecordingStatus, Sweep
from backend.schemas import Page, SweepPublic
from backend.store.convert import job_public, latest_job


def sweep_clause(p: auth.Principal, write: bool = False) -> ColumnElement[bool]:
    """The sweeps ``p`` may read (``write``: change): own ones, and those of the recordings
    ``p`` may read (write) - the rule of ``backend.auth.solution_clause``."""
    if p.all_access:
        return true()
    recs = select(Recording.id).where(auth.recording_clause(p, write))
    conds: list[ColumnElement[bool]] = [Sweep.recording_id.in_(recs)]
    if p.user_id is not None:
        conds.append(Sweep.owner_id == p.user_id)
    return or_(*conds) if conds else false()


def require(db: Database, p: auth.Principal, sweep_id: str, need: str = "read") -> None:
    """404 unless ``p`` may read the sweep; 403 when it may read but not write (``need``)."""
    with db.session() as s:
        if s.scalar(select(Sweep.id).where(Sweep.id == sweep_id, sweep_clause(p))) is None:
            raise not_found("sweep", sweep_id)
        if need == "read" or p.all_access:
            return
        ok = s.scalar(select(Sweep.id).where(Sweep.id == sweep_id, sweep_clause(p, True)))
    if ok is None:
        raise AppError(403, "forbidden", f"sweep {sweep_id!r}: no {need} permission")


def _get(s: Session, sweep_id: str, with_result: bool = False) -> Sweep:
    opts = [undefer(Sweep.result)] if with_result else []
    sw = s.get(Sweep, sweep_id, options=opts)
    if sw is None:
        raise not_found("sweep", sweep_id)
    return sw


def sweep_public(s: Session, sw: Sweep, with_result: bool = False) -> SweepPublic:
    job = latest_job(s, sw.id)
    return SweepPublic(
        id=sw.id, recording_id=sw.recording_id, kind=sw.kind,  # type: ignore[arg-type]
        name=sw.name, spec=sw.spec, n_runs=sw.n_runs,
        status=job.status if job is not None else JobStatus.failed,  # type: ignore[arg-type]
        summary=sw.summary, result=sw.result if with_result else None,
        code_version=sw.code_version, created_at=sw.created_at, owner_id=sw.owner_id,
        job=job_public(job))


def get(db: Database, sweep_id: str, with_result: bool = True) -> SweepPublic:
    with db.session() as s:
        return sweep_public(s, _get(s, sweep_id, with_result), with_result)


def result(db: Database, sweep_id: str) -> tuple[str, str, dict[str, Any] | None]:
    """(kind, status, result) of a sweep."""
    with db.session() as s:
        sw = _get(s, sweep_id, with_result=True)
        job = latest_job(s, sw.id)
        return sw.kind, (job.status if job else JobStatus.failed), sw.result


def recording_id_of(db: Database, sweep_id: str) -> str:
    with db.session() as s:
        return _get(s, sweep_id).recording_id


def create(db: Database, settings: Settings, rec_id: str, kind: JobKind, name: str,
           spec: dict[str, Any], n_runs: int | None, code_version: str,
           owner_id: str | None) -> tuple[SweepPublic, str]:
    """A sweep row and its job (the recording must be ready). Returns it and the job id."""
    with db.session() as s:
        rec = s.get(Recording, rec_id)
        if rec is None:
            raise not_found("recording", rec_id)
        if rec.status != RecordingStatus.ready:
            raise conflict(f"recording {rec_id!r} is {rec.status}; a {kind} needs a "
                           "processed (ready) recording")
        if not name:
            n = s.scalar(select(func.count()).select_from(Sweep)
                         .where(Sweep.recording_id == rec_id, Sweep.kind == kind)) or 0
            name = f"{kind} {n + 1}"
        sw = Sweep(recording_id=rec_id, kind=kind, name=name, spec=spec, n_runs=n_runs,
                   code_version=code_version, owner_id=owner_id)
        s.add(sw)
        s.flush()
        job = Job(kind=kind, target_id=sw.id, recording_id=rec_id, solution_id=None,
                  timeout_s=settings.JOB_TIMEOUT_S)
        s.add(job)
        s.flush()
        return sweep_public(s, sw), job.id


def list_(db: Database, limit: int, offset: int, recording_id: str | None, kind: str | None,
          where: Any = None) -> Page[SweepPublic]:
    """Newest first, without the result (GET /sweeps/{id} has it)."""
    with db.session() as s:
        base = select(Sweep)
        if where is not None:
            base = base.where(where)
        if recording_id:
            base = base.where(Sweep.recording_id == recording_id)
        if kind:
            base = base.where(Sweep.kind == kind)
        total = s.scalar(select(func.count()).select_from(base.subquery())) or 0
        rows = s.scalars(base.order_by(Sweep.created_at.desc(), Sweep.id).limit(limit)
                         .offset(offset)).all()
        items = [sweep_public(s, r) for r in rows]
    return Page[SweepPublic](items=items, total=total, limit=limit, offset=offset)


def delete_(db: Database, sweep_id: str) -> None:
    """Delete the sweep and its jobs (a running job loses its row and stops at its next
    progress report: JobLostError)."""
    with db.session() as s:
        sw = _get(s, sweep_id)
        s.execute(update(Job).where(Job.target_id == sweep_id, Job.status == JobStatus.running)
                  .values(cancel_requested=True))
        s.execute(delete(Job).where(Job.target_id == sweep_id))
        # its chunks (backend.jobs.chunks): running ones stop at their next progress report
        chunk_ids = all_chunk_targets(sweep_id)
        s.execute(update(Job).where(Job.target_id.in_(chunk_ids),
                                    Job.status == JobStatus.running)
                  .values(cancel_requested=True))
        s.execute(delete(Job).where(Job.target_id.in_(chunk_ids)))
        s.delete(sw)
