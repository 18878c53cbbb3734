"""The job status machine. Every transition is one conditional UPDATE; finished jobs never change.

    queued --claim--> running --finish--> succeeded | failed | cancelled
    queued --cancel--> cancelled
    failed | cancelled --retry--> (a new job, attempt + 1)

The target's status (recording.status / solution.status) moves in the same transaction.
"""

from __future__ import annotations

import logging
from datetime import timedelta
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.db import Database
from backend.errors import conflict, not_found
from backend.models import (
    FINISHED,
    Job,
    JobKind,
    JobStatus,
    Recording,
    RecordingStatus,
    Solution,
    utcnow,
)

MAX_AUTO_ATTEMPTS = 3
log = logging.getLogger(__name__)


class JobLostError(Exception):
    """The job is no longer running under this worker (cancelled, recovered, deleted)."""


def _set_target_status(s: Session, job: Job, status: JobStatus,
                       error: dict[str, Any] | None = None) -> None:
    if job.kind == JobKind.process:
        rec_status = {
            JobStatus.queued: RecordingStatus.pending,
            JobStatus.running: RecordingStatus.processing,
            JobStatus.succeeded: RecordingStatus.ready,
            JobStatus.failed: RecordingStatus.failed,
            JobStatus.cancelled: RecordingStatus.failed,
        }[status]
        values: dict[str, Any] = {"status": rec_status}
        if status in (JobStatus.failed, JobStatus.cancelled):
            values["error"] = error or {"code": "cancelled", "message": "processing cancelled",
                                        "details": []}
        elif status in (JobStatus.queued, JobStatus.running):
            values["error"] = None
        s.execute(update(Recording).where(Recording.id == job.recording_id).values(**values))
    elif job.solution_id is not None:
        sol_values: dict[str, Any] = {"status": status}
        if status in (JobStatus.failed, JobStatus.cancelled):
            sol_values["error"] = error or {"code": "cancelled", "message": "solve cancelled",
                                            "details": []}
        elif status in (JobStatus.queued, JobStatus.running):
            sol_values["error"] = None
        s.execute(update(Solution).where(Solution.id == job.solution_id).values(**sol_values))


def claim(db: Database, job_id: str, worker_id: str) -> bool:
    """queued -> running for this worker; False when someone else got it (or it is not queued)."""
    now = utcnow()
    with db.session() as s:
        res = s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == JobStatus.queued)
            .values(status=JobStatus.running, worker_id=worker_id, started_at=now,
                    heartbeat_at=now, phase="starting", progress=0.0)
            .execution_options(synchronize_session=False)
        )
        if res.rowcount != 1:  # type: ignore[attr-defined]
            return False
        job = s.get(Job, job_id)
        assert job is not None
        _set_target_status(s, job, JobStatus.running)
    return True


def claim_next(db: Database, worker_id: str, kinds: tuple[str, ...] | None = None) -> str | None:
    """Claim the oldest queued job; None when there is none."""
    with db.session() as s:
        q = select(Job.id).where(Job.status == JobStatus.queued)
        if kinds:
            q = q.where(Job.kind.in_(kinds))
        candidates = list(s.scalars(q.order_by(Job.created_at, Job.id).limit(8)))
    for job_id in candidates:
        if claim(db, job_id, worker_id):
            return job_id
    return None


def heartbeat(db: Database, job_id: str, worker_id: str, phase: str | None = None,
              progress: float | None = None) -> bool:
    """Record liveness (and progress); returns cancel_requested. Raises JobLostError."""
    values: dict[str, Any] = {"heartbeat_at": utcnow()}
    if phase is not None:
        values["phase"] = phase[:64]
    if progress is not None:
        values["progress"] = min(1.0, max(0.0, float(progress)))
    with db.session() as s:
        res = s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == JobStatus.running, Job.worker_id == worker_id)
            .values(**values)
            .execution_options(synchronize_session=False)
        )
        if res.rowcount != 1:  # type: ignore[attr-defined]
            raise JobLostError(job_id)
        return bool(s.scalar(select(Job.cancel_requested).where(Job.id == job_id)))


