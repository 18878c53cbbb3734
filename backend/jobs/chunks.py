"""Sweeps (and autotune's batches of evaluations) split into chunks that run as separate jobs
on every worker.

A sweep job of more than ``SWEEP_CHUNK_RUNS`` configurations becomes the coordinator: it
writes one chunk spec per range of configurations to the store (``chunks/<id>/spec.json``),
queues one job per chunk (kind ``sweep``, target = the chunk id; in Celery mode sent as one
Celery group), then runs queued chunks itself while the other workers take the rest. Each chunk
calls the same ``fusion.tuning.sweep`` on its configurations and stores its rows
(``chunks/<id>/rows.json``); the coordinator merges them into the sweep's result, in the order
of the configurations. Progress is the share of finished chunks.

A chunk is an ordinary job: heartbeats, the reaper (a chunk whose worker is lost is failed and
queued again, up to ``MAX_AUTO_ATTEMPTS``), cancel. Chunk ids are derived from the sweep id,
so a coordinator that is itself retried reuses the chunks already done, and deleting a sweep
finds its chunk jobs. Chunk jobs and objects are removed once the sweep's result is stored.

An autotune job splits each batch of likelihood evaluations the same way
(``backend.jobs.tune``): its chunk specs carry the batch's points (``payload``), the chunk
targets are reused batch after batch (``forget`` of the batch's targets in between), and the
progress label names the evaluations done.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from collections.abc import Callable
from typing import Any

from sqlalchemy import delete, select

from backend.config import Settings
from backend.db import Database
from backend.jobs import state
from backend.models import FINISHED, Job, JobStatus, Sweep
from backend.storage import get_store, keys

log = logging.getLogger(__name__)

MAX_CHUNKS = 64
WAIT_POLL_S = 0.2


class ChunkFailedError(Exception):
    """A chunk failed for good (its error, or attempts exhausted): the sweep fails with it."""

    def __init__(self, error: dict[str, Any]) -> None:
        super().__init__(error.get("message", "a chunk failed"))
        self.error = error


def chunk_target(sweep_id: str, k: int) -> str:
    """The target id of chunk ``k`` of a sweep (32 hex characters, like every id)."""
    return hashlib.sha256(f"chunk:{sweep_id}:{k}".encode()).hexdigest()[:32]


def all_chunk_targets(sweep_id: str) -> list[str]:
    return [chunk_target(sweep_id, k) for k in range(MAX_CHUNKS)]


def plan(n_runs: int, per_chunk: int) -> list[tuple[int, int]]:
    """[lo, hi) ranges of about ``per_chunk`` configurations (at most MAX_CHUNKS ranges)."""
    n_chunks = max(1, min(MAX_CHUNKS, math.ceil(n_runs / max(1, per_chunk))))
    edges = [round(i * n_runs / n_chunks) for i in range(n_chunks + 1)]
    return [(edges[i], edges[i + 1]) for i in range(n_chunks) if edges[i + 1] > edges[i]]


def should_split(settings: Settings, n_runs: int) -> bool:
    return settings.SWEEP_CHUNK_RUNS > 0 and n_runs > settings.SWEEP_CHUNK_RUNS


def read_spec(settings: Settings, target_id: str) -> dict[str, Any] | None:
    try:
        doc: dict[str, Any] = json.loads(get_store(settings).get_bytes(
            keys.chunk(target_id, "spec.json")))
    except (FileNotFoundError, ValueError):
        return None
    return doc


def read_rows(settings: Settings, target_id: str) -> dict[str, Any] | None:
    try:
        doc: dict[str, Any] = json.loads(get_store(settings).get_bytes(
            keys.chunk(target_id, "rows.json")))
    except (FileNotFoundError, ValueError):
        return None
    return doc


def _latest(db: Database, targets: list[str]) -> dict[str, Job]:
    """The newest job (highest attempt) of every chunk target."""
    with db.session() as s:
        rows = list(s.scalars(select(Job).where(Job.target_id.in_(targets))
                              .order_by(Job.attempt, Job.created_at)))
    out: dict[str, Job] = {}
    for j in rows:
        out[j.target_id] = j
    return out


def start(db: Database, settings: Settings, parent: Job, ranges: list[tuple[int, int]],
          payload: dict[str, Any] | None = None) -> list[str]:
    """Write the chunk specs (``payload``: what else the chunks read, e.g. an autotune batch's
    points), queue the chunks not done or running yet; returns the targets."""
    store = get_store(settings)
    targets = [chunk_target(parent.target_id, k) for k in range(len(ranges))]
    for k, (t, (lo, hi)) in enumerate(zip(targets, ranges, strict=True)):
        store.put_bytes(keys.chunk(t, "spec.json"), json.dumps(
            {**(payload or {}), "sweep_id": parent.target_id, "k": k, "lo": lo,
             "hi": hi}).encode())
    latest = _latest(db, targets)
    new_ids: list[str] = []
    with db.session() as s:
        for t in targets:
            j = latest.get(t)
            if j is not None and (j.status not in FINISHED or (
                    j.status == JobStatus.succeeded and read_rows(settings, t) is not None)):
                continue  # running or queued, or done by an earlier attempt of the sweep
            job = Job(kind=parent.kind, target_id=t, recording_id=parent.recording_id,
                      timeout_s=parent.timeout_s)
            s.add(job)
            s.flush()
            new_ids.append(job.id)
    dispatch(settings, new_ids)
    return targets


def dispatch(settings: Settings, job_ids: list[str]) -> None:
    """Celery: one group of run_job tasks (spread over every worker); local workers find the
    queued rows (backend.jobs.dispatch.notify)."""
    if not job_ids:
        return
    if settings.JOB_BACKEND != "celery":
        from backend.jobs.dispatch import notify

        notify(settings, job_ids)
        return
    from celery import group

    from backend.jobs.celery_app import RUN_JOB, app

    app.conf.broker_url = settings.REDIS_URL
    queue = os.environ.get("CELERY_QUEUE", "fieldrun")
    try:
        group(app.signature(RUN_JOB, args=(i,), immutable=True).set(queue=queue)
              for i in job_ids).apply_async()
    except Exception:  # the chunks stay queued: the coordinator runs them itself
        log.exception("could not send %d chunks to the broker", len(job_ids))


def run_all(db: Database, settings: Settings, parent: Job, targets: list[str],
            worker_id: str, progress: Callable[[str, float], None],
            run_claimed: Callable[[Database, Settings, str, str], str],
            label: str = "sweep", poll_s: float = WAIT_POLL_S) -> list[dict[str, Any]]:
    """Run queued chunks here and wait for the others (looking every ``poll_s``); the chunks'
    stored rows documents, in chunk order. Progress: phase ``<label>: k/n chunks``, fraction
    k/n. Raises ChunkFailedError when a chunk failed for good."""
    n = len(targets)
    try:
        while True:
            latest = _latest(db, targets)
            done = [t for t in targets if (j := latest.get(t)) is not None
                    and j.status == JobStatus.succeeded]
            progress(f"{label}: {len(done)}/{n} chunks", len(done) / n)
            if len(done) == n:
                break
            for t in targets:
                j = latest.get(t)
                if j is not None and j.status in (JobStatus.failed, JobStatus.cancelled):
                    raise ChunkFailedError(j.error or {"code": "internal_error", "message":
                                                       f"chunk {t} {j.status}", "details": []})
            queued = [j.id for t in targets if (j := latest.get(t)) is not None
                      and j.status == JobStatus.queued]
            ran = False
            for job_id in queued:
                if state.claim(db, job_id, worker_id):
                    run_claimed(db, settings, job_id, worker_id)
                    ran = True
                    break
            if not ran:
                time.sleep(poll_s)
    except BaseException:
        cancel(db, targets)
        raise
    docs = [read_rows(settings, t) for t in targets]
    missing = [t for t, d in zip(targets, docs, strict=True) if d is None]
    if missing:
        raise ChunkFailedError({"code": "internal_error", "message": f"the rows of chunk "
                                f"{missing[0]} are not in the store", "details": []})
    return [d for d in docs if d is not None]


def cancel(db: Database, targets: list[str]) -> None:
    """Stop the chunks of a sweep that stopped (queued: cancelled; running: asked to stop)."""
    for t, j in _latest(db, targets).items():
        if j.status not in FINISHED:
            try:
                state.cancel(db, j.id)
            except Exception:  # finished meanwhile
                log.debug("chunk %s not cancelled", t, exc_info=True)


def forget(db: Database, settings: Settings, sweep_id: str,
           targets: list[str] | None = None) -> None:
    """Remove a sweep's chunk jobs and objects (after its result is stored); ``targets``: only
    these chunks (an autotune batch's, before the next batch reuses the targets)."""
    targets = all_chunk_targets(sweep_id) if targets is None else targets
    with db.session() as s:
        s.execute(delete(Job).where(Job.target_id.in_(targets)))
    store = get_store(settings)
    for t in targets:
        try:
            store.delete_prefix(keys.chunk(t))
        except OSError:  # the collector removes them later (no job references them)
            log.warning("could not remove the objects of chunk %s", t, exc_info=True)


def merge(space: Any, docs: list[dict[str, Any]], elapsed_s: float) -> tuple[Any, list[str]]:
    """The chunks' rows as one fusion.tuning SweepResult, in configuration order, and the
    workers that ran them."""
    import copy

    from fusion.tuning.autotune import SweepResult, SweepRow

    rows = sorted((SweepRow(**{k: r[k] for k in ("index", "values", "config", "metrics",
                                                  "elapsed_s", "error")})
                   for d in docs for r in d["rows"]), key=lambda r: r.index)
    workers = sorted({d.get("worker_id", "") for d in docs})
    return SweepResult(params=space.params, kind=space.kind, rows=tuple(rows),
                       reference=docs[0]["reference"] if docs else "none",
                       elapsed_s=elapsed_s,
                       prepare_s=max((float(d["prepare_s"]) for d in docs), default=0.0),
                       n_jobs=len(workers), base=copy.deepcopy(space.base)), workers


def sweep_exists(db: Database, sweep_id: str) -> bool:
    with db.session() as s:
        return s.get(Sweep, sweep_id) is not None
