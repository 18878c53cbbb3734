"""Row -> schema conversions."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.models import Job, Recording, Solution
from backend.schemas import (
    ErrorBody,
    JobPublic,
    RecordingFilePublic,
    RecordingPublic,
    SolutionPublic,
)


def _err(e: dict[str, Any] | None) -> ErrorBody | None:
    return ErrorBody.model_validate(e) if e else None


def job_public(j: Job | None) -> JobPublic | None:
    if j is None:
        return None
    return JobPublic(
        id=j.id, kind=j.kind, target_id=j.target_id, recording_id=j.recording_id,  # type: ignore[arg-type]
        solution_id=j.solution_id, status=j.status, phase=j.phase,  # type: ignore[arg-type]
        progress=j.progress, error=_err(j.error), attempt=j.attempt, retry_of=j.retry_of,
        cancel_requested=j.cancel_requested, worker_id=j.worker_id, heartbeat_at=j.heartbeat_at,
        created_at=j.created_at, started_at=j.started_at, finished_at=j.finished_at,
    )


def latest_job(s: Session, target_id: str) -> Job | None:
    return s.scalars(select(Job).where(Job.target_id == target_id)
                     .order_by(Job.attempt.desc(), Job.created_at.desc()).limit(1)).first()


def recording_public(s: Session, r: Recording) -> RecordingPublic:
    n_sol = s.scalar(select(func.count()).select_from(Solution)
                     .where(Solution.recording_id == r.id)) or 0
    return RecordingPublic(
        id=r.id, name=r.name, tags=list(r.tags or []), created_at=r.created_at,
        owner_id=r.owner_id, status=r.status,  # type: ignore[arg-type]
        bundle_sha256=r.bundle_sha256, duration_s=r.duration_s, start_t_gps_s=r.start_t_gps_s,
        files=[RecordingFilePublic.model_validate(f) for f in r.files],
        series=list(r.series_names or []), report=r.report, error=_err(r.error),
        job=job_public(latest_job(s, r.id)), n_solutions=n_sol,
    )


def solution_public(s: Session, sol: Solution) -> SolutionPublic:
    return SolutionPublic(
        id=sol.id, recording_id=sol.recording_id, name=sol.name, config=sol.config,
        code_version=sol.code_version, status=sol.status,  # type: ignore[arg-type]
        metrics=sol.metrics, error=_err(sol.error), created_at=sol.created_at,
        job=job_public(latest_job(s, sol.id)),
    )
