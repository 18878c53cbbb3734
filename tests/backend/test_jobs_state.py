"""The job status machine on a real database: atomic claim, final states never change, cancel,
retry, stale running jobs recovered."""

from __future__ import annotations

import threading
import time
import uuid
from datetime import timedelta
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select, update

from backend.config import Settings
from backend.db import Database
from backend.errors import AppError
from backend.jobs import reaper, state
from backend.main import create_app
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


def _wait_for(pred: Any, timeout_s: float, what: str) -> Any:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if v := pred():
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def test_reap_interval_keeps_within_twice_the_stale_limit() -> None:
    for stale in (0.5, 4.0, 60.0, 600.0):
        # a dead worker's last heartbeat is followed by a pass at most stale + interval later
        assert reaper.reap_interval_s(stale) <= stale


def test_api_process_reaper_fails_and_retries_a_job_whose_heartbeat_is_stale(
        db: Database, settings: Settings) -> None:
    """The reaper of the API process (local mode without a pool here): a running job whose
    worker stopped heartbeating is failed worker_lost and queued again, while the app runs."""
    rec_id, (job_id,) = _recording_with_job(db)
    assert state.claim(db, job_id, "local:elsewhere:4242")  # a worker that then dies
    fresh_id = _recording_with_job(db)[1][0]
    s = settings.model_copy(update={"JOB_BACKEND": "local", "WORKERS": 0,
                                    "HEARTBEAT_STALE_S": 1.0})
    with TestClient(create_app(s, db)) as c:
        reaper = c.app.state.reaper  # type: ignore[attr-defined]
        assert reaper is not None and reaper.interval_s == 0.25
        assert state.claim(db, fresh_id, "local:elsewhere:4243")  # one that keeps heartbeating
        with db.session() as sess:  # the dead worker's last heartbeat: now
            sess.execute(update(Job).where(Job.id == job_id).values(heartbeat_at=utcnow()))
        t0 = time.monotonic()
        _wait_for(lambda: not state.heartbeat(db, fresh_id, "local:elsewhere:4243")
                  and _job(db, job_id).status == JobStatus.failed, 30, "the reaper")
        measured = time.monotonic() - t0
        assert reaper.passes >= 1
    j = _job(db, job_id)
    assert j.error is not None and j.error["code"] == "worker_lost"
    assert "local:elsewhere:4242" in j.error["message"]
    with db.session() as sess:
        retry = sess.scalar(select(Job).where(Job.retry_of == job_id))
    assert retry is not None and retry.status == JobStatus.queued and retry.attempt == 2
    assert _rec_status(db, rec_id) == "pending"
    assert _job(db, fresh_id).status == JobStatus.running  # a live worker's job is left alone
    print(f"lost job failed {measured:.2f} s after its last heartbeat (HEARTBEAT_STALE_S 1 s)")
