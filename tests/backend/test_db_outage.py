"""The database stops while the service runs: every endpoint answers 503 `database_unavailable`
with `Retry-After` (uploads are read to their end first, then refused, nothing stored), /health
names the database, and everything works again once it is back.

Against a private PostgreSQL cluster this module starts itself (initdb + pg_ctl into a temp
folder, on a free loopback port), never the machine's server. Skipped when the PostgreSQL
server binaries (initdb, pg_ctl) are not installed.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import sqlalchemy as sa
from backend_testutil import folder_files, stored_files
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database, upgrade_to_head
from backend.jobs.tasks import execute
from backend.main import create_app

REPO = Path(__file__).resolve().parents[2]
API = "/api/v1"
# operations that never touch the database
NO_DATABASE = {("get", f"{API}/info"), ("get", f"{API}/config/defaults"),
               ("get", f"{API}/formats"), ("get", f"{API}/ready")}


def _pg_bin() -> Path | None:
    """The directory of initdb/pg_ctl: PG_BIN_DIR, the PATH, or Debian's versioned folders."""
    if d := os.environ.get("PG_BIN_DIR"):
        return Path(d)
    if found := shutil.which("pg_ctl"):
        return Path(found).parent
    dirs = sorted(glob.glob("/usr/lib/postgresql/*/bin"),
                  key=lambda p: int(Path(p).parent.name) if Path(p).parent.name.isdigit() else 0)
    for d in reversed(dirs):
        if (Path(d) / "initdb").exists() and (Path(d) / "pg_ctl").exists():
            return Path(d)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class PrivateCluster:
    """A throw-away PostgreSQL cluster in a temp folder, listening on 127.0.0.1:<free port>.
    As root the server runs as the `postgres` system user (initdb refuses root)."""

    def __init__(self, bindir: Path) -> None:
        self.bin = bindir
        self.root = Path(tempfile.mkdtemp(prefix="fieldrun-pg-"))
        self.data = self.root / "data"
        self.log = self.root / "server.log"
        self.port = _free_port()
        self.prefix: list[str] = []
        if os.geteuid() == 0:
            pw = pwd.getpwnam("postgres")
            os.chown(self.root, pw.pw_uid, pw.pw_gid)
            self.prefix = ["runuser", "-u", "postgres", "--"]

    def _run(self, *args: str) -> None:
        out = subprocess.run([*self.prefix, *args], capture_output=True, text=True, timeout=120)
        if out.returncode != 0:
            log = self.log.read_text() if self.log.exists() else ""
            raise RuntimeError(f"{' '.join(args)}: {out.stdout}{out.stderr}{log}")

    def init(self) -> None:
        self._run(str(self.bin / "initdb"), "-D", str(self.data), "-U", "postgres",
                  "--auth=trust", "-E", "UTF8", "--no-sync", "--no-instructions")

    def start(self) -> None:
        opts = (f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off "
                "-c max_connections=40")
        self._run(str(self.bin / "pg_ctl"), "-D", str(self.data), "-l", str(self.log),
                  "-o", opts, "-w", "-t", "60", "start")

    def stop(self) -> None:
        self._run(str(self.bin / "pg_ctl"), "-D", str(self.data), "-m", "fast", "-w",
                  "-t", "60", "stop")

    def running(self) -> bool:
        out = subprocess.run([*self.prefix, str(self.bin / "pg_ctl"), "-D", str(self.data),
                              "status"], capture_output=True, timeout=30)
        return out.returncode == 0

    def url(self, database: str = "postgres") -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{database}"

    def new_database(self, name: str) -> str:
        eng = sa.create_engine(self.url(), isolation_level="AUTOCOMMIT")
        with eng.connect() as c:
            c.execute(sa.text(f'CREATE DATABASE "{name}"'))
        eng.dispose()
        return self.url(name)

    def remove(self) -> None:
        with contextlib.suppress(RuntimeError, subprocess.TimeoutExpired):
            if self.running():
                self.stop()
        shutil.rmtree(self.root, ignore_errors=True)


