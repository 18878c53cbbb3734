"""The Celery task of the job backend: claim a job and run it with the same task functions as
the local pool (``backend.jobs.tasks``); each worker process loads the numba kernels first."""

from __future__ import annotations

import os
import socket
from functools import lru_cache

from celery import signals

from backend.config import get_settings
from backend.db import Database
from backend.jobs.celery_app import RUN_JOB, app
from backend.jobs.tasks import execute


@signals.worker_process_init.connect
def _warm_kernels(**_: object) -> None:
    """Every worker process (prefork child or solo) loads or compiles the numba kernels
    before its first job, so no solution pays for compilation."""
    from fusion.warmup import warmup

    warmup()


@lru_cache(maxsize=1)
def _db() -> Database:
    return Database(get_settings().DATABASE_URL)


@app.task(name=RUN_JOB)
def run_job(job_id: str) -> str:
    """Claim job ``job_id`` (atomic; a duplicate delivery finds it not queued) and run it."""
    return execute(_db(), get_settings(), job_id,
                   worker_id=f"celery:{socket.gethostname()}:{os.getpid()}")
