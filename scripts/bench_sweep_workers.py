"""Benchmark a sweep split over workers: 64 configurations over the 60-minute simulated
recording with 1 worker and with 2 workers (chunks of SWEEP_CHUNK_RUNS configurations).

Usage: .venv/bin/python scripts/bench_sweep_workers.py [--n 64] [--rounds 2] [--chunk 8]

One API process (no embedded workers) and ``python -m backend worker`` processes on one
database and data folder. Each round starts the workers fresh (timed from when every worker is
ready: imports and kernel loading excluded), runs the same seeded random sweep through the API
once to warm them (each worker keeps the prepared recording) and then times it from submission
to the stored result; the rounds alternate 1 and 2 workers.
Prints the median times and their ratio (target <= 0.6); asserts nothing.
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import httpx  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SPACE = {
    "noise.q_position_m": {"log_uniform": [0.001, 10]},
    "noise.q_velocity_m_s": {"log_uniform": [0.001, 5]},
    "noise.q_heading_rad": {"log_uniform": [1e-5, 0.05]},
    "noise.r_position_m": {"log_uniform": [0.005, 0.5]},
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_final(client: httpx.Client, path: str, timeout_s: float = 3600) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(path).raise_for_status().json()
        status = doc.get("status")
        if status in ("ready", "succeeded", "failed", "cancelled"):
            return doc
        time.sleep(0.1)
    raise TimeoutError(path)


def start_workers(n: int, env: dict[str, str], logs: Path) -> list[subprocess.Popen[bytes]]:
    procs = []
    for i in range(n):
        log = logs / f"worker-{time.monotonic_ns()}-{i}.log"
        procs.append(subprocess.Popen([sys.executable, "-m", "backend", "worker"], env=env,
                                      cwd=REPO, stdout=log.open("wb"), stderr=subprocess.STDOUT,
                                      start_new_session=True))
        procs[-1].log = log  # type: ignore[attr-defined]
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if all(b" ready" in p.log.read_bytes() for p in procs):  # type: ignore[attr-defined]
            return procs
        time.sleep(0.1)
    raise TimeoutError("workers not ready")


def stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        p.wait(30)


def sweep_once(client: httpx.Client, rec_id: str, n: int) -> tuple[float, dict[str, Any]]:
    t0 = time.perf_counter()
    sw = client.post(f"/recordings/{rec_id}/sweeps", json={
        "sweep": {"random": SPACE, "n": n, "seed": 7}}).raise_for_status().json()
    done = wait_final(client, f"/sweeps/{sw['id']}")
    dt = time.perf_counter() - t0
    if done["status"] != "succeeded":
        raise RuntimeError(done)
    return dt, done


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=60.0)
    args = ap.parse_args()
    from fusion.simulate import SimParams, simulate_run

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        data.mkdir()
        env = {**os.environ, "DATA_DIR": str(data), "DATABASE_URL": f"sqlite:///{data}/app.db",
               "DEMO": "0", "JOB_BACKEND": "local", "WORKERS": "0", "MAX_UPLOAD_MB": "500",
               "SWEEP_CHUNK_RUNS": str(args.chunk), "OPENBLAS_NUM_THREADS": "1"}
        subprocess.run([sys.executable, "-m", "backend", "migrate"], env=env, cwd=REPO,
                       check=True, capture_output=True)
        port = free_port()
        api = subprocess.Popen([sys.executable, "-m", "backend", "serve", "--host", "127.0.0.1",
                                "--port", str(port)], env=env, cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
        client = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=600)
        workers: list[subprocess.Popen[bytes]] = []
        try:
            for _ in range(300):
                try:
                    if client.get("/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.2)
            run = Path(tmp) / "run60"
            simulate_run(run, dataclasses.replace(SimParams(), seed=4,
                                                  duration_s=args.minutes * 60.0,
                                                  encoding="float32"))
            files = [("files", (p.name, p.read_bytes())) for p in sorted(run.iterdir())]
            rec = client.post("/recordings", files=files).raise_for_status().json()
            workers = start_workers(1, env, Path(tmp))
            rec = wait_final(client, f"/recordings/{rec['id']}")
            assert rec["status"] == "ready", rec
            stop(workers)
            times: dict[int, list[float]] = {1: [], 2: []}
            for r in range(args.rounds):
                for k in (1, 2) if r % 2 == 0 else (2, 1):
                    workers = start_workers(k, env, Path(tmp))
                    sweep_once(client, rec["id"], args.n)  # warm: every worker has prepared
                    dt, done = sweep_once(client, rec["id"], args.n)
                    stop(workers)
                    workers = []
                    times[k].append(dt)
                    ch = done["summary"]["chunks"]
                    print(f"  round {r + 1}: {k} worker(s) {dt:7.2f} s  ({ch['n']} chunks on "
                          f"{len(ch['workers'])} worker(s))", flush=True)
            m1, m2 = statistics.median(times[1]), statistics.median(times[2])
            print(f"{'sweep of ' + str(args.n) + ' configs, ' + f'{args.minutes:g} min':<34s} "
                  f"1 worker {m1:7.2f} s   2 workers {m2:7.2f} s   ratio {m2 / m1:.2f}x "
                  f"(target <= 0.60x; medians of {args.rounds}, chunks of {args.chunk})")
        finally:
            client.close()
            stop(workers)
            os.killpg(api.pid, signal.SIGTERM)
            api.wait(30)


if __name__ == "__main__":
    main()
