"""Celery backend (JOB_BACKEND=celery): the same task functions, run by
``celery -A backend.jobs.celery_app worker`` over Redis (REDIS_URL)."""

from __future__ import annotations

import os
import socket
from functools import lru_cache

from celery import Celery, signals

from backend.config import get_settings
from backend.db import Database

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

_settings = get_settings()
app = Celery("backend", broker=_settings.REDIS_URL)
app.conf.update(
    task_acks_late=True,
    task_reject_on_worker_lost=False,
    worker_prefetch_multiplier=1,
    task_ignore_result=True,
    broker_connection_retry_on_startup=True,
    task_default_queue=os.environ.get("CELERY_QUEUE", "fieldrun"),
)


@signals.worker_process_init.connect
def _warm_kernels(**_: object) -> None:
    """Every worker process (prefork child or solo) loads or compiles the numba kernels
    before its first job, so no solution pays for compilation."""
    from fusion.warmup import warmup

    warmup()


@lru_cache(maxsize=1)
def _db() -> Database:
    return Database(get_settings().DATABASE_URL)


@app.task(name="backend.run_job")
def run_job(job_id: str) -> str:
    """Claim job ``job_id`` (atomic; a duplicate delivery finds it not queued) and run it."""
    from backend.jobs.tasks import execute

    return execute(_db(), get_settings(), job_id,
                   worker_id=f"celery:{socket.gethostname()}:{os.getpid()}")
