"""Sweeps split into chunks (backend.jobs.chunks): the merged result equals the sweep run in
one piece, progress counts chunks, a chunk whose worker is lost is failed by the reaper and
run again, deleting a sweep removes its chunks."""

from __future__ import annotations

import os
import threading
import time
from datetime import timedelta
from pathlib import Path

import pytest
from backend_testutil import folder_files, storage_env
from fastapi.testclient import TestClient
from sqlalchemy import select, update

from backend.config import Settings
from backend.db import Database
from backend.jobs import chunks, state
from backend.jobs.tasks import execute
from backend.models import Job, JobStatus, utcnow
from backend.storage import get_store, keys

API = "/api/v1"
REPO = Path(__file__).resolve().parents[2]
GRID = {"noise.q_position_m": [0.1, 1.0, 3.0], "update.every_s": [1, 4]}  # 6 configurations


def _ready(client: TestClient, db: Database, settings: Settings, sim_dir: Path) -> str:
    r = client.post(f"{API}/recordings", files=folder_files(sim_dir))
    assert execute(db, settings, r.json()["job"]["id"]) == "succeeded"
    return str(r.json()["id"])


def _chunk_objects(settings: Settings) -> list[str]:
    return [o.key for o in get_store(settings).iter_objects(keys.CHUNKS + "/")]


