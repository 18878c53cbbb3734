"""Celery backend (JOB_BACKEND=celery): the Celery app, run by
``celery -A backend.jobs.celery_app worker`` over Redis (REDIS_URL). The app alone: its task
(``backend.run_job``) lives in ``backend.jobs.celery_tasks``, which the worker imports through
``include``; senders address the task by name, so nothing that sends jobs imports the task code."""

from __future__ import annotations

import os

from celery import Celery

from backend.config import get_settings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

_settings = get_settings()
app = Celery("backend", broker=_settings.REDIS_URL, include=["backend.jobs.celery_tasks"])
RUN_JOB = "backend.run_job"
app.conf.update(
    task_acks_late=True,
    task_reject_on_worker_lost=False,
    worker_prefetch_multiplier=1,
    task_ignore_result=True,
    broker_connection_retry_on_startup=True,
    task_default_queue=os.environ.get("CELERY_QUEUE", "fieldrun"),
)
