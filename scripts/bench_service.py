"""Service benchmarks (prints figures; not a test).

    .venv/bin/python scripts/bench_service.py [--sample DIR]

Starts the real service (`python -m backend serve`, SQLite, local workers) on a free loopback
port with a temporary data folder, then measures
  * upload-to-results time for the shared 12-minute sample (if given or found) and for a
    60-minute simulated recording: upload, processing job, one solution job (1 s updates);
  * the time to serve a decimated series window (max_points=2000) of the 60-minute solution;
  * the API process's peak memory (VmHWM) during a 100 MB upload (streamed: it must stay flat).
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sample", type=Path, default=DEFAULT_SAMPLE)
    args = ap.parse_args()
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


if __name__ == "__main__":
    main()
