"""Autotune's batches of evaluations split into chunk jobs (backend.jobs.tune over
backend.jobs.chunks): the result equals the autotune run in one process, the chunks run on the
local pool's and on Celery's workers, progress counts evaluations and chunks, a chunk whose
worker is lost is failed by the reaper and run again, cancelling or deleting the autotune
removes its chunk jobs."""

from __future__ import annotations

import os
import re
import threading
import time
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
from backend_testutil import folder_files, storage_env
from fastapi.testclient import TestClient
from sqlalchemy import select, update

from backend.config import Settings
from backend.db import Database
from backend.jobs import chunks, state
from backend.jobs.tasks import execute
from backend.main import create_app
from backend.models import Job, JobStatus, utcnow
from backend.storage import get_store, keys

API = "/api/v1"
REPO = Path(__file__).resolve().parents[2]
# L-BFGS-B on two parameters: batches of 3 points (the point and its two gradient steps)
REQUEST = {"params": ["noise.q_position_m", "noise.r_position_m"], "method": "L-BFGS-B",
           "max_evaluations": 9}
PHASE = re.compile(r"^autotune: (\d+)/9 evaluations, batch (\d+): (\d+)/(\d+) chunks$")
LOST_WORKER = "local:gone-host:1"


def _split(settings: Settings) -> Settings:
    """Every batch of 2 points or more split, one point per chunk."""
    return settings.model_copy(update={"AUTOTUNE_CHUNK_POINTS": 1, "AUTOTUNE_SPLIT_MIN_S": 0.0})


def _ready(client: TestClient, db: Database, settings: Settings, sim_dir: Path) -> str:
    r = client.post(f"{API}/recordings", files=folder_files(sim_dir))
    assert execute(db, settings, r.json()["job"]["id"]) == "succeeded"
    return str(r.json()["id"])


def _in_process(client: TestClient, db: Database, settings: Settings, rec_id: str
                ) -> dict[str, Any]:
    """The same request run in the coordinator's process alone (no chunks)."""
    whole = settings.model_copy(update={"AUTOTUNE_CHUNK_POINTS": 0})
    at = client.post(f"{API}/recordings/{rec_id}/autotune", json=REQUEST).json()
    assert execute(db, whole, at["job"]["id"]) == "succeeded"
    doc: dict[str, Any] = client.get(f"{API}/sweeps/{at['id']}").json()
    assert "chunks" not in doc["summary"]
    return doc


def _assert_same_tuning(a: dict[str, Any], b: dict[str, Any]) -> None:
    ra, rb = a["result"], b["result"]
    for k in ("values", "values_before", "log_likelihood_before", "log_likelihood_after",
              "trace", "n_evaluations", "n_batches", "config", "metrics_after", "message"):
        assert ra[k] == rb[k], k


def _chunk_jobs(db: Database, sweep_id: str) -> list[Job]:
    with db.session() as s:
        return list(s.scalars(select(Job).where(
            Job.target_id.in_(chunks.all_chunk_targets(sweep_id)))))


def _chunk_objects(settings: Settings) -> list[str]:
    return [o.key for o in get_store(settings).iter_objects(keys.CHUNKS + "/")]


def test_split_autotune_equals_the_autotune_in_one_process(
        client: TestClient, db: Database, settings: Settings, sim_dir: Path) -> None:
    rec_id = _ready(client, db, settings, sim_dir)
    whole = _in_process(client, db, settings, rec_id)
    at = client.post(f"{API}/recordings/{rec_id}/autotune", json=REQUEST).json()
    assert execute(db, _split(settings), at["job"]["id"]) == "succeeded"
    split = client.get(f"{API}/sweeps/{at['id']}").json()
    _assert_same_tuning(split, whole)
    res = split["result"]
    assert res["log_likelihood_after"] > res["log_likelihood_before"]
    assert res["n_evaluations"] == len(res["trace"]) and res["n_batches"] >= 3
    # the first point is evaluated here (timed), every later batch of 3 is split
    ch = split["summary"]["chunks"]
    assert ch["batches"] == res["n_batches"] and ch["n"] == res["n_evaluations"] - 1
    assert len(ch["workers"]) == 1  # this process ran every chunk
    assert split["summary"]["n_batches"] == res["n_batches"]
    assert split["job"]["progress"] == 1.0
    # the chunk jobs and objects are gone once the result is stored
    assert _chunk_jobs(db, at["id"]) == [] and _chunk_objects(settings) == []


def test_small_batches_stay_in_process(client: TestClient, db: Database, settings: Settings,
                                       sim_dir: Path) -> None:
    """The rule: a batch whose measured in-process time is below AUTOTUNE_SPLIT_MIN_S is not
    split (an evaluation of the 5-minute recording takes milliseconds)."""
    rec_id = _ready(client, db, settings, sim_dir)
    cfg = settings.model_copy(update={"AUTOTUNE_CHUNK_POINTS": 1, "AUTOTUNE_SPLIT_MIN_S": 30.0})
    at = client.post(f"{API}/recordings/{rec_id}/autotune", json=REQUEST).json()
    assert execute(db, cfg, at["job"]["id"]) == "succeeded"
    got = client.get(f"{API}/sweeps/{at['id']}").json()
    assert "chunks" not in got["summary"] and got["result"]["n_batches"] >= 3