@pytest.fixture(scope="module")
def cluster() -> Iterator[PrivateCluster]:
    bindir = _pg_bin()
    if bindir is None:
        pytest.skip("PostgreSQL server binaries (initdb, pg_ctl) not found (PATH, PG_BIN_DIR, "
                    "/usr/lib/postgresql/*/bin): database outage tests skipped")
    c = PrivateCluster(bindir)
    try:
        c.init()
        c.start()
        yield c
    finally:
        c.remove()


@contextlib.contextmanager
def database_stopped(cluster: PrivateCluster) -> Iterator[None]:
    cluster.stop()
    try:
        yield
    finally:
        cluster.start()


def _assert_503(r: httpx.Response, what: str) -> None:
    assert r.status_code == 503, f"{what}: {r.status_code} {r.text[:300]}"
    err = r.json()["error"]
    assert err["code"] == "database_unavailable", (what, err)
    assert "database" in err["message"] and err["details"][0]["field"] == "database", what
    assert int(r.headers["Retry-After"]) > 0, what


def _wait(pred: Any, timeout_s: float, what: str) -> Any:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if v := pred():
            return v
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def test_database_down_in_process_reads_writes_and_upload_are_503(
        cluster: PrivateCluster, tmp_path: Path, sim_dir: Path) -> None:
    """Local mode (no credential lookups): the store layer's failures become 503."""
    url = cluster.new_database("local_mode")
    upgrade_to_head(url)
    settings = Settings(DATABASE_URL=url, DATA_DIR=tmp_path / "data", JOB_BACKEND="none",
                        WORKERS=0, FRONTEND_DIST=tmp_path / "none")
    db = Database(url)
    with TestClient(create_app(settings, db)) as c:
        rec = c.post(f"{API}/recordings", files=folder_files(sim_dir)).json()
        assert execute(db, settings, rec["job"]["id"]) == "succeeded"
        rid = rec["id"]
        blobs_before = sorted(p.name for p in stored_files(settings))
        other = [("files", (p.name, p.read_bytes() + (b"\n" if p.suffix == ".txt" else b"")))
                 for p in sorted(sim_dir.iterdir()) if p.is_file()]
        t0 = time.monotonic()
        with database_stopped(cluster):
            stopped_s = time.monotonic() - t0
            calls = [("GET", f"{API}/health", None), ("GET", f"{API}/recordings", None),
                     ("GET", f"{API}/recordings/{rid}", None),
                     ("GET", f"{API}/recordings/{rid}/series/imu", None),
                     ("GET", f"{API}/solutions", None), ("GET", f"{API}/jobs", None),
                     ("POST", f"{API}/recordings/{rid}/solutions", {}),
                     ("PATCH", f"{API}/recordings/{rid}", {"name": "x"})]
            for method, path, body in calls:
                _assert_503(c.request(method, path, json=body), f"{method} {path}")
            r = c.post(f"{API}/recordings", files=other)  # staged and checked, then refused
            _assert_503(r, "upload")
            assert sorted(p.name for p in stored_files(settings)) == blobs_before  # nothing new
            assert c.get(f"{API}/info").status_code == 200
        # back: everything works, the refused upload can be sent again
        assert c.get(f"{API}/health").json() == {"status": "ok", "database": "ok"}
        assert c.get(f"{API}/recordings/{rid}").status_code == 200
        assert c.post(f"{API}/recordings", files=other).status_code == 201
    db.dispose()
    print(f"private cluster stopped in {stopped_s:.1f} s")


