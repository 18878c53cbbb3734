"""Service benchmarks (prints figures; not a test).

    .venv/bin/python scripts/bench_service.py [--sample DIR]

Starts the real service (`python -m backend serve`, SQLite, local workers) on a free loopback
port with a temporary data folder, then measures
  * upload-to-results time for the shared 12-minute sample (if given or found) and for a
    60-minute simulated recording: upload, processing job, one solution job (1 s updates);
  * the time to serve a decimated series window (max_points=2000) of the 60-minute solution;
  * the API process's peak memory (VmHWM) during a 100 MB upload (streamed: it must stay flat);
  * the service rows of the performance table (``service_rows``, also alone with
    ``--service-rows``): upload -> first solution of a 60-minute recording on a fresh and on a
    warm server against the same chain in one process (ratio, target <= 1.3x); one solve job's
    work against its wait between queued and claimed; upload latency p50 / p95 when 30 clients
    upload at once.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SAMPLE = Path(os.environ.get("FIELD_DATA_DIR",
                          Path(__file__).resolve().parents[1].parent / "shared" / "field-data")) / \
    "samples" / "theresienwiese-1998"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def vm(pid: int, key: str) -> float:
    """VmRSS / VmHWM of a process in MB (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def wait(client: httpx.Client, job_id: str) -> dict:
    while True:
        j = client.get(f"/api/v1/jobs/{job_id}").json()
        if j["status"] in ("succeeded", "failed", "cancelled"):
            return j
        time.sleep(0.2)


def upload_to_results(client: httpx.Client, folder: Path, label: str) -> str:
    files = [("files", (p.name, p.read_bytes())) for p in sorted(folder.iterdir()) if p.is_file()]
    t0 = time.perf_counter()
    rec = client.post("/api/v1/recordings", files=files).raise_for_status().json()
    t_up = time.perf_counter() - t0
    j = wait(client, rec["job"]["id"])
    t_proc = time.perf_counter() - t0
    assert j["status"] == "succeeded", j
    sol = client.post(f"/api/v1/recordings/{rec['id']}/solutions",
                      json={"config": {"update": {"every_s": 1}}}).raise_for_status().json()
    j = wait(client, sol["job"]["id"])
    assert j["status"] == "succeeded", j
    t_all = time.perf_counter() - t0
    print(f"{label:<34s} upload {t_up:6.2f} s   processed {t_proc:6.2f} s   "
          f"solution ready {t_all:6.2f} s")
    return str(sol["id"])


STARTS: list[tuple[float, float]] = []  # (start -> /health 200, start -> /ready 200) per start


def start_server(data: Path, workers: int = 2) -> tuple[subprocess.Popen[bytes], str]:
    """`python -m backend serve` on a free loopback port with a fresh database in ``data``;
    returns once it is ready (GET /ready: its workers and check processes warm)."""
    env = {**os.environ, "DATA_DIR": str(data), "DATABASE_URL": f"sqlite:///{data}/app.db",
           "DEMO": "0", "JOB_BACKEND": "local", "WORKERS": str(workers), "MAX_UPLOAD_MB": "500",
           "OPENBLAS_NUM_THREADS": "1"}
    data.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-m", "backend", "migrate"], env=env, cwd=REPO,
                   check=True, capture_output=True)
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "backend", "serve", "--host", "127.0.0.1",
                             "--port", str(port)], env=env, cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    t0 = time.perf_counter()
    t_health = None
    for _ in range(3000):
        try:
            if t_health is None and httpx.get(f"{base}/api/v1/health",
                                              timeout=2).status_code == 200:
                t_health = time.perf_counter() - t0
            if t_health is not None and httpx.get(f"{base}/api/v1/ready",
                                                  timeout=2).status_code == 200:
                STARTS.append((t_health, time.perf_counter() - t0))
                break
        except httpx.HTTPError:
            pass
        time.sleep(0.05)
    return proc, base


