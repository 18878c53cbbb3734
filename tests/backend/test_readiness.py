"""GET /ready (backend.readiness): 503 with Retry-After while the job workers or the upload-check
processes are still loading their code and kernels, 200 once they are warm; /health answers
throughout. The pool and the check processes are the real ones."""

from __future__ import annotations

import time
from concurrent.futures import Future

import pytest
from fastapi.testclient import TestClient

from backend import ingest
from backend.config import Settings
from backend.db import Database
from backend.jobs.local import LocalWorkerPool
from backend.main import create_app
from backend.readiness import Readiness

API = "/api/v1"
# readiness never touches the database: one database kind is enough
pytestmark = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)


def test_ready_waits_for_the_check_processes(client: TestClient) -> None:
    assert client.get(f"{API}/ready").json()["status"] == "ready"  # nothing to wait for
    pending: Future[bool] = Future()
    client.app.state.readiness = Readiness(None, [pending])  # type: ignore[attr-defined]
    r = client.get(f"{API}/ready")
    assert r.status_code == 503 and r.headers["Retry-After"] == "1"
    assert r.json() == {"status": "starting", "workers_warm": 0, "workers": 0,
                        "checks_warm": 0, "checks": 1}
    assert client.get(f"{API}/health").status_code == 200  # alive, just not ready
    pending.set_result(True)
    assert client.get(f"{API}/ready").json()["checks_warm"] == 1
    failed: Future[bool] = Future()
    failed.set_exception(RuntimeError("check process died"))
    client.app.state.readiness = Readiness(None, [failed])  # type: ignore[attr-defined]
    # not waited for: uploads fall back to checking in the server
    assert client.get(f"{API}/ready").status_code == 200


def test_ready_once_the_real_workers_and_check_processes_are_warm(settings: Settings,
                                                                  db: Database) -> None:
    cfg = settings.model_copy(update={"WORKERS": 2})
    pool = LocalWorkerPool(cfg)
    pool.start()
    try:
        app = create_app(cfg, db)
        app.state.readiness = Readiness(pool, ingest.warm_check_pool(2))
        with TestClient(app) as c:
            deadline = time.monotonic() + 180
            while True:
                r = c.get(f"{API}/ready")
                if r.status_code == 200:
                    break
                assert r.status_code == 503 and r.headers["Retry-After"] == "1", r.text
                assert time.monotonic() < deadline, r.json()
                time.sleep(0.1)
        assert r.json() == {"status": "ready", "workers_warm": 2, "workers": 2,
                            "checks_warm": 2, "checks": 2}
        assert pool.warm_workers() == 2
    finally:
        pool.stop()
