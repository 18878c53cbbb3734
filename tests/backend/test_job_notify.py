"""Jobs woken across processes on PostgreSQL (backend.jobs.pgnotify): a queued job is announced
on the jobs channel when its row commits (not before, not after a rollback), and a worker of no
pool waits on that channel rather than on its fallback poll. SQLite has no channel: these tests
take the PostgreSQL database only (skipped, with the reason, when TEST_POSTGRES_URL is unset)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from backend_testutil import folder_files
from fastapi.testclient import TestClient
from sqlalchemy import select

from backend.config import Settings
from backend.db import Database
from backend.jobs.local import LocalWorkerPool, worker_loop
from backend.jobs.pgnotify import JobListener, is_postgresql, own_senders
from backend.models import Job, JobKind, JobStatus, Recording, sender_id

API = "/api/v1"
REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.parametrize(
    "db_url", [pytest.param("postgresql", marks=pytest.mark.postgres)], indirect=True)


@pytest.fixture
def pg_url(db_url: str) -> str:
    assert is_postgresql(db_url)
    return db_url


def _recording(db: Database) -> str:
    with db.session() as s:
        rec = Recording(name="notify", status="ready", bundle_sha256="0" * 64, run_json={})
        s.add(rec)
        s.commit()
        return rec.id


def _job(rec_id: str) -> Job:
    return Job(kind=JobKind.process, target_id=rec_id, recording_id=rec_id)


def test_a_queued_job_is_announced_when_its_row_commits(pg_url: str, db: Database) -> None:
    rec_id = _recording(db)
    listener = JobListener(pg_url)
    try:
        assert listener.wait(0.2) == []  # LISTEN is on; nothing queued yet
        with db.session() as s:
            job = _job(rec_id)
            s.add(job)
            s.flush()
            assert listener.wait(0.3) == []  # the row exists in the transaction only
            s.commit()
            job_id = job.id
        assert listener.wait(5.0) == [job_id]
        with db.session() as s:  # rolled back: no row, no announcement
            s.add(_job(rec_id))
            s.flush()
            s.rollback()
        assert listener.wait(0.5) == []
        with db.session() as s:  # a finished job's row (a record, not work) says nothing
            s.add(Job(kind=JobKind.process, target_id=rec_id, recording_id=rec_id,
                      status=JobStatus.succeeded))
            s.commit()
        assert listener.wait(0.5) == []
    finally:
        listener.close()


def test_a_listener_ignores_the_jobs_its_own_pool_learns_of(pg_url: str, db: Database) -> None:
    rec_id = _recording(db)
    listener = JobListener(pg_url, ignore=own_senders(lambda: []))
    try:
        listener.wait(0.1)
        with db.session() as s:
            s.add(_job(rec_id))
            s.commit()
        assert listener.wait(0.5) == []  # sent by this very process: ignored
        assert sender_id().rpartition(":")[2].isdigit()
    finally:
        listener.close()


def test_a_worker_of_no_pool_is_woken_by_the_channel(pg_url: str, db: Database,
                                                     settings: Settings, client: TestClient,
                                                     sim_dir: Path) -> None:
    """The worker's fallback poll is 10 minutes: it can only have run the upload's processing
    job in time because the job's commit woke it."""
    listener = JobListener(pg_url)
    stop = threading.Event()
    ran: list[int] = []
    worker = threading.Thread(target=lambda: ran.append(worker_loop(
        settings, stop=stop, max_jobs=1, poll_s=600.0, listener=listener)))
    worker.start()
    try:
        time.sleep(0.5)  # the worker found nothing queued and waits on the channel
        r = client.post(f"{API}/recordings", files=folder_files(sim_dir))
        assert r.status_code in (200, 201, 202), r.text
        worker.join(120)
        assert ran == [1], "the worker was not woken by the queued job"
        with db.session() as s:
            status = s.scalar(select(Job.status).where(Job.id == r.json()["job"]["id"]))
        assert status == JobStatus.succeeded
    finally:
        stop.set()
        worker.join(5)


def test_a_servers_pool_is_woken_by_a_job_queued_in_another_process(
        pg_url: str, db: Database, settings: Settings, client: TestClient, sim_dir: Path) -> None:
    """A job queued by another process (here a second API process's upload, replayed as a
    plain insert from a subprocess) wakes this server's pool through the channel relay, long
    before the pool's 10-minute fallback poll."""
    r = client.post(f"{API}/recordings", files=folder_files(sim_dir))  # no pool yet: queued
    job_id = r.json()["job"]["id"]
    with db.session() as s:  # the job as if another process had just queued it
        s.delete(s.get(Job, job_id))
        s.commit()
    pool = LocalWorkerPool(settings.model_copy(update={"WORKERS": 1}), poll_s=600.0)
    pool.start()
    try:
        script = ("import sys; from backend.db import Database; from backend.models import Job, "
                  "JobKind; db = Database(sys.argv[1]); s = db.session().__enter__(); "
                  f"s.add(Job(id='{job_id}', kind=JobKind.process, target_id='{r.json()['id']}', "
                  f"recording_id='{r.json()['id']}')); s.commit()")
        subprocess.run([sys.executable, "-c", script, pg_url], cwd=REPO, check=True,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(REPO)})
        deadline = time.monotonic() + 180
        status = None
        while time.monotonic() < deadline:
            with db.session() as s:
                status = s.scalar(select(Job.status).where(Job.id == job_id))
            if status in (JobStatus.succeeded, JobStatus.failed):
                break
            time.sleep(0.2)
        assert status == JobStatus.succeeded, status
    finally:
        pool.stop()
