"""The job status machine on a real database: atomic claim, final states never change, cancel,
retry, stale running jobs recovered."""

from __future__ import annotations

import threading
import uuid
from datetime import timedelta

import pytest
from sqlalchemy import update

from backend.db import Database
from backend.errors import AppError
from backend.jobs import state
from backend.models import Job, JobKind, JobStatus, Recording, utcnow


def _recording_with_job(db: Database, n_jobs: int = 1) -> tuple[str, list[str]]:
    with db.session() as s:
        rec = Recording(name="r", tags=[], bundle_sha256=uuid.uuid4().hex * 2, run_json={},
                        series_names=[])
        s.add(rec)
        s.flush()
        jobs = [Job(kind=JobKind.process, target_id=rec.id, recording_id=rec.id)
                for _ in range(n_jobs)]
        s.add_all(jobs)
        s.flush()
        return rec.id, [j.id for j in jobs]


def _job(db: Database, job_id: str) -> Job:
    with db.session() as s:
        j = s.get(Job, job_id)
        assert j is not None
        return j


def _rec_status(db: Database, rec_id: str) -> str:
    with db.session() as s:
        r = s.get(Recording, rec_id)
        assert r is not None
        return r.status


def test_claim_is_atomic(db: Database) -> None:
    _, (job_id,) = _recording_with_job(db)
    assert state.claim(db, job_id, "w1")
    assert not state.claim(db, job_id, "w2")
    j = _job(db, job_id)
    assert j.status == JobStatus.running and j.worker_id == "w1" and j.started_at is not None


def test_concurrent_claims_each_job_once(db: Database) -> None:
    _, ids = _recording_with_job(db, n_jobs=6)
    got: dict[str, list[str]] = {}
    lock = threading.Lock()

    def worker(name: str) -> None:
        d = Database(db.url)
        try:
            while (jid := state.claim_next(d, name)) is not None:
                with lock:
                    got.setdefault(jid, []).append(name)
        finally:
            d.dispose()

    threads = [threading.Thread(target=worker, args=(f"w{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert sorted(got) == sorted(ids)
    assert all(len(v) == 1 for v in got.values())


def test_finished_job_never_changes(db: Database) -> None:
    rec_id, (job_id,) = _recording_with_job(db)
    assert state.claim(db, job_id, "w1")
    assert _rec_status(db, rec_id) == "processing"
    with db.session() as s:
        assert state.finish(s, job_id, JobStatus.succeeded, worker_id="w1")
    assert _rec_status(db, rec_id) == "ready"
    with db.session() as s:
        assert not state.finish(s, job_id, JobStatus.failed, {"code": "x", "message": "m"})
    with pytest.raises(state.JobLostError):
        state.heartbeat(db, job_id, "w1", "late", 0.5)
    with pytest.raises(AppError) as e:
        state.cancel(db, job_id)
    assert e.value.status == 409
    assert not state.claim(db, job_id, "w2")
    j = _job(db, job_id)
    assert j.status == JobStatus.succeeded and j.error is None and j.progress == 1.0


def test_finish_by_other_worker_refused(db: Database) -> None:
    _, (job_id,) = _recording_with_job(db)
    state.claim(db, job_id, "w1")
    with db.session() as s:
        assert not state.finish(s, job_id, JobStatus.succeeded, worker_id="w2")
    assert _job(db, job_id).status == JobStatus.running


def test_cancel_queued_and_running(db: Database) -> None:
    rec_id, (a, b) = _recording_with_job(db, n_jobs=2)
    state.cancel(db, a)
    ja = _job(db, a)
    assert ja.status == JobStatus.cancelled and ja.finished_at is not None
    assert not state.claim(db, a, "w1")
    assert state.claim(db, b, "w1")
    assert state.heartbeat(db, b, "w1", "sync", 0.1) is False
    state.cancel(db, b)
    assert _job(db, b).status == JobStatus.running  # the worker decides when it stops
    assert state.heartbeat(db, b, "w1", "sync", 0.2) is True


def test_retry_creates_new_attempt(db: Database) -> None:
    rec_id, (job_id,) = _recording_with_job(db)
    with pytest.raises(AppError) as e:
        state.retry(db, job_id)  # queued: nothing to retry
    assert e.value.status == 409
    state.claim(db, job_id, "w1")
    with db.session() as s:
        state.finish(s, job_id, JobStatus.failed, {"code": "boom", "message": "m", "details": []})
    assert _rec_status(db, rec_id) == "failed"
    new_id = state.retry(db, job_id)
    new = _job(db, new_id)
    assert new.status == JobStatus.queued and new.attempt == 2 and new.retry_of == job_id
    assert _rec_status(db, rec_id) == "pending"
    assert _job(db, job_id).status == JobStatus.failed  # the old attempt stays as it was
    with pytest.raises(AppError):
        state.retry(db, job_id)  # already retried


def test_stale_running_job_recovered(db: Database) -> None:
    rec_id, (job_id, fresh_id) = _recording_with_job(db, n_jobs=2)
    state.claim(db, job_id, "dead-worker")
    state.claim(db, fresh_id, "live-worker")
    with db.session() as s:
        s.execute(update(Job).where(Job.id == job_id)
                  .values(heartbeat_at=utcnow() - timedelta(seconds=600)))
    out = state.recover_stale(db, stale_after_s=60)
    assert [o[0] for o in out] == [job_id]
    old = _job(db, job_id)
    assert old.status == JobStatus.failed and old.error["code"] == "worker_lost"
    new = _job(db, out[0][1])  # type: ignore[arg-type]
    assert new.status == JobStatus.queued and new.attempt == 2
    assert _job(db, fresh_id).status == JobStatus.running
    assert state.recover_stale(db, stale_after_s=60) == []