class Server:
    """`python -m backend serve` (its own process group)."""

    def __init__(self, env: dict[str, str], log: Path) -> None:
        self.port = _free_port()
        self.env = {**os.environ, **env, "PORT": str(self.port), "HOST": "127.0.0.1",
                    "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}
        self.log_path = log
        self._log = open(log, "ab")  # noqa: SIM115
        self.proc = subprocess.Popen([sys.executable, "-m", "backend", "serve"], cwd=REPO,
                                     env=self.env, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.client = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=60)

        def up() -> bool:
            assert self.proc.poll() is None, self.log_path.read_text()
            try:
                return self.client.get(f"{API}/health").status_code == 200
            except httpx.TransportError:
                return False

        _wait(up, 90, "the server to answer")

    def stop(self) -> None:
        self.client.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._log.close()


def _fill(path: str, ids: dict[str, str]) -> str:
    out = path
    while "{" in out:
        a, b = out.index("{"), out.index("}")
        out = out[:a] + ids.get(out[a + 1:b], "x") + out[b + 1:]
    return out


def test_database_down_every_operation_is_503_on_a_real_server(
        cluster: PrivateCluster, tmp_path: Path, sim_dir: Path) -> None:
    """AUTH_MODE=accounts, a real uvicorn server: PostgreSQL stopped -> every operation of the
    OpenAPI document 503 with Retry-After (the upload's body read first, so the client gets
    the answer, not a reset), the job reaper keeps running; restarted -> all works again."""
    url = cluster.new_database("accounts_mode")
    upgrade_to_head(url)
    admin = ("admin@example.org", "admin-password-1")
    env = {"DATABASE_URL": url, "DATA_DIR": str(tmp_path / "data"), "JOB_BACKEND": "local",
           "WORKERS": "0", "AUTH_MODE": "accounts", "ADMIN_EMAIL": admin[0],
           "ADMIN_PASSWORD": admin[1], "SECRET_KEY": "k9" + os.urandom(24).hex(),
           "HEARTBEAT_STALE_S": "2", "UPLOAD_PREPROCESS_CHECK": "false"}
    srv = Server(env, tmp_path / "server.log")
    try:
        c = srv.client
        r = c.post(f"{API}/auth/login", json={"email": admin[0], "password": admin[1]})
        assert r.status_code == 200, r.text
        tok = c.post(f"{API}/auth/tokens", json={"name": "t"},
                     headers={"X-CSRF-Token": r.json()["csrf_token"]}).json()["token"]
        c.cookies.clear()
        h = {"Authorization": f"Bearer {tok}"}
        rec = c.post(f"{API}/recordings", files=folder_files(sim_dir), headers=h).json()
        ids = {"rec_id": rec["id"], "recording_id": rec["id"], "job_id": rec["job"]["id"]}
        doc = c.get(f"{API}/openapi.json").json()
        ops = [(m, p) for p, item in doc["paths"].items() for m in item
               if m in ("get", "post", "patch", "put", "delete")]
        big = [("files", ("run.json", (sim_dir / "run.json").read_bytes())),
               ("files", ("daq.txt", os.urandom(8 << 20)))]  # 8 MB the server must read
        with database_stopped(cluster):
            answered: dict[int, int] = {}
            for method, path in ops:
                kw: dict[str, Any] = {}
                if method in ("post", "patch", "put"):
                    kw["json"] = {}
                if path == f"{API}/recordings" and method == "post":
                    kw = {"files": folder_files(sim_dir)}
                if path == f"{API}/auth/login":  # public: its body is validated first
                    kw = {"json": {"email": admin[0], "password": admin[1]}}
                if path == f"{API}/auth/password-reset":  # public too
                    kw = {"json": {"token": "x" * 43, "new_password": "amber falcon 42 meadows"}}
                r = c.request(method.upper(), _fill(path, ids), headers=h, **kw)
                answered[r.status_code] = answered.get(r.status_code, 0) + 1
                if (method, path) in NO_DATABASE:
                    assert r.status_code == 200, (path, r.text)
                else:
                    _assert_503(r, f"{method} {path}")
            t0 = time.monotonic()
            r = c.post(f"{API}/recordings", files=big, headers=h)  # answered, not reset
            upload_s = time.monotonic() - t0
            _assert_503(r, "8 MB upload")
            assert r.headers.get("connection") != "close"  # the body was read, keep-alive
            _assert_503(c.get(f"{API}/health", headers={"X-Share-Token": "stale"}), "health")
            assert srv.proc.poll() is None
        _wait(lambda: c.get(f"{API}/health").status_code == 200, 30, "recovery")
        assert c.get(f"{API}/recordings", headers=h).json()["total"] == 1
        assert c.post(f"{API}/auth/login",
                      json={"email": admin[0], "password": admin[1]}).status_code == 200
        assert not list((tmp_path / "data" / "tmp").glob("upload-*"))
        log = srv.log_path.read_text()
        assert "database unavailable during" in log and "unhandled error" not in log
        print(f"{len(ops)} operations with the database down: {answered}; "
              f"8 MB upload refused in {upload_s:.2f} s")
    finally:
        srv.stop()
