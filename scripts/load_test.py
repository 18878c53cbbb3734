"""Bounded load test of the real server on loopback: N concurrent clients upload simulated
recordings, start solutions and poll, for a fixed time; then every recording is downloaded
again and compared (sha256) with what was uploaded, and every started solution must finish.

    .venv/bin/python scripts/load_test.py                      # SQLite in a temp DATA_DIR
    .venv/bin/python scripts/load_test.py --database-url postgresql+psycopg://postgres@127.0.0.1:5432/test

The server is started the user's way (`python -m backend serve`) on a free 127.0.0.1 port, with
its own local workers; with PostgreSQL the script works in a schema of its own and drops it.
Only loopback traffic, bounded in time and count; the script stops the server it started.
Exit status 0 when nothing was lost or corrupted and every started solution succeeded.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Stats:
    lock: threading.Lock = field(default_factory=threading.Lock)
    latency_s: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    unexpected: list[str] = field(default_factory=list)
    uploads: dict[str, dict[str, str]] = field(default_factory=dict)  # rec id -> name -> sha
    solutions: list[str] = field(default_factory=list)

    def record(self, kind: str, dt: float) -> None:
        with self.lock:
            self.latency_s[kind].append(dt)


def simulate_bases(out: Path, n: int, duration_s: float) -> list[dict[str, bytes]]:
    """n simulated run folders (seeded), as {name: bytes}."""
    from fusion.simulate import SimParams, simulate_run

    bases = []
    for i in range(n):
        d = out / f"sim{i}"
        simulate_run(d, SimParams(seed=100 + i, duration_s=duration_s, rest0_s=150.0,
                                  rest1_s=20.0))
        bases.append({p.name: p.read_bytes() for p in sorted(d.iterdir())
                      if p.is_file() and p.name != "truth_extra.json"})
    return bases


class Client(threading.Thread):
    def __init__(self, k: int, base_url: str, bases: list[dict[str, bytes]], stats: Stats,
                 deadline: float, budget: dict[str, int], budget_lock: threading.Lock) -> None:
        super().__init__(daemon=True, name=f"client-{k}")
        self.k = k
        self.http = httpx.Client(base_url=base_url, timeout=300)
        self.bases, self.stats, self.deadline = bases, stats, deadline
        self.budget, self.budget_lock = budget, budget_lock
        self.rng = random.Random(1000 + k)
        self.my_recs: list[str] = []
        self.my_sols: list[str] = []
        self.n_uploads = 0

    def take(self, what: str) -> bool:
        """Uploads and solutions are paced evenly over the run: at time t at most
        t / duration of the budget may have started (no burst at the start)."""
        with self.budget_lock:
            total = self.budget[f"{what}_total"]
            frac = 1.0 - max(0.0, self.deadline - time.monotonic()) / self.budget["duration_s"]
            started = total - self.budget[what]
            if self.budget[what] <= 0 or started >= max(1, round(frac * total)):
                return False
            self.budget[what] -= 1
            return True

    def call(self, kind: str, method: str, url: str, ok: tuple[int, ...],
             **kw: object) -> httpx.Response | None:
        t0 = time.perf_counter()
        try:
            r = self.http.request(method, url, **kw)  # type: ignore[arg-type]
        except httpx.HTTPError as exc:
            with self.stats.lock:
                self.stats.unexpected.append(f"{kind} {url}: {type(exc).__name__} {exc}")
            return None
        self.stats.record(kind, time.perf_counter() - t0)
        if r.status_code not in ok:
            with self.stats.lock:
                self.stats.unexpected.append(f"{kind} {url}: {r.status_code} {r.text[:200]}")
        return r

    def upload(self) -> None:
        base = self.rng.choice(self.bases)
        files = dict(base)
        # a unique bundle (a field note), so that every upload is a new recording
        files["notes.txt"] = f"client {self.k} upload {self.n_uploads} {uuid.uuid4()}".encode()
        self.n_uploads += 1
        r = self.call("upload", "POST", "/api/v1/recordings", (201,),
                      files=[("files", (n, b)) for n, b in files.items()],
                      data={"name": f"load c{self.k} #{self.n_uploads}", "tags": "load"})
        if r is not None and r.status_code == 201:
            rid = r.json()["id"]
            self.my_recs.append(rid)
            with self.stats.lock:
                self.stats.uploads[rid] = {n: hashlib.sha256(b).hexdigest()
                                           for n, b in files.items()}

    def solve(self) -> None:
        rid = self.rng.choice(self.my_recs)
        every = self.rng.choice([1, 2, 5])
        r = self.call("solve", "POST", f"/api/v1/recordings/{rid}/solutions", (202,),
                      json={"name": f"every {every} s", "config": {"update": {"every_s": every}}})
        if r is not None and r.status_code == 202:
            sid = r.json()["id"]
            self.my_sols.append(sid)
            with self.stats.lock:
                self.stats.solutions.append(sid)

    def poll(self) -> None:
        choice = self.rng.random()
        if self.my_sols and choice < 0.35:
            sid = self.rng.choice(self.my_sols)
            r = self.call("get_solution", "GET", f"/api/v1/solutions/{sid}", (200,))
            if r is not None and r.status_code == 200 and r.json()["status"] == "succeeded":
                self.call("series", "GET", f"/api/v1/solutions/{sid}/series?max_points=500",
                          (200,))
        elif self.my_recs and choice < 0.7:
            rid = self.rng.choice(self.my_recs)
            self.call("get_recording", "GET", f"/api/v1/recordings/{rid}", (200,))
        else:
            self.call("list", "GET", "/api/v1/recordings?limit=20&tag=load", (200,))

    def run(self) -> None:
        try:
            while time.monotonic() < self.deadline:
                x = self.rng.random()
                if x < 0.08 and self.take("uploads"):
                    self.upload()
                elif x < 0.14 and self.my_recs and self.take("solutions"):
                    self.solve()
                else:
                    self.poll()
                time.sleep(self.rng.uniform(0.05, 0.3))  # think time
        finally:
            self.http.close()


def pct(v: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(v), q)) * 1e3 if v else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--duration-s", type=float, default=90.0)
    ap.add_argument("--max-uploads", type=int, default=40)
    ap.add_argument("--max-solutions", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sim-duration-s", type=float, default=300.0)
    ap.add_argument("--finish-timeout-s", type=float, default=900.0,
                    help="how long to wait for the started solutions after the load phase")
    ap.add_argument("--database-url", help="PostgreSQL URL (default: SQLite in the temp dir)")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="fieldrun-load-"))
    pg_schema = None
    if args.database_url and args.database_url.startswith("postgresql"):
        import sqlalchemy as sa

        pg_schema = f"load_{uuid.uuid4().hex[:10]}"
        eng = sa.create_engine(args.database_url, isolation_level="AUTOCOMMIT")
        with eng.connect() as c:
            c.execute(sa.text(f'CREATE SCHEMA "{pg_schema}"'))
        sep = "&" if "?" in args.database_url else "?"
        db_url = f"{args.database_url}{sep}options=-csearch_path%3D{pg_schema}"
    else:
        db_url = args.database_url or f"sqlite:///{tmp / 'app.db'}"
    port = free_port()
    env = {**os.environ, "DATABASE_URL": db_url, "DATA_DIR": str(tmp / "data"),
           "JOB_BACKEND": "local", "WORKERS": str(args.workers), "OPENBLAS_NUM_THREADS": "1",
           "PYTHONPATH": str(REPO), "MAX_UPLOAD_MB": "50"}
    print(f"database: {'PostgreSQL schema ' + pg_schema if pg_schema else 'SQLite'}; "
          f"{args.clients} clients for {args.duration_s:g} s; {args.workers} workers",
          flush=True)
    subprocess.run([sys.executable, "-m", "backend", "migrate"], cwd=REPO, env=env, check=True,
                   capture_output=True)
    print("simulating 3 base recordings ...", flush=True)
    bases = simulate_bases(tmp / "sims", 3, args.sim_duration_s)
    log = open(tmp / "server.log", "wb")  # noqa: SIM115
    server = subprocess.Popen([sys.executable, "-m", "backend", "serve", "--port", str(port)],
                              cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
                              start_new_session=True)
    base_url = f"http://127.0.0.1:{port}"
    code = 1
    try:
        http = httpx.Client(base_url=base_url, timeout=60)
        t_end = time.monotonic() + 60
        while True:
            try:
                if http.get("/api/v1/health").status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > t_end or server.poll() is not None:
                raise SystemExit("server did not start: " + (tmp / "server.log").read_text())
            time.sleep(0.2)
        stats = Stats()
        budget = {"uploads": args.max_uploads, "solutions": args.max_solutions,
                  "uploads_total": args.max_uploads, "solutions_total": args.max_solutions,
                  "duration_s": int(args.duration_s)}
        lock = threading.Lock()
        t0 = time.monotonic()
        deadline = t0 + args.duration_s
        clients = [Client(k, base_url, bases, stats, deadline, budget, lock)
                   for k in range(args.clients)]
        for cl in clients:
            cl.start()
        for cl in clients:
            cl.join(args.duration_s + 300)
        load_s = time.monotonic() - t0
        n_req = sum(len(v) for v in stats.latency_s.values())
        print(f"\nload phase: {n_req} requests in {load_s:.1f} s = {n_req / load_s:.1f} req/s "
              f"held by {args.clients} clients")
        print(f"{'kind':<15}{'n':>7}{'p50 ms':>10}{'p95 ms':>10}{'p99 ms':>10}{'max ms':>10}")
        all_lat: list[float] = []
        for kind in sorted(stats.latency_s):
            v = stats.latency_s[kind]
            all_lat += v
            print(f"{kind:<15}{len(v):>7}{pct(v, 50):>10.1f}{pct(v, 95):>10.1f}"
                  f"{pct(v, 99):>10.1f}{max(v) * 1e3:>10.1f}")
        print(f"{'all':<15}{len(all_lat):>7}{pct(all_lat, 50):>10.1f}{pct(all_lat, 95):>10.1f}"
              f"{pct(all_lat, 99):>10.1f}{max(all_lat) * 1e3:>10.1f}")
        print(f"unexpected responses / transport errors: {len(stats.unexpected)}")
        for u in stats.unexpected[:10]:
            print("  ", u)

        # ---- wait for every started solution, then verify everything
        t1 = time.monotonic()
        pending = set(stats.solutions)
        pending_recs = set(stats.uploads)
        final: dict[str, str] = {}
        while (pending or pending_recs) and time.monotonic() - t1 < args.finish_timeout_s:
            for sid in list(pending):
                st = http.get(f"/api/v1/solutions/{sid}").json()["status"]
                if st in ("succeeded", "failed", "cancelled"):
                    final[sid] = st
                    pending.discard(sid)
            for rid in list(pending_recs):
                if http.get(f"/api/v1/recordings/{rid}").json()["status"] in ("ready", "failed"):
                    pending_recs.discard(rid)
            time.sleep(1.0)
        drain_s = time.monotonic() - t1
        lost_files, corrupt, missing_recs = 0, 0, 0
        listed = http.get("/api/v1/recordings?limit=500&tag=load").json()
        orphans = [r["id"] for r in listed["items"] if r["id"] not in stats.uploads]
        listed_ids = {r["id"] for r in listed["items"]}
        for rid, shas in stats.uploads.items():
            if rid not in listed_ids:
                missing_recs += 1
            for name, sha in shas.items():
                r = http.get(f"/api/v1/recordings/{rid}/files/{name}")
                if r.status_code != 200:
                    lost_files += 1
                elif hashlib.sha256(r.content).hexdigest() != sha:
                    corrupt += 1
        rec_status: dict[str, int] = defaultdict(int)
        for rid in stats.uploads:
            rec_status[http.get(f"/api/v1/recordings/{rid}").json()["status"]] += 1
        bad_results = 0
        for sid, st in final.items():
            if st == "succeeded":
                r = http.get(f"/api/v1/solutions/{sid}/series?max_points=100")
                if r.status_code != 200 or not r.json()["t_gps_s"]:
                    bad_results += 1
        n_succeeded = sum(1 for s in final.values() if s == "succeeded")
        n_files = sum(len(v) for v in stats.uploads.values())
        print(f"\nuploads: {len(stats.uploads)} recordings, {n_files} files; "
              f"listed {len(listed_ids)} (total {listed['total']}); missing {missing_recs}; "
              f"files lost {lost_files}, corrupted (sha256) {corrupt}; stored although the "
              f"client gave up waiting: {len(orphans)}")
        print(f"recording status: {dict(rec_status)}")
        print(f"solutions: {len(stats.solutions)} started, {n_succeeded} succeeded, "
              f"{len(final) - n_succeeded} failed/cancelled, {len(pending)} unfinished after "
              f"{drain_s:.0f} s of draining; {bad_results} succeeded without readable results")
        ok = (missing_recs == lost_files == corrupt == bad_results == 0 and not pending
              and rec_status.get("ready", 0) == len(stats.uploads)
              and n_succeeded == len(stats.solutions) and listed["total"] == len(stats.uploads)
              and not stats.unexpected)
        print("RESULT:", "nothing lost or corrupted, every started solution finished"
              if ok else "PROBLEMS FOUND (see above)")
        code = 0 if ok else 1
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(10)
        log.close()
        if pg_schema:
            import sqlalchemy as sa

            eng = sa.create_engine(args.database_url, isolation_level="AUTOCOMMIT")
            with eng.connect() as c:
                c.execute(sa.text(f'DROP SCHEMA IF EXISTS "{pg_schema}" CASCADE'))
        if code == 0:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            print(f"kept {tmp} (server.log) for inspection")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
