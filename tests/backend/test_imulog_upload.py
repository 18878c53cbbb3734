"""A timestamped IMU log (imulog.json bundle, formats README section 6) through the API."""

from __future__ import annotations

import json
from pathlib import Path

from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import execute

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "drive_0708.imulog.json"


def test_real_drive_bundle_uploads_processes_and_solves(
        client: TestClient, db: Database, settings: Settings, real_drive_dir: Path) -> None:
    doc = json.loads(EXAMPLE.read_text())
    files = [("files", ("imulog.json", json.dumps(doc).encode()))]
    for name in (doc["imu_file"], doc["pos_file"], doc["tag_file"]):
        files.append(("files", (name, (real_drive_dir / name).read_bytes())))
    r = client.post("/api/v1/recordings", files=files, data={"name": "drive_0708"})
    assert r.status_code == 201, r.text
    rec = r.json()
    roles = {f["name"]: f["role"] for f in rec["files"]}
    assert roles == {"imulog.json": "metadata", "imu_1934.csv": "imu_file",
                     "gnss_1934_sf.pos": "pos_file", "imu_1934.csv.tag": "tag_file"}
    assert execute(db, settings, rec["job"]["id"]) == "succeeded"
    rec = client.get(f"/api/v1/recordings/{rec['id']}").json()
    assert rec["status"] == "ready", rec["error"]
    assert abs(rec["report"]["sync"]["residual_offset_s"] + 0.131) < 0.02
    r = client.post(f"/api/v1/recordings/{rec['id']}/solutions",
                    json={"name": "4 s", "config": {"update": {"every_s": 4}}})
    assert r.status_code == 202, r.text
    sol = r.json()
    assert execute(db, settings, sol["job"]["id"]) == "succeeded"
    sol = client.get(f"/api/v1/solutions/{sol['id']}").json()
    assert sol["metrics"]["n_updates"] > 100
    csv = client.get(f"/api/v1/solutions/{sol['id']}/trajectory.csv").text.splitlines()
    assert csv[0].startswith("gps_week,gps_sow,north_m,east_m")
    assert len(csv) > 50000


def test_bundle_with_both_metadata_files_is_refused(
        client: TestClient, settings: Settings) -> None:
    files = [("files", ("imulog.json", b'{"format": "imu-log/1"}')),
             ("files", ("run.json", b'{"format": "field-run/1"}'))]
    r = client.post("/api/v1/recordings", files=files)
    assert r.status_code == 422
    err = r.json()["error"]
    assert any(d["file"] in ("imulog.json", "run.json") for d in err["details"]), err
