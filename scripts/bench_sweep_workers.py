"""Benchmark sweeps and autotune split over workers, 1 worker against 2.

- sweep: 64 configurations over the 60-minute simulated recording (chunks of SWEEP_CHUNK_RUNS
  configurations; target ratio <= 0.6);
- autotune: the same L-BFGS-B request (the model's four default parameters: batches of 5
  points, the point and its gradient steps) on the 60-minute recording (paper LKF and
  augmented model) and on a 5-minute one (paper LKF),
  1 worker evaluating in its own process (AUTOTUNE_CHUNK_POINTS=0) against 2 workers with every
  batch split (AUTOTUNE_SPLIT_MIN_S=0) into chunks of ``--autotune-chunk`` points (3: a batch
  of 5 in two chunks, one per worker). The seconds per batch of both
  sides give the break-even of the split rule (``backend.jobs.tune``).

Usage: .venv/bin/python scripts/bench_sweep_workers.py [--n 64] [--rounds 3] [--chunk 8]
       [--evaluations 30] [--autotune-chunk 3] [--only sweep|autotune]
       [--models paper_lkf,augmented] [--no-short]

One API process (no embedded workers) and ``python -m backend worker`` processes on one
database and data folder (autotune: a second ``serve`` with its embedded pool of 1 or 2
workers, whose queued chunks wake the pool's workers at once; standalone workers find queued
jobs by their 5 s poll, longer than a batch). Each round starts the workers fresh (timed from
when every worker is ready: imports and kernel loading excluded), runs the same request
through the API once to warm them (each worker keeps the prepared recording) and then times it
from submission to the stored result; the rounds alternate 1 and 2 workers.
Prints the median times and their ratio; asserts nothing.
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


AUTOTUNE = {"method": "L-BFGS-B"}  # the model's DEFAULT_TUNE_PARAMS (4: batches of 5)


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


def autotune_once(client: httpx.Client, rec_id: str, evaluations: int, model: str
                  ) -> tuple[float, dict[str, Any]]:
    t0 = time.perf_counter()
    at = client.post(f"/recordings/{rec_id}/autotune", json={
        **AUTOTUNE, "base": {"model": model},
        "max_evaluations": evaluations}).raise_for_status().json()
    done = wait_final(client, f"/sweeps/{at['id']}")
    dt = time.perf_counter() - t0
    if done["status"] != "succeeded":
        raise RuntimeError(done)
    return dt, done


def upload(client: httpx.Client, env: dict[str, str], tmp: Path, minutes: float,
           seed: int) -> str:
    """A simulated recording of ``minutes``, processed by one worker; its id."""
    from fusion.simulate import SimParams, simulate_run

    run = tmp / f"run{minutes:g}"
    simulate_run(run, dataclasses.replace(SimParams(), seed=seed, duration_s=minutes * 60.0,
                                          encoding="float32"))
    files = [("files", (p.name, p.read_bytes())) for p in sorted(run.iterdir())]
    rec = client.post("/recordings", files=files).raise_for_status().json()
    workers = start_workers(1, env, tmp)
    try:
        rec = wait_final(client, f"/recordings/{rec['id']}")
    finally:
        stop(workers)
    assert rec["status"] == "ready", rec
    return str(rec["id"])


def bench_sweep(client: httpx.Client, env: dict[str, str], tmp: Path, rec_id: str,
                args: argparse.Namespace) -> None:
    times: dict[int, list[float]] = {1: [], 2: []}
    for r in range(args.rounds):
        for k in (1, 2) if r % 2 == 0 else (2, 1):
            workers = start_workers(k, env, tmp)
            try:
                sweep_once(client, rec_id, args.n)  # warm: every worker has prepared
                dt, done = sweep_once(client, rec_id, args.n)
            finally:
                stop(workers)
            times[k].append(dt)
            ch = done["summary"]["chunks"]
            print(f"  round {r + 1}: {k} worker(s) {dt:7.2f} s  ({ch['n']} chunks on "
                  f"{len(ch['workers'])} worker(s))", flush=True)
    m1, m2 = statistics.median(times[1]), statistics.median(times[2])
    print(f"{'sweep of ' + str(args.n) + ' configs, ' + f'{args.minutes:g} min':<34s} "
          f"1 worker {m1:7.2f} s   2 workers {m2:7.2f} s   ratio {m2 / m1:.2f}x "
          f"(target <= 0.60x; medians of {args.rounds}, chunks of {args.chunk})", flush=True)


def start_service(env: dict[str, str]) -> tuple[subprocess.Popen[bytes], httpx.Client]:
    """``python -m backend serve`` on a free loopback port (with its embedded worker pool when
    ``WORKERS`` > 0), once it answers."""
    port = free_port()
    api = subprocess.Popen([sys.executable, "-m", "backend", "serve", "--host", "127.0.0.1",
                            "--port", str(port)], env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    client = httpx.Client(base_url=f"http://127.0.0.1:{port}/api/v1", timeout=600)
    for _ in range(600):
        try:
            if client.get("/health").status_code == 200:
                return api, client
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    raise TimeoutError("the service did not answer")


def stop_service(api: subprocess.Popen[bytes], client: httpx.Client) -> None:
    client.close()
    if api.poll() is None:
        os.killpg(api.pid, signal.SIGTERM)
    api.wait(60)


def bench_autotune(env: dict[str, str], rec_id: str, minutes: float, model: str,
                   args: argparse.Namespace) -> None:
    """The embedded pool (``serve`` with WORKERS=k, queued chunks wake its workers at once):
    1 worker evaluating in its own process against 2 with every batch split (same request)."""
    sides = {1: {"WORKERS": "1", "AUTOTUNE_CHUNK_POINTS": "0"},
             2: {"WORKERS": "2", "AUTOTUNE_CHUNK_POINTS": str(args.autotune_chunk),
                 "AUTOTUNE_SPLIT_MIN_S": "0"}}
    times: dict[int, list[float]] = {1: [], 2: []}
    per_batch: dict[int, list[float]] = {1: [], 2: []}
    n_evals = n_batches = 0
    for r in range(args.rounds):
        for k in (1, 2) if r % 2 == 0 else (2, 1):
            api, client = start_service({**env, **sides[k]})
            try:
                autotune_once(client, rec_id, args.evaluations, model)  # warm: all prepared
                dt, done = autotune_once(client, rec_id, args.evaluations, model)
            finally:
                stop_service(api, client)
            res, ch = done["result"], done["summary"].get("chunks")
            n_evals, n_batches = res["n_evaluations"], res["n_batches"]
            times[k].append(dt)
            per_batch[k].append(dt / n_batches)
            where = (f"{ch['n']} chunks in {ch['batches']} batches on {len(ch['workers'])} "
                     f"worker(s)" if ch else "in process")
            print(f"  round {r + 1}: {k} worker(s) {dt:7.2f} s  ({n_evals} evaluations, "
                  f"{where})", flush=True)
    m1, m2 = statistics.median(times[1]), statistics.median(times[2])
    b1, b2 = statistics.median(per_batch[1]), statistics.median(per_batch[2])
    print(f"{f'autotune L-BFGS-B, {model}, {minutes:g} min':<34s} "
          f"1 worker {m1:7.2f} s   2 workers {m2:7.2f} s   ratio {m2 / m1:.2f}x "
          f"(medians of {args.rounds}; {n_evals} evaluations in {n_batches} batches: "
          f"{b1:.2f} s per batch in process, {b2:.2f} s split)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--short-minutes", type=float, default=5.0)
    ap.add_argument("--evaluations", type=int, default=30)
    ap.add_argument("--autotune-chunk", type=int, default=3)  # points per chunk
    ap.add_argument("--only", choices=("sweep", "autotune"), default=None)
    ap.add_argument("--models", default="paper_lkf,augmented")  # autotune rows, 60 min
    ap.add_argument("--short", action=argparse.BooleanOptionalAction, default=True)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        data = tmp / "data"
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
        try:
            for _ in range(300):
                try:
                    if client.get("/health").status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.2)
            long_id = upload(client, env, tmp, args.minutes, seed=4)
            if args.only in (None, "sweep"):
                bench_sweep(client, env, tmp, long_id, args)
            if args.only in (None, "autotune"):
                for model in args.models.split(","):
                    bench_autotune(env, long_id, args.minutes, model, args)
                if args.short:
                    short_id = upload(client, env, tmp, args.short_minutes, seed=5)
                    bench_autotune(env, short_id, args.short_minutes, "paper_lkf", args)
        finally:
            client.close()
            os.killpg(api.pid, signal.SIGTERM)
            api.wait(30)


if __name__ == "__main__":
    main()