def test_plan_covers_every_configuration_once() -> None:
    for n, per in ((6, 2), (64, 8), (65, 8), (7, 3), (1000, 1), (3, 8)):
        ranges = chunks.plan(n, per)
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False))
        assert len(ranges) <= chunks.MAX_CHUNKS
        assert max(hi - lo for lo, hi in ranges) <= max(per, -(-n // chunks.MAX_CHUNKS))


def test_split_sweep_equals_the_sweep_in_one_piece(client: TestClient, db: Database,
                                                   settings: Settings, sim_dir: Path) -> None:
    rec_id = _ready(client, db, settings, sim_dir)
    split = settings.model_copy(update={"SWEEP_CHUNK_RUNS": 2})
    whole = settings.model_copy(update={"SWEEP_CHUNK_RUNS": 0})
    out = {}
    for name, cfg in (("split", split), ("whole", whole)):
        sw = client.post(f"{API}/recordings/{rec_id}/sweeps",
                         json={"name": name, "sweep": {"grid": GRID}}).json()
        assert execute(db, cfg, sw["job"]["id"]) == "succeeded"
        out[name] = client.get(f"{API}/sweeps/{sw['id']}").json()
    a, b = out["split"], out["whole"]
    assert a["status"] == "succeeded" and a["job"]["progress"] == 1.0
    assert a["summary"]["chunks"]["n"] == 3 and "chunks" not in b["summary"]
    assert len(a["summary"]["chunks"]["workers"]) == 1  # one process ran all three here
    ra, rb = a["result"]["rows"], b["result"]["rows"]
    assert [r["index"] for r in ra] == list(range(6))
    assert [r["values"] for r in ra] == [r["values"] for r in rb]
    for x, y in zip(ra, rb, strict=True):
        assert x["config"] == y["config"]
        for k in ("horizontal_rms_m", "log_likelihood", "nis_mean_over_dof"):
            assert abs(x["metrics"][k] - y["metrics"][k]) <= 1e-9 * max(1.0, abs(y["metrics"][k]))
    assert a["summary"]["best"] == b["summary"]["best"]
    # the chunks' jobs and objects are gone once the result is stored
    targets = chunks.all_chunk_targets(a["id"])
    with db.session() as s:
        assert s.scalar(select(Job.id).where(Job.target_id.in_(targets))) is None
    assert _chunk_objects(settings) == []


def test_lost_chunk_is_failed_and_run_again(client: TestClient, db: Database,
                                            settings: Settings, sim_dir: Path) -> None:
    rec_id = _ready(client, db, settings, sim_dir)
    cfg = settings.model_copy(update={"SWEEP_CHUNK_RUNS": 2})
    sw = client.post(f"{API}/recordings/{rec_id}/sweeps", json={"sweep": {"grid": GRID}}).json()
    with db.session() as s:
        parent = s.get(Job, sw["job"]["id"])
    assert parent is not None
    targets = chunks.start(db, cfg, parent, chunks.plan(6, 2))
    assert len(targets) == 3 and len(_chunk_objects(cfg)) == 3  # the specs
    from backend.storage_gc import collect

    assert collect(db, cfg, grace_s=0).removed == []  # kept while their sweep is active
    # chunk 1 is claimed by a worker that then dies (its heartbeat stops)
    with db.session() as s:
        lost = s.scalar(select(Job.id).where(Job.target_id == targets[1]))
    assert state.claim(db, lost, "local:gone-host:1")
    with db.session() as s:
        s.execute(update(Job).where(Job.id == lost)
                  .values(heartbeat_at=utcnow() - timedelta(hours=1)))
    result: list[str] = []
    t = threading.Thread(target=lambda: result.append(execute(db, cfg, parent.id)))
    t.start()
    # the coordinator runs chunks 0 and 2 and waits for 1; the reaper finds it lost
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        with db.session() as s:
            done = s.scalar(select(Job.id).where(Job.target_id == targets[2],
                                                 Job.status == JobStatus.succeeded))
            phase = s.scalar(select(Job.phase).where(Job.id == parent.id))
        if done and phase == "sweep: 2/3 chunks":  # the coordinator saw it done
            break
        time.sleep(0.2)
    with db.session() as s:
        progress = s.scalar(select(Job.progress).where(Job.id == parent.id))
        phase = s.scalar(select(Job.phase).where(Job.id == parent.id))
    assert phase == "sweep: 2/3 chunks" and 0.5 < progress < 0.8, (phase, progress)
    reaped = state.recover_stale(db, 1.0, worker_prefix="local:gone-host")
    assert [old for old, _ in reaped] == [lost] and reaped[0][1] is not None
    t.join(120)
    assert result == ["succeeded"]
    got = client.get(f"{API}/sweeps/{sw['id']}").json()
    assert got["status"] == "succeeded" and got["result"]["n_runs"] == 6
    assert [r["index"] for r in got["result"]["rows"]] == list(range(6))
    assert got["result"]["n_failed"] == 0


def test_deleting_a_sweep_removes_its_chunk_jobs(client: TestClient, db: Database,
                                                 settings: Settings, sim_dir: Path) -> None:
    rec_id = _ready(client, db, settings, sim_dir)
    sw = client.post(f"{API}/recordings/{rec_id}/sweeps", json={"sweep": {"grid": GRID}}).json()
    with db.session() as s:
        parent = s.get(Job, sw["job"]["id"])
    assert parent is not None
    targets = chunks.start(db, settings, parent, chunks.plan(6, 2))
    assert client.delete(f"{API}/sweeps/{sw['id']}").status_code == 204
    with db.session() as s:
        assert s.scalar(select(Job.id).where(Job.target_id.in_(targets))) is None
    # a chunk job still delivered to a worker finds no spec owner and is lost, not run
    from backend.storage_gc import collect

    rep = collect(db, settings, grace_s=0)  # the specs: no job references them any more
    assert sorted(rep.removed) == sorted(keys.chunk(t, "spec.json") for t in targets)


@pytest.mark.redis
def test_celery_workers_share_the_chunks(settings: Settings, db: Database, db_url: str,
                                         sim_dir: Path, tmp_path: Path) -> None:
    """Celery mode: the sweep's job goes to one worker, its chunks to the queue as one group;
    both workers run chunks."""
    from test_workers import _end, _redis_url_or_skip, _start_celery_worker, _wait_celery_ready

    from backend.main import create_app

    redis_url = _redis_url_or_skip()
    queue = f"test-chunks-{os.getpid()}-{int(time.time())}"
    cset = settings.model_copy(update={"JOB_BACKEND": "celery", "REDIS_URL": redis_url,
                                       "SWEEP_CHUNK_RUNS": 1})
    env = {**os.environ, "DATABASE_URL": db_url, "DATA_DIR": str(settings.DATA_DIR),
           "JOB_BACKEND": "celery", "REDIS_URL": redis_url, "CELERY_QUEUE": queue,
           "SWEEP_CHUNK_RUNS": "1", "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(REPO),
           **storage_env(settings)}
    log_paths = [tmp_path / f"celery{i}.log" for i in (1, 2)]
    procs = [_start_celery_worker(env, queue, path, name=f"w{i}")
             for i, path in enumerate(log_paths, 1)]
    os.environ["CELERY_QUEUE"] = queue
    try:
        with TestClient(create_app(cset, db)) as c:
            rec = c.post(f"{API}/recordings", files=folder_files(sim_dir)).json()
            _final(c, f"{API}/recordings/{rec['id']}", 180)
            # the sweep starts when both consume the queue: a worker still loading its kernels
            # would leave every chunk to the other (a slow start is not what this test is about)
            _wait_celery_ready(procs, log_paths)
            sw = c.post(f"{API}/recordings/{rec['id']}/sweeps",
                        json={"sweep": {"grid": GRID}}).json()
            got = _final(c, f"{API}/sweeps/{sw['id']}", 300)
        logs = "".join((tmp_path / f"celery{i}.log").read_text() for i in (1, 2))
        assert got["status"] == "succeeded", (got, logs[-3000:])
        workers = got["summary"]["chunks"]["workers"]
        assert got["summary"]["chunks"]["n"] == 6
        assert len(workers) == 2 and all(w.startswith("celery:") for w in workers), workers
        assert [r["index"] for r in got["result"]["rows"]] == list(range(6))
    finally:
        os.environ.pop("CELERY_QUEUE", None)
        for p in procs:
            _end(p)


def _final(c: TestClient, path: str, timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        doc = c.get(path).json()
        if doc["status"] in ("ready", "failed", "succeeded", "cancelled"):
            return doc
        time.sleep(0.3)
    raise AssertionError(f"{path} not finished after {timeout_s} s")