class _LostChunk:
    """Runs the autotune job in a thread; a worker that then dies (its heartbeat stops) claims
    one chunk of a batch; ``wait`` returns once the coordinator waits for that chunk alone."""

    def __init__(self, db: Database, settings: Settings, sweep_id: str, job_id: str) -> None:
        self.db, self.sweep_id = db, sweep_id
        self.result: list[str] = []
        self.lost: str | None = None
        self.job_id = job_id
        self._stop = threading.Event()
        self.thread = threading.Thread(target=lambda: self.result.append(
            execute(db, settings, job_id)))
        self.saboteur = threading.Thread(target=self._claim_one)
        self.saboteur.start()
        self.thread.start()

    def _claim_one(self) -> None:
        targets = chunks.all_chunk_targets(self.sweep_id)
        while not self._stop.is_set():
            with self.db.session() as s:
                queued = list(s.scalars(select(Job.id).where(
                    Job.target_id.in_(targets), Job.status == JobStatus.queued)
                    .order_by(Job.created_at.desc())))
            for job_id in queued:  # the coordinator runs the first ones: take the last
                if state.claim(self.db, job_id, LOST_WORKER):
                    with self.db.session() as s:
                        s.execute(update(Job).where(Job.id == job_id)
                                  .values(heartbeat_at=utcnow() - timedelta(hours=1)))
                    self.lost = job_id
                    return
            time.sleep(0.002)

    def wait(self, timeout_s: float = 120) -> str:
        """The coordinator's phase while it waits for the lost chunk."""
        deadline = time.monotonic() + timeout_s
        try:
            while time.monotonic() < deadline:
                if self.lost is not None:
                    with self.db.session() as s:
                        phase = s.scalar(select(Job.phase).where(Job.id == self.job_id)) or ""
                    m = PHASE.match(phase)
                    if m and int(m[3]) == int(m[4]) - 1:
                        return phase
                assert self.thread.is_alive(), (self.result, "finished without the lost chunk")
                time.sleep(0.05)
            raise AssertionError("the coordinator did not wait for the lost chunk")
        finally:
            self._stop.set()
            self.saboteur.join(10)


def _start(client: TestClient, db: Database, settings: Settings, sim_dir: Path
           ) -> tuple[str, dict[str, Any], _LostChunk]:
    rec_id = _ready(client, db, settings, sim_dir)
    at = client.post(f"{API}/recordings/{rec_id}/autotune", json=REQUEST).json()
    return rec_id, at, _LostChunk(db, _split(settings), at["id"], at["job"]["id"])


def test_lost_chunk_is_failed_and_run_again(client: TestClient, db: Database,
                                            settings: Settings, sim_dir: Path) -> None:
    rec_id, at, run = _start(client, db, settings, sim_dir)
    phase = run.wait()
    done, batch = int(PHASE.match(phase)[1]), int(PHASE.match(phase)[2])  # type: ignore[index]
    assert 1 <= done < 9 and batch >= 1, phase
    # the reaper finds the chunk's worker lost: failed, attempt 2 queued, the coordinator runs it
    reaped = state.recover_stale(db, 1.0, worker_prefix="local:gone-host")
    assert [old for old, _ in reaped] == [run.lost] and reaped[0][1] is not None
    run.thread.join(120)
    assert run.result == ["succeeded"]
    with db.session() as s:
        lost = s.get(Job, run.lost)
    assert lost is None  # the batch's chunk jobs were removed after it
    split = client.get(f"{API}/sweeps/{at['id']}").json()
    _assert_same_tuning(split, _in_process(client, db, settings, rec_id))
    assert _chunk_jobs(db, at["id"]) == []


def test_cancelling_the_autotune_removes_its_chunk_jobs(
        client: TestClient, db: Database, settings: Settings, sim_dir: Path) -> None:
    _, at, run = _start(client, db, settings, sim_dir)
    run.wait()
    assert _chunk_jobs(db, at["id"])
    r = client.post(f"{API}/jobs/{at['job']['id']}/cancel")
    assert r.status_code == 200, r.text
    run.thread.join(60)
    assert run.result == ["cancelled"]
    assert client.get(f"{API}/sweeps/{at['id']}").json()["status"] == "cancelled"
    assert _chunk_jobs(db, at["id"]) == [] and _chunk_objects(settings) == []


