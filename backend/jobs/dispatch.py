"""Tell the chosen queue backend that jobs are waiting (after their rows are committed)."""

from __future__ import annotations

import logging

from sqlalchemy import select

from backend.config import Settings
from backend.db import Database
from backend.models import Job, JobStatus

log = logging.getLogger(__name__)


def notify(settings: Settings, job_ids: list[str]) -> None:
    """Local workers are woken through their pool's semaphore (when the pool runs in this
    process; others find the jobs by their fallback poll); Celery gets one message per job."""
    if not job_ids:
        return
    if settings.JOB_BACKEND != "celery":
        from backend.jobs.wakeup import wake

        wake(len(job_ids))
        return
    import os

    from backend.jobs.celery_app import RUN_JOB, app

    queue = os.environ.get("CELERY_QUEUE", "fieldrun")
    app.conf.broker_url = settings.REDIS_URL
    for job_id in job_ids:
        try:
            app.send_task(RUN_JOB, args=[job_id], queue=queue)
        except Exception:  # the job stays queued; `requeue_all` at the next start sends it again
            log.exception("could not send job %s to the broker", job_id)


def requeue_all(settings: Settings, db: Database) -> int:
    """Rebuild the queue from the database: send every queued job again (Celery)."""
    with db.session() as s:
        ids = list(s.scalars(select(Job.id).where(Job.status == JobStatus.queued)
                             .order_by(Job.created_at)))
    notify(settings, ids)
    return len(ids)
