"""Real job backends: the local worker pool (spawned processes) and Celery over Redis."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from backend_testutil import folder_files, storage_env
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.jobs.local import LocalWorkerPool

REPO = Path(__file__).resolve().parents[2]


def _wait_final(client: TestClient, job_id: str, timeout_s: float) -> dict:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        job = client.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return job
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} not finished after {timeout_s} s: {job}")


def test_local_worker_pool(client: TestClient, settings: Settings, db: Database,
                           sim_dir: Path) -> None:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    sols = client.post(f"/api/v1/recordings/{rec['id']}/solutions:batch", json={"configs": [
        {"name": "a", "config": {"update": {"every_s": 1}}},
        {"name": "b", "config": {"update": {"every_s": 2}}}]}).json()["items"]
    pool = LocalWorkerPool(settings, n_workers=2)
    pool.start()
    try:
        pids = pool.pids()
        assert len(pids) == 2
        job = _wait_final(client, rec["job"]["id"], 120)
        assert job["status"] == "succeeded" and job["worker_id"].startswith("local:")
        workers = set()
        for s in sols:
            j = _wait_final(client, s["job"]["id"], 180)
            assert j["status"] == "succeeded", j["error"]
            workers.add(j["worker_id"])
        assert all(int(w.rsplit(":", 1)[1]) in pids for w in workers | {job["worker_id"]})
        # SSE of a finished job: one final event
        with client.stream("GET", f"/api/v1/jobs/{sols[0]['job']['id']}/events") as ev:
            assert '"status": "succeeded"' in "".join(ev.iter_text())
        assert client.get(f"/api/v1/solutions/{sols[1]['id']}").json()["metrics"] is not None
    finally:
        pool.stop()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_queued_job_wakes_a_worker_without_the_poll(client: TestClient, settings: Settings,
                                                    sim_dir: Path) -> None:
    """A job queued through the API is claimed by a waiting worker through the pool's semaphore:
    with the fallback poll at 60 s, a worker that is idle (it has finished the recording's
    processing job and found nothing else) runs a solve queued afterwards long before its next
    poll of the database."""
    from backend.jobs import local

    assert local.FALLBACK_POLL_S >= 5.0  # the database is only a fallback
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    pool = LocalWorkerPool(settings, n_workers=1, poll_s=60.0)
    pool.start()
    try:
        assert _wait_final(client, rec["job"]["id"], 120)["status"] == "succeeded"
        time.sleep(0.5)  # the worker has looked for another job, found none and waits
        sol = client.post(f"/api/v1/recordings/{rec['id']}/solutions",
                          json={"name": "woken", "config": {}}).json()
        t_queued = time.monotonic()
        job = _wait_final(client, sol["job"]["id"], 50)  # < the 60 s poll: woken, not polled
        assert job["status"] == "succeeded", job["error"]
        assert time.monotonic() - t_queued < 50
    finally:
        pool.stop()


def test_sse_follows_a_running_job(client: TestClient, settings: Settings,
                                   sim_dir: Path) -> None:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    pool = LocalWorkerPool(settings, n_workers=1)
    events: list[str] = []

    def listen() -> None:
        with client.stream("GET", f"/api/v1/jobs/{rec['job']['id']}/events") as ev:
            events.extend(ln for ln in ev.iter_lines() if ln.startswith("event:"))

    th = threading.Thread(target=listen)
    th.start()
    pool.start()
    try:
        th.join(120)
    finally:
        pool.stop()
    assert not th.is_alive()
    assert events[0] == "event: job" and events[-1] == "event: end"


def test_concurrent_requests(client: TestClient, settings: Settings, sim_dir: Path) -> None:
    """Concurrent writes through the API while workers write progress: no 'database is
    locked' on SQLite (BEGIN IMMEDIATE + busy_timeout), no serialization errors on PostgreSQL."""
    recs = []
    for i in range(3):
        files = folder_files(sim_dir) + [("files", ("n.txt", f"{i}".encode()))]
        recs.append(client.post("/api/v1/recordings", files=files).json())
    errors: list[str] = []

    def hammer(k: int) -> None:
        for j in range(15):
            rec = recs[(k + j) % 3]
            r = client.patch(f"/api/v1/recordings/{rec['id']}", json={"name": f"n{k}-{j}"})
            r2 = client.get("/api/v1/recordings?limit=5")
            if r.status_code != 200 or r2.status_code != 200:
                errors.append(r.text + r2.text)

    threads = [threading.Thread(target=hammer, args=(k,)) for k in range(6)]
    pool = LocalWorkerPool(settings, n_workers=2)  # workers write progress at the same time
    pool.start()
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
    finally:
        pool.stop()
    assert errors == []


