"""Upload checks run in parallel, as many at once as the service has job workers."""

from __future__ import annotations

import threading
from pathlib import Path

from backend_testutil import folder_files
from fastapi.testclient import TestClient

from backend import ingest
from backend.config import Settings
from backend.db import Database
from backend.main import create_app
from backend.storage import get_store, keys


def test_concurrent_uploads_are_checked_in_parallel(settings: Settings, db: Database,
                                                   sim_dir: Path) -> None:
    """Three uploads at once on a service with two workers: the check pool has two processes
    (it had one, so every upload waited for the checks of those before it), and each upload
    is a recording whose check result the processing job finds."""
    two = settings.model_copy(update={"WORKERS": 2})
    with ingest._pool_lock:  # a pool made by an earlier test with another worker count
        if ingest._pool is not None:
            ingest._pool.shutdown(wait=True)
        ingest._pool = None
    files = folder_files(sim_dir)
    out: list[int] = []
    with TestClient(create_app(two, db)) as c:
        def up(k: int) -> None:
            extra = ("files", ("notes.txt", f"upload {k}".encode()))  # distinct bundles
            out.append(c.post("/api/v1/recordings", files=[*files, extra]).status_code)

        threads = [threading.Thread(target=up, args=(k,)) for k in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert out == [201, 201, 201]
    pool = ingest._pool
    assert pool is not None and pool._max_workers == 2
    assert len(pool._processes) == 2  # two checks ran at the same time
    # the check results where the processing jobs look for them (the data folder or the bucket)
    cached = [o.key for o in get_store(two).iter_objects(keys.PROCESSED + "/")
              if o.key.endswith("/preprocessed.pkl")]
    assert len(cached) == 3, cached
