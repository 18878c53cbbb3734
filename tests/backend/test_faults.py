"""Faults: a worker killed mid-job, the server killed and restarted with jobs queued and running,
the database unreachable at start, the disk full while storing, job timeouts.

Real processes throughout: local worker processes (LocalWorkerPool) and `python -m backend
serve` subprocesses; the only stand-in is the full disk (an OSError(ENOSPC) raised by the file
the upload streams into, or by the blob store), since no small file system can be mounted here.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from backend_testutil import folder_files, stored_files, stored_keys
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from backend import blobs, ingest
from backend.config import Settings
from backend.db import Database
from backend.jobs import state, tasks
from backend.jobs.local import LocalWorkerPool, sweep_stale_temp
from backend.models import Job, JobStatus, Recording, RecordingFile
from backend.storage import get_store, keys

REPO = Path(__file__).resolve().parents[2]
FINAL = ("succeeded", "failed", "cancelled")


def _wait(pred: Any, timeout_s: float, what: str, every_s: float = 0.05) -> Any:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def _job(client: TestClient | httpx.Client, job_id: str) -> dict:
    r = client.get(f"/api/v1/jobs/{job_id}")
    assert r.status_code == 200, r.text
    return r.json()


def _jobs_of(db: Database, target_id: str) -> list[Job]:
    with db.session() as s:
        return list(s.scalars(select(Job).where(Job.target_id == target_id)
                              .order_by(Job.attempt)))


def _count(db: Database, model: Any) -> int:
    with db.session() as s:
        return s.scalar(select(func.count()).select_from(model)) or 0


# --------------------------------------------------------------------------- killed worker


def test_worker_killed_mid_job_is_failed_and_retried(
        client: TestClient, settings: Settings, db: Database, sim_dir: Path) -> None:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    # the heaviest solve of the configuration (10 states, RTS): it runs long enough to be seen
    sol = client.post(f"/api/v1/recordings/{rec['id']}/solutions", json={"name": "k", "config": {
        "smoother": True, "model": "augmented", "augmented": {"scale_factors": True}}}).json()
    pool = LocalWorkerPool(settings, n_workers=1)
    pool.start()
    try:
        _wait(lambda: _job(client, rec["job"]["id"])["status"] in FINAL, 120, "processing")
        # the solve job: kill its worker while it runs
        running = _wait(lambda: (j := _job(client, sol["job"]["id"]))["status"] == "running"
                        and j, 60, "the solve job to start")
        pid = int(running["worker_id"].rsplit(":", 1)[1])
        assert pid in pool.pids()
        os.kill(pid, signal.SIGKILL)
        # the supervisor notices: the job ends failed (worker_lost), a new attempt runs
        first = _wait(lambda: (j := _job(client, sol["job"]["id"]))["status"] in FINAL and j,
                      30, "the killed job to be failed")
        assert first["status"] == "failed" and first["error"]["code"] == "worker_lost"
        assert str(pid) in first["error"]["message"]
        attempts = _jobs_of(db, sol["id"])
        assert [j.attempt for j in attempts] == [1, 2]
        assert attempts[1].retry_of == first["id"]
        second = _wait(lambda: (j := _job(client, attempts[1].id))["status"] in FINAL and j,
                       180, "the second attempt")
        assert second["status"] == "succeeded", second
        assert int(second["worker_id"].rsplit(":", 1)[1]) != pid  # a restarted worker
        s = client.get(f"/api/v1/solutions/{sol['id']}").json()
        assert s["status"] == "succeeded" and s["metrics"] is not None
        assert client.get(f"/api/v1/solutions/{sol['id']}/series").status_code == 200
        # the killed attempt left no temp input folder and no half-written result folder
        assert not list(settings.tmp_dir.glob(f"job-{first['id']}-*"))
        assert not list(settings.results_dir.glob(".*"))
    finally:
        pool.stop()


def test_killed_job_out_of_attempts_is_failed_and_its_outputs_not_served(
        client: TestClient, settings: Settings, db: Database, sim_dir: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """With no attempt left the job stays failed, the solution is failed, nothing is served and
    the partial outputs of the dead worker are removed."""
    monkeypatch.setattr(state, "MAX_AUTO_ATTEMPTS", 1)
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    sol = client.post(f"/api/v1/recordings/{rec['id']}/solutions", json={}).json()
    pool = LocalWorkerPool(settings, n_workers=1)
    pool.start()
    try:
        _wait(lambda: _job(client, rec["job"]["id"])["status"] in FINAL, 120, "processing")
        running = _wait(lambda: (j := _job(client, sol["job"]["id"]))["status"] == "running"
                        and j, 60, "the solve job to start")
        pid = int(running["worker_id"].rsplit(":", 1)[1])
        # what a worker killed while writing leaves behind (results.write_tables' temp folder)
        partial = settings.results_dir / f".{sol['id']}.deadbeef"
        partial.mkdir(parents=True)
        (partial / "series.parquet").write_bytes(b"PAR1 half")
        os.kill(pid, signal.SIGKILL)
        job = _wait(lambda: (j := _job(client, sol["job"]["id"]))["status"] in FINAL and j,
                    30, "the killed job to be failed")
        assert job["status"] == "failed" and job["error"]["code"] == "worker_lost"
        assert len(_jobs_of(db, sol["id"])) == 1  # no automatic attempt left
        s = client.get(f"/api/v1/solutions/{sol['id']}").json()
        assert s["status"] == "failed" and s["error"]["code"] == "worker_lost"
        r = client.get(f"/api/v1/solutions/{sol['id']}/series")
        assert r.status_code == 404 and "no results" in r.json()["error"]["message"], r.text
        assert client.get(f"/api/v1/solutions/{sol['id']}/trajectory.csv").status_code == 404
        assert not partial.exists() and stored_keys(settings, keys.result(sol["id"])) == []
        assert not list(settings.tmp_dir.glob(f"job-{job['id']}-*"))
        # a manual retry runs to the end
        r = client.post(f"/api/v1/jobs/{job['id']}/retry")
        assert r.status_code in (200, 201, 202), r.text
        new = r.json()
        done = _wait(lambda: (j := _job(client, new["id"]))["status"] in FINAL and j, 180,
                     "the manual retry")
        assert done["status"] == "succeeded", done
    finally:
        pool.stop()


# --------------------------------------------------------------------------- timeouts


def test_job_timeout_fails_the_job_and_removes_outputs(
        client: TestClient, settings: Settings, db: Database, sim_dir: Path) -> None:
    """JOB_TIMEOUT_S is the time limit of each job (checked at every progress report)."""
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    assert tasks.execute(db, settings, rec["job"]["id"]) == JobStatus.succeeded
    # the preprocessed recording is kept for the solve jobs (it used to be deleted at once by
    # write_tables replacing the folder it had just been written to)
    assert get_store(settings).exists(tasks.cache_key(rec["id"]))
    # far below the time of any solve (the cached preprocessing makes a solve take ~50 ms)
    short = settings.model_copy(update={"JOB_TIMEOUT_S": 0.001})
    with TestClient(__import__("backend.main", fromlist=["create_app"]).create_app(short, db)
                    ) as c2:
        sol = c2.post(f"/api/v1/recordings/{rec['id']}/solutions",
                      json={"config": {"smoother": True}}).json()
    with db.session() as s:
        job_row = s.get(Job, sol["job"]["id"])
        assert job_row is not None and job_row.timeout_s == pytest.approx(0.001)
    t0 = time.monotonic()
    assert tasks.execute(db, settings, sol["job"]["id"]) == JobStatus.failed
    assert time.monotonic() - t0 < 30
    job = _job(client, sol["job"]["id"])
    assert job["status"] == "failed" and job["error"]["code"] == "timeout"
    assert "0.001 s" in job["error"]["message"]
    s = client.get(f"/api/v1/solutions/{sol['id']}").json()
    assert s["status"] == "failed" and s["metrics"] is None
    assert stored_keys(settings, keys.result(sol["id"])) == []
    assert not list(settings.tmp_dir.glob("job-*"))


# --------------------------------------------------------------------------- disk full


class _FullDisk:
    """A file that accepts ``room`` bytes, then fails like a full disk."""

    def __init__(self, path: Path, room: int) -> None:
        self.fh = open(path, "wb")  # noqa: SIM115
        self.room = room

    def write(self, b: bytes) -> int:
        if len(b) > self.room:
            self.fh.write(b[: self.room])
            self.room = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(b)
        return self.fh.write(b)

    def close(self) -> None:
        self.fh.close()


def test_disk_full_while_streaming_upload(client: TestClient, settings: Settings, db: Database,
                                          sim_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    opened: list[Path] = []

    def full(path: Path) -> _FullDisk:
        opened.append(path)
        # the third file fills the disk after 10 kB
        return _FullDisk(path, 10_000 if len(opened) == 3 else 10**9)

    monkeypatch.setattr(ingest, "open_staging_file", full)
    r = client.post("/api/v1/recordings", files=folder_files(sim_dir))
    assert r.status_code == 507, r.text
    err = r.json()["error"]
    assert err["code"] == "insufficient_storage" and "no space left" in err["message"]
    assert len(opened) == 3
    assert _count(db, Recording) == 0 and _count(db, RecordingFile) == 0 and _count(db, Job) == 0
    assert stored_files(settings) == [] and list(settings.tmp_dir.iterdir()) == []
    # the disk has room again: the same upload works
    monkeypatch.undo()
    assert client.post("/api/v1/recordings", files=folder_files(sim_dir)).status_code == 201


def test_disk_full_while_moving_into_the_blob_store(
        client: TestClient, settings: Settings, db: Database, sim_dir: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    real_put = blobs.put
    calls: list[str] = []

    def put(store: Any, src: Path, sha256: str) -> bool:
        calls.append(sha256)
        if len(calls) == 4:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_put(store, src, sha256)

    monkeypatch.setattr(blobs, "put", put)
    r = client.post("/api/v1/recordings", files=folder_files(sim_dir))
    assert r.status_code == 507, r.text
    assert r.json()["error"]["code"] == "insufficient_storage"
    assert len(calls) == 4
    # the three blobs stored before the failure are removed again; no rows
    assert stored_files(settings) == []
    assert _count(db, Recording) == 0 and _count(db, RecordingFile) == 0


def test_other_io_error_is_503(client: TestClient, settings: Settings, sim_dir: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(path: Path) -> Any:
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(ingest, "open_staging_file", broken)
    r = client.post("/api/v1/recordings", files=folder_files(sim_dir))
    assert r.status_code == 503, r.text
    assert r.json()["error"]["code"] == "storage_unavailable"
    assert stored_files(settings) == []


def test_sweep_removes_only_stale_temp(settings: Settings) -> None:
    settings.ensure_dirs()
    old = settings.tmp_dir / "upload-old"
    new = settings.tmp_dir / "upload-new"
    half = settings.results_dir / ".abc.123"
    for d in (old, new, half):
        d.mkdir(parents=True)
        (d / "x").write_bytes(b"1")
    t = time.time() - 7200
    os.utime(old, (t, t))
    os.utime(half, (t, t))
    assert sweep_stale_temp(settings, 3600) == 2
    assert not old.exists() and not half.exists() and new.exists()


# --------------------------------------------------------------------------- real server


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """`python -m backend serve` in its own process group (server + its workers)."""

    def __init__(self, env: dict[str, str], log: Path) -> None:
        self.port = _free_port()
        self.env = {**os.environ, **env, "PORT": str(self.port), "HOST": "127.0.0.1",
                    "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}
        self.log_path = log
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> httpx.Client:
        self._log = open(self.log_path, "ab")  # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, "-m", "backend", "serve"], cwd=REPO,
                                     env=self.env, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        client = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=30)

        def up() -> bool:
            assert self.proc is not None and self.proc.poll() is None, self.log_path.read_text()
            try:
                return client.get("/api/v1/health").status_code == 200
            except httpx.TransportError:
                return False

        _wait(up, 60, "the server to answer", every_s=0.2)
        return client

    def kill_all(self) -> None:
        """SIGKILL the server and its workers (a power cut, the OOM killer)."""
        assert self.proc is not None
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)
        self._log.close()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        if self.proc is not None:
            with contextlib.suppress(ProcessLookupError):  # nothing of the group lives on
                os.killpg(self.proc.pid, signal.SIGKILL)
            self._log.close()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def test_server_killed_and_restarted_recovers_jobs(
        db_url: str, db: Database, tmp_path: Path, sim_dir: Path) -> None:
    env = {"DATABASE_URL": db_url, "DATA_DIR": str(tmp_path / "data"), "JOB_BACKEND": "local",
           "WORKERS": "1", "HEARTBEAT_STALE_S": "4"}
    srv = Server(env, tmp_path / "server.log")
    c = srv.start()
    try:
        rec = c.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
        _wait(lambda: _job(c, rec["job"]["id"])["status"] in FINAL, 120, "the processing")
        # a sweep of 200 configurations runs for seconds (a solve ends too soon to be caught
        # running); one worker: while it runs, the two solves are queued
        sweep = c.post(f"/api/v1/recordings/{rec['id']}/sweeps", json={"sweep": {"grid": {
            "noise.q_position_m": [0.5 + 0.25 * i for i in range(20)],
            "update.every_s": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}}}).json()
        sols = c.post(f"/api/v1/recordings/{rec['id']}/solutions:batch", json={"configs": [
            {"name": f"s{i}", "config": {"smoother": True}} for i in range(2)]}).json()["items"]
        _wait(lambda: _job(c, sweep["job"]["id"])["status"] == "running", 120,
              "the sweep to run")
        assert _job(c, sols[1]["job"]["id"])["status"] == "queued"
        srv.kill_all()
        _wait(lambda: not _group_alive(srv.proc.pid), 20,  # type: ignore[union-attr]
              "the killed processes to be gone", every_s=0.2)
        with db.session() as s:
            row = s.get(Job, sweep["job"]["id"])
            assert row is not None and row.status == JobStatus.running  # left running
        c = srv.start()
        # the interrupted job is failed (stale heartbeat) and retried, the queued ones run
        _wait(lambda: str(_jobs_of(db, sweep["id"])[-1].status) in FINAL
              and len(_jobs_of(db, sweep["id"])) > 1, 240, "the sweep's retry", every_s=0.5)
        for sol in sols:
            _wait(lambda sol=sol: c.get(f"/api/v1/solutions/{sol['id']}").json()["status"]
                  in FINAL, 240, f"solution {sol['name']}", every_s=0.5)
            assert c.get(f"/api/v1/solutions/{sol['id']}").json()["status"] == "succeeded"
        first = _jobs_of(db, sweep["id"])
        assert first[0].status == JobStatus.failed and first[0].error is not None
        assert first[0].error["code"] == "worker_lost"
        assert first[-1].status == JobStatus.succeeded and first[-1].attempt == 2
        for sol in sols:
            assert [j.status for j in _jobs_of(db, sol["id"])] == [JobStatus.succeeded]
        with db.session() as s:
            assert s.scalar(select(func.count()).select_from(Job)
                            .where(Job.status.in_([JobStatus.running, JobStatus.queued]))) == 0
    finally:
        srv.stop()


def test_workers_exit_when_the_server_is_killed(db_url: str, tmp_path: Path) -> None:
    """SIGKILL of the server alone (not its group): its worker processes notice and exit
    instead of living on as orphans that keep claiming jobs."""
    env = {"DATABASE_URL": db_url, "DATA_DIR": str(tmp_path / "data"), "JOB_BACKEND": "local",
           "WORKERS": "2"}
    srv = Server(env, tmp_path / "server.log")
    srv.start()
    assert srv.proc is not None
    try:
        out = subprocess.run(["pgrep", "-g", str(srv.proc.pid)], capture_output=True, text=True)
        pids = {int(p) for p in out.stdout.split()} - {srv.proc.pid}
        assert len(pids) >= 2, out.stdout  # the spawned workers (and a resource tracker)
        srv.proc.send_signal(signal.SIGKILL)
        srv.proc.wait(10)
        _wait(lambda: not _group_alive(srv.proc.pid), 20,  # type: ignore[union-attr]
              "the orphaned workers to exit", every_s=0.2)
    finally:
        srv.stop()


def test_database_unreachable_at_start_is_a_clear_error(tmp_path: Path) -> None:
    port = _free_port()  # closed: nothing listens there
    env = {**os.environ, "DATABASE_URL": f"postgresql+psycopg://u@127.0.0.1:{port}/db",
           "DATA_DIR": str(tmp_path / "data"), "DB_CONNECT_ATTEMPTS": "3",
           "DB_CONNECT_BACKOFF_S": "0.2", "PYTHONPATH": str(REPO), "PORT": str(_free_port())}
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-m", "backend", "serve"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - t0
    assert p.returncode == 3, p.stderr
    err = p.stderr
    assert "Traceback" not in err, err
    assert f"127.0.0.1:{port}" in err and "3 attempts" in err, err
    assert err.count("database not reachable") == 3, err  # one line per attempt, then stop
    assert elapsed < 30


_STAGER = """
import sys, time
from pathlib import Path
from backend.config import Settings
from backend.ingest import new_staging
st = new_staging(Settings(DATA_DIR=Path(sys.argv[1])))
(st.run_dir / "daq.txt").write_bytes(b"0" * (4 << 20))  # 4 MB of an upload in progress
print(st.root, flush=True)
time.sleep(120)
"""


def test_upload_staging_of_killed_servers_removed_at_start(settings: Settings, db: Database,
                                                           tmp_path: Path) -> None:
    """Processes SIGKILLed while receiving uploads leave tmp/upload-* folders; the next start
    removes them (they are minutes old, not 24 h), but not the staging of a live process."""
    from backend.main import create_app

    settings.ensure_dirs()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    killed: list[Path] = []
    for _ in range(8):
        p = subprocess.Popen([sys.executable, "-c", _STAGER, str(settings.DATA_DIR)],
                             cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
        assert p.stdout is not None
        killed.append(Path(p.stdout.readline().strip()))
        p.kill()
        p.wait(10)
    live = subprocess.Popen([sys.executable, "-c", _STAGER, str(settings.DATA_DIR)],
                            cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert live.stdout is not None
        live_root = Path(live.stdout.readline().strip())
        old_style = settings.tmp_dir / "upload-0123456789abcdef"  # made before owner ids
        old_style.mkdir()
        assert all(d.is_dir() for d in killed)
        with TestClient(create_app(settings.model_copy(update={"JOB_BACKEND": "none"}), db)):
            pass
        assert not any(d.exists() for d in killed) and not old_style.exists()
        assert live_root.is_dir() and (live_root / "run" / "daq.txt").stat().st_size == 4 << 20
        # the live process's lock is still held, the dead ones' lock files are gone
        assert len(list((settings.DATA_DIR / "locks").glob("staging-*"))) == 1
    finally:
        live.kill()
        live.wait(10)
    with TestClient(create_app(settings, db)):  # now that one is dead too
        pass
    assert not live_root.exists()