def stop_server(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()
    proc.wait(timeout=30)


def _bundle(folder: Path, note: str) -> list[tuple[str, tuple[str, bytes]]]:
    files = [("files", (p.name, p.read_bytes())) for p in sorted(folder.iterdir())
             if p.is_file() and p.name != "truth_extra.json"]
    # a unique bundle (a note), so that the same recording uploaded again is a new recording
    return [*files, ("files", ("notes.txt", note.encode()))]


def _seconds(job: dict, a: str, b: str) -> float:
    from datetime import datetime

    return (datetime.fromisoformat(job[b]) - datetime.fromisoformat(job[a])).total_seconds()


def first_solution(base: str, folder: Path, note: str) -> tuple[float, dict]:
    """Upload -> processed -> one solve (paper LKF, 1 s updates) done; the solve job's row."""
    with httpx.Client(base_url=base, timeout=600) as client:
        t0 = time.perf_counter()
        rec = client.post("/api/v1/recordings", files=_bundle(folder, note)).raise_for_status()
        wait(client, rec.json()["job"]["id"])
        sol = client.post(f"/api/v1/recordings/{rec.json()['id']}/solutions",
                          json={"config": {"update": {"every_s": 1}}}).raise_for_status().json()
        job = wait(client, sol["job"]["id"])
        dt = time.perf_counter() - t0
    assert job["status"] == "succeeded", job
    return dt, job


def in_process_chain(folder: Path) -> float:
    """The same work in this process: read, preprocess, solve (1 s updates), write the tables."""
    from backend.results import write_tables
    from fusion.pipeline import (
        load_recording,
        load_truth,
        parse_config,
        preprocess,
        solve,
        trajectory_columns,
    )

    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        rec = load_recording(folder)
        truth = load_truth(folder / "truth.csv") if (folder / "truth.csv").exists() else None
        pre = preprocess(rec)
        sol = solve(pre, parse_config({"update": {"every_s": 1}}), truth=truth)
        tables = {"series": sol.series, "gps": sol.gps, "innovations": sol.innovations,
                  **{f"trajectory_{w}": trajectory_columns(sol, which=w)
                     for w in ("fused", "ins")}}
        write_tables(Path(out) / "sol", tables)
        return time.perf_counter() - t0


def upload_burst(base: str, folder: Path, n_clients: int) -> list[float]:
    """``n_clients`` clients upload (distinct bundles of one recording) at the same moment."""
    import threading

    bundles = [_bundle(folder, f"burst {i} {time.time_ns()}") for i in range(n_clients)]
    go = threading.Barrier(n_clients)
    lat: list[float] = [float("nan")] * n_clients

    def client(i: int) -> None:
        with httpx.Client(base_url=base, timeout=900) as c:
            go.wait()
            t0 = time.perf_counter()
            c.post("/api/v1/recordings", files=bundles[i]).raise_for_status()
            lat[i] = time.perf_counter() - t0

    threads = [threading.Thread(target=client, args=(i,)) for i in range(n_clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return lat


def service_rows(tmp: Path, n_runs: int = 3, n_clients: int = 30) -> None:
    """The service rows of the performance table (see the module docstring)."""
    from fusion.simulate import SimParams, simulate_run

    run60 = tmp / "rows60"
    simulate_run(run60, dataclasses.replace(SimParams(), seed=4, duration_s=3600.0,
                                            encoding="float32"))
    small = tmp / "rows5"
    simulate_run(small, dataclasses.replace(SimParams(), seed=9, duration_s=300.0,
                                            rest0_s=150.0, rest1_s=20.0))
    in_process_chain(run60)  # warm-up: imports, numba cache loaded
    chain, fresh, warm, waits, works = [], [], [], [], []
    for i in range(n_runs):  # interleaved: chain, fresh server, warm server
        chain.append(in_process_chain(run60))
        proc, base = start_server(tmp / f"rows-data-{i}")
        try:
            dt, job = first_solution(base, run60, f"fresh {i}")
            fresh.append(dt)
            dt, job = first_solution(base, run60, f"warm {i}")
            warm.append(dt)
            waits.append(_seconds(job, "created_at", "started_at"))
            works.append(_seconds(job, "started_at", "finished_at"))
        finally:
            stop_server(proc)
    med = statistics.median
    print(f"\nservice rows (60-min simulated recording, 1 s updates; medians of {n_runs})")
    print(f"  {'in-process chain (read..write)':<44s} {med(chain):6.2f} s")
    for label, v in (("upload -> first solution, fresh server", fresh),
                     ("upload -> first solution, warm server", warm)):
        r = med(v) / med(chain)
        print(f"  {label:<44s} {med(v):6.2f} s  {r:4.2f}x the chain (target <= 1.3x: "
              f"{'ok' if r <= 1.3 else f'missed by {r - 1.3:.2f}x'})")
    print(f"  {'server start -> /health 200 / -> /ready 200':<44s} "
          f"{med([h for h, _ in STARTS]):6.2f} s / {med([r for _, r in STARTS]):.2f} s "
          "(the fresh-server row uploads at ready: workers and check processes warm)")
    print(f"  {'one solve job: work / wait (queued->claimed)':<44s} {med(works):6.2f} s / "
          f"{1000 * med(waits):.0f} ms (max wait {1000 * max(waits):.0f} ms)")
    proc, base = start_server(tmp / "rows-burst")
    try:
        lat = upload_burst(base, small, n_clients)
    finally:
        stop_server(proc)
    q = statistics.quantiles(lat, n=20)
    print(f"  {f'upload, {n_clients} clients at once (5-min run)':<44s} p50 "
          f"{med(lat):5.1f} s  p95 {q[18]:5.1f} s  max {max(lat):5.1f} s")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sample", type=Path, default=DEFAULT_SAMPLE)
    ap.add_argument("--service-rows", action="store_true",
                    help="only the service rows of the performance table")
    ap.add_argument("--runs", type=int, default=3, help="repetitions of the service rows")
    args = ap.parse_args()
    if args.service_rows:
        with tempfile.TemporaryDirectory() as tmp:
            service_rows(Path(tmp), args.runs)
        return
    from fusion.simulate import SimParams, simulate_run

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        env = {**os.environ, "DATA_DIR": str(data), "DATABASE_URL": f"sqlite:///{data}/app.db",
               "DEMO": "0", "JOB_BACKEND": "local", "WORKERS": "2", "MAX_UPLOAD_MB": "500",
               "OPENBLAS_NUM_THREADS": "1"}
        data.mkdir()
        subprocess.run([sys.executable, "-m", "backend", "migrate"], env=env, cwd=REPO,
                       check=True, capture_output=True)
        port = free_port()
        proc = subprocess.Popen([sys.executable, "-m", "backend", "serve", "--host",
                                 "127.0.0.1", "--port", str(port)], env=env, cwd=REPO,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        base = f"http://127.0.0.1:{port}"
        try:
            with httpx.Client(base_url=base, timeout=600) as client:
                for _ in range(200):
                    try:
                        if client.get("/api/v1/health").status_code == 200:
                            break
                    except httpx.HTTPError:
                        time.sleep(0.2)
                if args.sample.exists():
                    upload_to_results(client, args.sample, "12-minute sample")
                run60 = Path(tmp) / "run60"
                simulate_run(run60, dataclasses.replace(SimParams(), seed=4, duration_s=3600.0,
                                                        encoding="float32"))
                sid = upload_to_results(client, run60, "60-minute simulated (float32)")
                t = []
                full = client.get(f"/api/v1/solutions/{sid}/series",
                                  params={"max_points": 10, "fields": "sd_north_m"}).json()
                t_mid = float(full["t_gps_s"][len(full["t_gps_s"]) // 2])
                for i in range(20):
                    t0 = time.perf_counter()
                    params: dict[str, str | int] = {
                        "max_points": 2000, "fields": "fused_north_m,fused_east_m,sd_north_m"}
                    if i % 2:  # every other request: a 10-minute window
                        params["t0"], params["t1"] = t_mid, t_mid + 600
                    r = client.get(f"/api/v1/solutions/{sid}/series", params=params)
                    r.raise_for_status()
                    t.append(time.perf_counter() - t0)
                print(f"{'decimated series (2000 points)':<34s} median "
                      f"{1000 * statistics.median(t):.1f} ms, max {1000 * max(t):.1f} ms")
                # 100 MB upload: a valid small run plus a 100 MB attachment, streamed
                big = Path(tmp) / "big.bin"
                with big.open("wb") as fh:
                    for _ in range(100):
                        fh.write(os.urandom(1 << 20))
                rss0, hwm0 = vm(proc.pid, "VmRSS"), vm(proc.pid, "VmHWM")
                small = Path(tmp) / "small"
                simulate_run(small, dataclasses.replace(SimParams(), seed=9, duration_s=300.0,
                                                        rest0_s=150.0, encoding="float32"))
                with big.open("rb") as fh:
                    files = [("files", (p.name, p.read_bytes())) for p in sorted(small.iterdir())]
                    files.append(("files", ("attachment.bin", fh)))
                    t0 = time.perf_counter()
                    client.post("/api/v1/recordings", files=files).raise_for_status()
                    dt = time.perf_counter() - t0
                print(f"{'100 MB upload':<34s} {dt:.2f} s; API RSS {rss0:.0f} MB before, peak "
                      f"{vm(proc.pid, 'VmHWM'):.0f} MB (peak before: {hwm0:.0f} MB)")
        finally:
            proc.terminate()
            proc.wait(timeout=30)
        service_rows(Path(tmp), args.runs)


if __name__ == "__main__":
    main()
