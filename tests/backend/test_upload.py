"""Upload of recordings: content-addressed store, idempotent re-upload, rejection leaves nothing."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from backend_testutil import folder_files, stored_files
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from backend import blobs
from backend.config import Settings
from backend.db import Database
from backend.main import create_app
from backend.models import Job, Recording, RecordingFile
from backend.storage import get_store


def _count(db: Database, model) -> int:
    with db.session() as s:
        return s.scalar(select(func.count()).select_from(model)) or 0


def test_upload_sample_and_reupload(client: TestClient, settings: Settings, db: Database,
                                    sample_dir: Path) -> None:
    files = folder_files(sample_dir)
    r = client.post("/api/v1/recordings", files=files, data={"name": "Theresienwiese",
                                                             "tags": "sample, 1998"})
    assert r.status_code == 201, r.text
    rec = r.json()
    assert rec["name"] == "Theresienwiese" and rec["tags"] == ["1998", "sample"]
    assert rec["status"] == "pending" and rec["job"]["kind"] == "process"
    assert rec["job"]["status"] == "queued"
    by_name = {f["name"]: f for f in rec["files"]}
    # roles are the registry's (GET /formats): the metadata file and the keys naming the files
    assert by_name["run.json"]["role"] == "metadata"
    assert by_name["daq.txt"]["role"] == "daq_file"
    assert by_name["rover2_pr.pos"]["role"] == "gps_files.pseudorange.antenna_2"
    assert by_name["truth.csv"]["role"] == "other"
    for p in sample_dir.iterdir():
        sha = hashlib.sha256(p.read_bytes()).hexdigest()
        assert by_name[p.name]["sha256"] == sha
        assert blobs.local_path(get_store(settings), sha).read_bytes() == p.read_bytes()
    assert not any(settings.tmp_dir.iterdir())

    again = client.post("/api/v1/recordings", files=files)
    assert again.status_code == 200 and again.json()["id"] == rec["id"]
    assert _count(db, Recording) == 1 and _count(db, Job) == 1

    dl = client.get(f"/api/v1/recordings/{rec['id']}/files/calibration.json")
    assert dl.status_code == 200 and dl.content == (sample_dir / "calibration.json").read_bytes()
    assert client.get(f"/api/v1/recordings/{rec['id']}/files/nope.txt").status_code == 404


def test_upload_with_run_json_field_and_paths_stripped(client: TestClient, sim_dir: Path) -> None:
    files = [("files", (f"some/dir/{name}", content))
             for _, (name, content) in folder_files(sim_dir, exclude=("run.json",))]
    run_text = (sim_dir / "run.json").read_text()
    r = client.post("/api/v1/recordings", files=files, data={"run_json": run_text})
    assert r.status_code == 201, r.text
    names = sorted(f["name"] for f in r.json()["files"])
    assert names == sorted(p.name for p in sim_dir.iterdir())


def _bad_daq(sim_dir: Path) -> list:
    files = folder_files(sim_dir)
    run = json.loads((sim_dir / "run.json").read_text())
    out = []
    for field, (name, content) in files:
        if name == run["daq_file"]:
            lines = content.decode().splitlines()
            # break the 20th data line after the header comments
            data_idx = [i for i, ln in enumerate(lines) if ln and ln[0] not in "#%"]
            bad = data_idx[19]
            lines[bad] = "1.0 2.0 abc"
            content = ("\n".join(lines) + "\n").encode()
            out.append((field, (name, content)))
            expected_line = bad + 1
        else:
            out.append((field, (name, content)))
    return [out, run["daq_file"], expected_line]


def test_bad_file_422_names_file_and_line_and_leaves_nothing(
        client: TestClient, settings: Settings, db: Database, sim_dir: Path) -> None:
    run = json.loads((sim_dir / "run.json").read_text())
    if run["daq_encoding"] != "text":
        pytest.skip("simulated DAQ is binary")
    files, daq_name, line = _bad_daq(sim_dir)
    r = client.post("/api/v1/recordings", files=files)
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["code"] == "input_format"
    assert err["details"][0]["file"] == daq_name and err["details"][0]["line"] == line
    assert daq_name in err["message"] and f"line {line}" in err["message"]
    assert _count(db, Recording) == 0 and _count(db, RecordingFile) == 0
    assert stored_files(settings) == []


def test_missing_named_file_and_missing_run_json(client: TestClient, settings: Settings,
                                                 sim_dir: Path) -> None:
    run = json.loads((sim_dir / "run.json").read_text())
    r = client.post("/api/v1/recordings",
                    files=folder_files(sim_dir, exclude=(run["calibration_file"],)))
    assert r.status_code == 422
    d = r.json()["error"]["details"][0]
    assert d["file"] == "run.json" and d["field"] == "calibration_file"
    r = client.post("/api/v1/recordings", files=folder_files(sim_dir, exclude=("run.json",)))
    assert r.status_code == 422 and r.json()["error"]["details"][0]["file"] == "run.json"
    r = client.post("/api/v1/recordings",
                    files=[("files", ("run.json", b"{not json"))])
    assert r.status_code == 422 and r.json()["error"]["details"][0]["line"] == 1
    assert stored_files(settings) == []


def test_duplicate_and_invalid_names(client: TestClient, settings: Settings,
                                     sim_dir: Path) -> None:
    files = folder_files(sim_dir)
    r = client.post("/api/v1/recordings", files=files + [("files", ("x/run.json", b"{}"))])
    assert r.status_code == 422 and "duplicate" in r.json()["error"]["message"]
    r = client.post("/api/v1/recordings", files=files + [("files", ("../..", b"x"))])
    assert r.status_code == 422 and "invalid file name" in r.json()["error"]["message"]
    assert stored_files(settings) == []


def test_413_limit(settings: Settings, db: Database, sim_dir: Path) -> None:
    small = settings.model_copy(update={"MAX_UPLOAD_MB": 0.05})
    with TestClient(create_app(small, db)) as c:
        r = c.post("/api/v1/recordings", files=folder_files(sim_dir))
        assert r.status_code == 413
        assert "0.05 MB" in r.json()["error"]["message"]
        assert r.json()["error"]["code"] == "payload_too_large"

        # no Content-Length: the limit is enforced while streaming
        def gen():
            yield b"--BOUNDARY\r\nContent-Disposition: form-data; name=\"files\"; "
            yield b"filename=\"daq.txt\"\r\n\r\n"
            for _ in range(200):
                yield b"0.0 " * 256
            yield b"\r\n--BOUNDARY--\r\n"

        r = c.post("/api/v1/recordings", content=gen(),
                   headers={"Content-Type": "multipart/form-data; boundary=BOUNDARY"})
        assert r.status_code == 413
    assert _count(db, Recording) == 0
    assert stored_files(small) == []