def finish(s: Session, job_id: str, status: JobStatus, error: dict[str, Any] | None = None,
           worker_id: str | None = None) -> bool:
    """running -> final, in the caller's transaction. False when the job was not running."""
    assert status in FINISHED
    q = update(Job).where(Job.id == job_id, Job.status == JobStatus.running)
    if worker_id is not None:
        q = q.where(Job.worker_id == worker_id)
    values: dict[str, Any] = {"status": status, "finished_at": utcnow(), "error": error}
    if status == JobStatus.succeeded:
        values["progress"] = 1.0
        values["phase"] = "done"
    res = s.execute(q.values(**values).execution_options(synchronize_session=False))
    if res.rowcount != 1:  # type: ignore[attr-defined]
        return False
    job = s.get(Job, job_id)
    assert job is not None
    s.refresh(job)
    _set_target_status(s, job, status, error)
    return True


def cancel(db: Database, job_id: str) -> None:
    """queued -> cancelled at once; running -> cancel_requested (the worker stops)."""
    with db.session() as s:
        job = s.get(Job, job_id)
        if job is None:
            raise not_found("job", job_id)
        res = s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == JobStatus.queued)
            .values(status=JobStatus.cancelled, finished_at=utcnow(),
                    error={"code": "cancelled", "message": "cancelled before it started",
                           "details": []})
            .execution_options(synchronize_session=False)
        )
        if res.rowcount == 1:  # type: ignore[attr-defined]
            s.refresh(job)
            _set_target_status(s, job, JobStatus.cancelled)
            return
        res = s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == JobStatus.running)
            .values(cancel_requested=True)
            .execution_options(synchronize_session=False)
        )
        if res.rowcount != 1:  # type: ignore[attr-defined]
            s.refresh(job)
            raise conflict(f"job {job_id!r} is already {job.status}; it cannot be cancelled")


def new_attempt(s: Session, old: Job) -> Job:
    job = Job(kind=old.kind, target_id=old.target_id, recording_id=old.recording_id,
              solution_id=old.solution_id, attempt=old.attempt + 1, retry_of=old.id,
              timeout_s=old.timeout_s)
    s.add(job)
    s.flush()
    _set_target_status(s, job, JobStatus.queued)
    return job


def retry(db: Database, job_id: str) -> str:
    """A new job (attempt + 1) for a failed or cancelled job."""
    with db.session() as s:
        old = s.get(Job, job_id)
        if old is None:
            raise not_found("job", job_id)
        if old.status not in (JobStatus.failed, JobStatus.cancelled):
            raise conflict(f"job {job_id!r} is {old.status}; only failed or cancelled jobs "
                           "can be retried")
        newer = s.scalar(select(Job.id).where(Job.retry_of == job_id))
        if newer is not None:
            raise conflict(f"job {job_id!r} was already retried as {newer!r}")
        latest = s.scalar(select(Job.id).where(Job.target_id == old.target_id,
                                               Job.status.in_([JobStatus.queued,
                                                               JobStatus.running])))
        if latest is not None:
            raise conflict(f"job {latest!r} for the same target is still active")
        return new_attempt(s, old).id


def recover_stale(db: Database, stale_after_s: float,
                  worker_prefix: str | None = None) -> list[tuple[str, str | None]]:
    """Fail running jobs whose heartbeat is older than ``stale_after_s`` (a dead worker) and
    queue a new attempt for each (up to MAX_AUTO_ATTEMPTS). Returns [(failed id, new id)]."""
    cutoff = utcnow() - timedelta(seconds=stale_after_s)
    out: list[tuple[str, str | None]] = []
    with db.session() as s:
        q = select(Job).where(Job.status == JobStatus.running, Job.heartbeat_at < cutoff)
        if worker_prefix is not None:
            q = q.where(Job.worker_id.startswith(worker_prefix))
        stale = list(s.scalars(q))
    for job in stale:
        with db.session() as s:
            err = {"code": "worker_lost",
                   "message": f"worker {job.worker_id} stopped sending heartbeats "
                              f"(last {job.heartbeat_at.isoformat() if job.heartbeat_at else '-'})",
                   "details": []}
            if not finish(s, job.id, JobStatus.failed, err):
                continue
            s.flush()
            new_id = new_attempt(s, job).id if job.attempt < MAX_AUTO_ATTEMPTS else None
            out.append((job.id, new_id))
    return out