def test_deleting_the_autotune_removes_its_chunk_jobs(
        client: TestClient, db: Database, settings: Settings, sim_dir: Path) -> None:
    _, at, run = _start(client, db, settings, sim_dir)
    run.wait()
    assert _chunk_jobs(db, at["id"])
    assert client.delete(f"{API}/sweeps/{at['id']}").status_code == 204
    assert _chunk_jobs(db, at["id"]) == []
    run.thread.join(60)
    assert run.result == ["lost"]  # its job row is gone: it stops at its next report
    assert _chunk_jobs(db, at["id"]) == []


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)  # the embedded mode's database
def test_local_pool_workers_run_the_chunks(client: TestClient, settings: Settings,
                                           db: Database, sim_dir: Path) -> None:
    """The embedded mode with two worker processes: the autotune's job coordinates, the
    chunks run in the pool's processes, the result is the in-process one."""
    from backend.jobs.local import LocalWorkerPool, worker_id_for

    rec_id = _ready(client, db, settings, sim_dir)
    whole = _in_process(client, db, settings, rec_id)
    cfg = _split(settings).model_copy(update={"JOB_BACKEND": "local", "WORKERS": 2})
    pool = LocalWorkerPool(cfg)
    pool.start()
    try:
        with TestClient(create_app(cfg, db)) as c:
            at = c.post(f"{API}/recordings/{rec_id}/autotune", json=REQUEST).json()
            split = _final(c, f"{API}/sweeps/{at['id']}", 180)
        pool_workers = {worker_id_for(pid) for pid in pool.pids()}
    finally:
        pool.stop()
    assert split["status"] == "succeeded", split
    assert split["job"]["worker_id"] in pool_workers
    ch = split["summary"]["chunks"]
    assert ch["n"] == split["result"]["n_evaluations"] - 1
    assert ch["workers"] and set(ch["workers"]) <= pool_workers, (ch, pool_workers)
    assert _chunk_jobs(db, at["id"]) == []
    _assert_same_tuning(split, whole)


@pytest.mark.redis
@pytest.mark.parametrize("db_url", [pytest.param("postgresql", marks=pytest.mark.postgres)],
                         indirect=True)  # the Celery deployment's database
def test_celery_workers_share_the_chunks(client: TestClient, settings: Settings, db: Database,
                                         db_url: str, sim_dir: Path, tmp_path: Path) -> None:
    """Celery mode: the autotune's job goes to one worker, each batch's chunks to the queue as
    one group; both workers (both ready before the autotune is submitted) run chunks."""
    from test_workers import _end, _redis_url_or_skip, _start_celery_worker

    redis_url = _redis_url_or_skip()
    queue = f"test-tune-chunks-{os.getpid()}-{int(time.time())}"
    cset = _split(settings).model_copy(update={"JOB_BACKEND": "celery", "REDIS_URL": redis_url})
    env = {**os.environ, "DATABASE_URL": db_url, "DATA_DIR": str(settings.DATA_DIR),
           "JOB_BACKEND": "celery", "REDIS_URL": redis_url, "CELERY_QUEUE": queue,
           "AUTOTUNE_CHUNK_POINTS": "1", "AUTOTUNE_SPLIT_MIN_S": "0",
           "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(REPO), **storage_env(settings)}
    logs = [tmp_path / f"celery{i}.log" for i in (1, 2)]
    procs = [_start_celery_worker(env, queue, log) for log in logs]
    try:
        # while the workers start (they take jobs from the queue only): the recording and the
        # in-process result, here
        rec_id = _ready(client, db, settings, sim_dir)
        whole = _in_process(client, db, settings, rec_id)
        deadline = time.monotonic() + 120
        while not all(log.exists() and "ready." in log.read_text() for log in logs):
            assert time.monotonic() < deadline, "the Celery workers did not start"
            assert all(p.poll() is None for p in procs), [log.read_text() for log in logs]
            time.sleep(0.2)
        os.environ["CELERY_QUEUE"] = queue
        with TestClient(create_app(cset, db)) as c:
            at = c.post(f"{API}/recordings/{rec_id}/autotune", json=REQUEST).json()
            split = _final(c, f"{API}/sweeps/{at['id']}", 180)
        text = "".join(log.read_text() for log in logs)
    finally:
        os.environ.pop("CELERY_QUEUE", None)
        for p in procs:
            _end(p)
    assert split["status"] == "succeeded", (split, text[-3000:])
    assert split["job"]["worker_id"].startswith("celery:")
    ch = split["summary"]["chunks"]
    assert ch["n"] == split["result"]["n_evaluations"] - 1
    assert len(ch["workers"]) == 2 and all(w.startswith("celery:") for w in ch["workers"]), ch
    assert _chunk_jobs(db, at["id"]) == []
    _assert_same_tuning(split, whole)


def _final(c: TestClient, path: str, timeout_s: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        doc: dict[str, Any] = c.get(path).json()
        if doc["status"] in ("ready", "failed", "succeeded", "cancelled"):
            return doc
        time.sleep(0.2)
    raise AssertionError(f"{path} not finished after {timeout_s} s")
