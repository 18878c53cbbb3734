"""A complete scripted session against the service's REST API (httpx).

    python examples/scripted_session.py RUN_DIR [--base http://127.0.0.1:8000] [--out OUT_DIR]

Uploads the run folder (run.json and the files it names), waits for its processing, starts two
solutions (carrier-phase updates every 1 s and every 4 s), waits for them, downloads their
trajectories and metrics, and compares them. With authentication on, pass --token (sent as
`Authorization: Bearer <token>`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import httpx


def wait_job(client: httpx.Client, job_id: str, timeout_s: float = 600.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        job = client.get(f"/api/v1/jobs/{job_id}").raise_for_status().json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return job
        if time.monotonic() > deadline:
            raise TimeoutError(f"job {job_id} still {job['status']} after {timeout_s:.0f} s")
        print(f"  job {job_id[:8]} {job['status']} {job['phase'] or ''} "
              f"{100 * (job['progress'] or 0):.0f} %")
        time.sleep(1.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--base", default="http://127.0.0.1:8000")
    ap.add_argument("--out", type=Path, default=Path("session-out"))
    ap.add_argument("--token")
    a = ap.parse_args(argv)
    headers = {"Authorization": f"Bearer {a.token}"} if a.token else {}
    a.out.mkdir(parents=True, exist_ok=True)
    with httpx.Client(base_url=a.base, headers=headers, timeout=120.0) as client:
        # 1. upload every file of the run folder
        files = [("files", (p.name, p.read_bytes())) for p in sorted(a.run_dir.iterdir())
                 if p.is_file()]
        r = client.post("/api/v1/recordings", files=files, data={"tags": "scripted"})
        if r.status_code >= 400:
            print(r.json()["error"], file=sys.stderr)
            return 1
        rec = r.json()
        print(f"recording {rec['id']} ({'new' if r.status_code == 201 else 'existing'})")
        if rec["status"] != "ready":
            job = wait_job(client, rec["job"]["id"])
            if job["status"] != "succeeded":
                print(f"processing {job['status']}: {job['error']}", file=sys.stderr)
                return 1
        rec = client.get(f"/api/v1/recordings/{rec['id']}").raise_for_status().json()
        sync = rec["report"]["sync"]
        print(f"first DAQ sample: GPS week {sync['daq_first_sample_gps_week']} "
              f"SoW {sync['daq_first_sample_gps_sow']:.4f}, clock {sync['daq_clock_ppm']:+.1f} ppm")

        # 2. two solutions that differ only in the update schedule
        batch = {"configs": [
            {"name": "cp 1 s", "config": {"update": {"every_s": 1}}},
            {"name": "cp 4 s", "config": {"update": {"every_s": 4}}},
        ]}
        sols = client.post(f"/api/v1/recordings/{rec['id']}/solutions:batch",
                           json=batch).raise_for_status().json()["items"]
        for s in sols:
            job = wait_job(client, s["job"]["id"])
            if job["status"] != "succeeded":
                print(f"solution {s['name']} {job['status']}: {job['error']}", file=sys.stderr)
                return 1

        # 3. trajectories and metrics
        for s in sols:
            s = client.get(f"/api/v1/solutions/{s['id']}").raise_for_status().json()
            csv = client.get(f"/api/v1/solutions/{s['id']}/trajectory.csv").raise_for_status()
            path = a.out / f"{s['name'].replace(' ', '_')}.csv"
            path.write_bytes(csv.content)
            m = s["metrics"]
            print(f"{s['name']}: horizontal RMS {m['horizontal_rms_m']:.3f} m vs "
                  f"{m['reference']}, {m['n_updates']} updates -> {path}")

        # 4. compare them
        cmp_ = client.post("/api/v1/comparisons", json={
            "solution_ids": [s["id"] for s in sols], "baseline_id": sols[0]["id"]},
        ).raise_for_status().json()
        print("configuration differences:", cmp_["config_differences"])
        for row in cmp_["metrics"]["rows"]:
            print(f"  {row['name']}: RMS {row['values']['horizontal_rms_m']:.3f} m "
                  f"(delta vs baseline {row['delta_vs_baseline']['horizontal_rms_m']:+.3f} m)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
