"""The full service over several processes that share no folder: the API in one process, two
workers in two others, each with its own DATA_DIR; stored files in an S3 bucket (moto's server
on loopback), jobs claimed from the database. A recording uploaded through the API is processed
by a worker, swept in chunks by both workers, solved, and its results downloaded through the
API (chunks of one configuration, so that the second worker, polling every 0.5 s, surely
takes some)."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pyarrow.parquet as pq
import pytest
from backend_testutil import folder_files
from conftest import s3_settings_env
from s3_server import MotoServer, free_port

from backend.config import Settings
from backend.db import upgrade_to_head
from backend.storage import get_store

REPO = Path(__file__).resolve().parents[2]
GRID = {"noise.q_position_m": [0.1, 0.3, 1.0, 3.0], "update.every_s": [1, 4]}  # 8 runs


def _start(args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "backend", *args], cwd=REPO, env=env,
                            stdout=log.open("wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _end(p: subprocess.Popen[bytes]) -> None:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)


def _wait(get: Any, ok: Any, timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        last = get()
        if ok(last):
            return last
        time.sleep(0.3)
    raise AssertionError(f"{what}: not done after {timeout_s:g} s (last: {last})")


@pytest.fixture
def service(tmp_path: Path, s3_server: MotoServer,
            empty_db_url_factory: Any) -> Iterator[tuple[httpx.Client, dict[str, str],
                                                       list[Path]]]:
    kind = "postgresql" if os.environ.get("TEST_POSTGRES_URL") else "sqlite"
    db_url = empty_db_url_factory(kind)
    upgrade_to_head(db_url)
    store_env = s3_settings_env(s3_server)
    base = {**os.environ, **store_env, "DATABASE_URL": db_url, "JOB_BACKEND": "local",
            "DEMO": "0", "OPENBLAS_NUM_THREADS": "1", "SWEEP_CHUNK_RUNS": "1",
            "HEARTBEAT_STALE_S": "30", "AUTH_MODE": "local"}
    dirs = [tmp_path / n for n in ("api", "worker1", "worker2")]
    port = free_port()
    procs = [_start(["serve", "--host", "127.0.0.1", "--port", str(port)],
                    {**base, "DATA_DIR": str(dirs[0]), "WORKERS": "0"},
                    tmp_path / "api.log")]
    procs += [_start(["worker"], {**base, "DATA_DIR": str(d)}, tmp_path / f"{d.name}.log")
              for d in dirs[1:]]
    client = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=60)
    try:
        _wait(lambda: _health(client), bool, 60, "the API answers")
        yield client, store_env, dirs
    finally:
        client.close()
        for p in procs:
            _end(p)


def _health(client: httpx.Client) -> bool:
    try:
        return client.get("/health").status_code == 200
    except httpx.HTTPError:
        return False


def test_api_and_two_workers_share_only_the_bucket(
        service: tuple[httpx.Client, dict[str, str], list[Path]], sim_dir: Path) -> None:
    client, store_env, dirs = service
    r = client.post("/recordings", files=folder_files(sim_dir))
    assert r.status_code == 201, r.text
    rec_id = r.json()["id"]
    rec = _wait(lambda: client.get(f"/recordings/{rec_id}").json(),
                lambda x: x["status"] in ("ready", "failed"), 180, "processing")
    assert rec["status"] == "ready", rec
    assert rec["job"]["worker_id"].startswith("local:")

    sw = client.post(f"/recordings/{rec_id}/sweeps", json={"sweep": {"grid": GRID}}).json()
    sw = _wait(lambda: client.get(f"/sweeps/{sw['id']}").json(),
               lambda x: x["status"] in ("succeeded", "failed"), 300, "the sweep")
    assert sw["status"] == "succeeded", sw
    assert sw["summary"]["chunks"]["n"] == 8
    assert len(sw["summary"]["chunks"]["workers"]) == 2, "both workers ran chunks"
    assert [row["index"] for row in sw["result"]["rows"]] == list(range(8))
    assert sw["result"]["n_failed"] == 0

    best = sw["summary"]["best"]["horizontal_rms_m"]["index"]
    (sol,) = client.post(f"/sweeps/{sw['id']}/solutions", json={"rows": [best]}).json()["items"]
    sol = _wait(lambda: client.get(f"/solutions/{sol['id']}").json(),
                lambda x: x["status"] in ("succeeded", "failed"), 180, "the solve")
    assert sol["status"] == "succeeded", sol
    assert abs(sol["metrics"]["horizontal_rms_m"]
               - sw["result"]["rows"][best]["metrics"]["horizontal_rms_m"]) < 1e-9
    csv = client.get(f"/solutions/{sol['id']}/trajectory.csv")
    assert csv.status_code == 200 and len(csv.text.splitlines()) > 100
    par = client.get(f"/solutions/{sol['id']}/series.parquet")
    assert par.status_code == 200
    assert pq.read_table(io.BytesIO(par.content)).num_rows == len(csv.text.splitlines()) - 1
    series = client.get(f"/recordings/{rec_id}/series/imu", params={"max_points": 100})
    assert series.status_code == 200 and series.json()["n_total"] > 100

    # every stored file is in the bucket; the hosts' folders hold no stored file
    store = get_store(Settings(**store_env, DATA_DIR=dirs[0]))
    stored = [o.key for o in store.iter_objects("")]
    assert any(k.startswith(f"processed/{rec_id}/") for k in stored)
    assert any(k.startswith(f"results/{sol['id']}/") for k in stored)
    assert not any(k.startswith("chunks/") for k in stored)
    for d in dirs:
        for sub in ("blobs", "processed", "results"):
            assert not (d / sub).exists() or not any((d / sub).rglob("*.*")), (d, sub)