@pytest.mark.redis
def test_celery_worker_completes_job(settings: Settings, db: Database, db_url: str,
                                     sim_dir: Path, tmp_path: Path) -> None:
    redis_url = os.environ.get("REDIS_URL")
    if not redis_url:
        pytest.skip("REDIS_URL not set: Celery/Redis test skipped "
                    "(set REDIS_URL=redis://127.0.0.1:6379/0)")
    import redis

    try:
        redis.Redis.from_url(redis_url, socket_timeout=2).ping()
    except redis.RedisError as exc:
        pytest.skip(f"Redis at {redis_url} not reachable ({exc}): test skipped")
    from backend.main import create_app

    # a queue name of our own, so parallel runs do not steal each other's tasks
    queue = f"test-{os.getpid()}-{int(time.time())}"
    cset = settings.model_copy(update={"JOB_BACKEND": "celery", "REDIS_URL": redis_url})
    env = {**os.environ, "DATABASE_URL": db_url, "DATA_DIR": str(settings.DATA_DIR),
           "JOB_BACKEND": "celery", "REDIS_URL": redis_url, "CELERY_QUEUE": queue,
           "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(REPO), **storage_env(settings)}
    log = open(tmp_path / "celery.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "celery", "-A", "backend.jobs.celery_app", "worker",
         "--pool=solo", "--concurrency=1", "-Q", queue, "--without-gossip", "--without-mingle",
         "--loglevel=INFO"], cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        os.environ["CELERY_QUEUE"] = queue
        with TestClient(create_app(cset, db)) as c:
            rec = c.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
            job = _wait_final(c, rec["job"]["id"], 180)
            assert job["status"] == "succeeded", (job, (tmp_path / "celery.log").read_text())
            assert job["worker_id"].startswith("celery:")
            assert c.get(f"/api/v1/recordings/{rec['id']}").json()["status"] == "ready"
    finally:
        os.environ.pop("CELERY_QUEUE", None)
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
        log.close()


def _redis_url_or_skip() -> str:
    redis_url = os.environ.get("REDIS_URL")
    if not redis_url:
        pytest.skip("REDIS_URL not set: Celery/Redis test skipped "
                    "(set REDIS_URL=redis://127.0.0.1:6379/0)")
    import redis

    try:
        redis.Redis.from_url(redis_url, socket_timeout=2).ping()
    except redis.RedisError as exc:
        pytest.skip(f"Redis at {redis_url} not reachable ({exc}): test skipped")
    return redis_url


def _start_celery_worker(env: dict[str, str], queue: str, log_path: Path,
                         name: str = "worker") -> subprocess.Popen:
    log = open(log_path, "a")  # noqa: SIM115
    return subprocess.Popen(
        [sys.executable, "-m", "celery", "-A", "backend.jobs.celery_app", "worker",
         "--pool=solo", "--concurrency=1", "-Q", queue, "-n", f"{name}@%h", "--without-gossip",
         "--without-mingle", "--without-heartbeat", "--loglevel=INFO"],
        cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)


def _wait_celery_ready(procs: list[subprocess.Popen], log_paths: list[Path],
                       timeout_s: float = 180) -> None:
    """Until every worker has logged Celery's "ready." line (its kernels loaded, its consumer
    on the queue): a test that needs several workers must not start before the slowest one."""
    deadline = time.monotonic() + timeout_s
    while True:
        logs = [p.read_text() if p.exists() else "" for p in log_paths]
        if all(" ready." in log for log in logs):
            return
        for proc, log in zip(procs, logs, strict=True):
            assert proc.poll() is None, f"a Celery worker exited: {log[-3000:]}"
        assert time.monotonic() < deadline, f"workers not ready after {timeout_s} s: " + \
            " | ".join(log[-1000:] for log in logs)
        time.sleep(0.2)


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


@pytest.mark.redis
def test_celery_worker_killed_mid_job_is_reaped_and_retried(
        settings: Settings, db: Database, db_url: str, sim_dir: Path, tmp_path: Path) -> None:
    """SIGKILL of the Celery worker while it runs a job: the API process's reaper fails the job
    (worker_lost) within 2 x HEARTBEAT_STALE_S and sends attempt 2, which a new worker runs."""
    redis_url = _redis_url_or_skip()
    from backend.main import create_app

    queue = f"test-reap-{os.getpid()}-{int(time.time())}"
    from backend.jobs.tasks import HEARTBEAT_EVERY_S

    stale_s = 2.5 * HEARTBEAT_EVERY_S  # a live job heartbeats well within it
    cset = settings.model_copy(update={"JOB_BACKEND": "celery", "REDIS_URL": redis_url,
                                       "HEARTBEAT_STALE_S": stale_s})
    env = {**os.environ, "DATABASE_URL": db_url, "DATA_DIR": str(settings.DATA_DIR),
           "JOB_BACKEND": "celery", "REDIS_URL": redis_url, "CELERY_QUEUE": queue,
           "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(REPO), **storage_env(settings)}
    log_path = tmp_path / "celery.log"
    first = _start_celery_worker(env, queue, log_path)
    second: subprocess.Popen | None = None
    try:
        os.environ["CELERY_QUEUE"] = queue
        with TestClient(create_app(cset, db)) as c:
            rec = c.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
            # the processing job reuses the upload check's work (it ends at once): the job to
            # kill is a sweep of 200 configurations, which runs for seconds
            assert _wait_final(c, rec["job"]["id"], 120)["status"] == "succeeded"
            r = c.post(f"/api/v1/recordings/{rec['id']}/sweeps", json={"sweep": {"grid": {
                "noise.q_position_m": [0.5 + 0.25 * i for i in range(20)],
                "update.every_s": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}}})
            assert r.status_code in (200, 201, 202), r.text
            job_id = r.json()["job"]["id"]
            t_end = time.monotonic() + 120
            while (job := c.get(f"/api/v1/jobs/{job_id}").json())["status"] == "queued":
                assert time.monotonic() < t_end and first.poll() is None, log_path.read_text()
                time.sleep(0.05)
            assert job["status"] == "running", job
            assert job["worker_id"].endswith(f":{first.pid}")
            first.kill()  # SIGKILL mid-job: the worker cannot report anything
            first.wait(10)
            t_kill = time.monotonic()
            failed = _wait_final(c, job_id, 60)
            reaped_after = time.monotonic() - t_kill
            assert failed["status"] == "failed" and failed["error"]["code"] == "worker_lost"
            jobs = c.get("/api/v1/jobs", params={"limit": 10}).json()["items"]
            retry = next(j for j in jobs if j["retry_of"] == job_id)
            assert retry["attempt"] == 2 and retry["status"] == "queued"
            second = _start_celery_worker(env, queue, log_path)  # sent to the broker already
            done = _wait_final(c, retry["id"], 180)
            assert done["status"] == "succeeded", (done, log_path.read_text())
            assert done["worker_id"].endswith(f":{second.pid}")
            assert c.get(f"/api/v1/recordings/{rec['id']}").json()["status"] == "ready"
            print(f"killed Celery worker's job failed {reaped_after:.1f} s after the kill "
                  f"(HEARTBEAT_STALE_S {stale_s:g} s)")
    finally:
        os.environ.pop("CELERY_QUEUE", None)
        _end(first)
        if second is not None:
            _end(second)
