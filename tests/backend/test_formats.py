"""GET /formats (the core's format registry), the upload check reading it, the job kinds, and
the upload check's preprocessing kept for the jobs (no second preprocess, no relinking)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest
from backend_testutil import folder_files
from fastapi.testclient import TestClient
from sqlalchemy import select

import fusion.formats
from backend.config import Settings
from backend.db import Database
from backend.jobs.tasks import cache_key, execute
from backend.models import JobKind, RecordingFile
from backend.storage import get_store, keys


def test_formats_lists_the_registry(client: TestClient) -> None:
    r = client.get("/api/v1/formats")
    assert r.status_code == 200, r.text
    items = r.json()["items"]
    assert [f["name"] for f in items] == list(fusion.formats.FORMATS)
    for got, want in zip(items, fusion.formats.describe(), strict=True):
        assert got["upload_field"] == want["metadata_file"].replace(".", "_")
        assert got["roles"] == want["roles"]
        assert [f["name"] for f in got["fields"]] == [f["name"] for f in want["fields"]]
        for g, w in zip(got["fields"], want["fields"], strict=True):
            assert g["default"] == w["default"] and g["description"] == w["description"]
            assert g.get("choices") == w.get("choices")



def test_metadata_in_the_upload_field_of_its_format(client: TestClient, sim_dir: Path) -> None:
    """A format's metadata document may come as its form field (run.json -> run_json)."""
    entry = fusion.formats.detect(sim_dir)
    files = [f for f in folder_files(sim_dir) if f[1][0] != entry.metadata_file]
    field = client.get("/api/v1/formats").json()["items"]
    upload_field = next(f["upload_field"] for f in field if f["name"] == entry.name)
    text = (sim_dir / entry.metadata_file).read_text()
    r = client.post("/api/v1/recordings", files=files, data={upload_field: text})
    assert r.status_code == 201, r.text
    roles = {f["name"]: f["role"] for f in r.json()["files"]}
    assert roles[entry.metadata_file] == "metadata"


def test_missing_metadata_names_every_registered_format(client: TestClient,
                                                        sim_dir: Path) -> None:
    run = json.loads((sim_dir / "run.json").read_text())
    files = [f for f in folder_files(sim_dir) if f[1][0] != "run.json"]
    r = client.post("/api/v1/recordings", files=files)
    assert r.status_code == 422, r.text
    msg = r.json()["error"]["message"]
    for e in fusion.formats.FORMATS.values():
        assert e.metadata_file in msg
    assert run["daq_file"] not in msg


def test_upload_check_result_is_the_processing_result(
        client: TestClient, settings: Settings, db: Database, sim_dir: Path) -> None:
    """The check's preprocessing is stored where the jobs look: the processing job uses it
    (a marker put into the stored copy reaches the recording's report), and a solve of the
    processed recording needs none of its data files laid out again."""
    r = client.post("/api/v1/recordings", files=folder_files(sim_dir))
    assert r.status_code == 201, r.text
    rec = r.json()
    store, cache = get_store(settings), cache_key(rec["id"])
    assert store.exists(cache)
    doc = pickle.loads(store.get_bytes(cache))  # noqa: S301 - written by this test's service
    doc["pre"].report["upload_check_marker"] = {"kept": True}
    store.put_bytes(cache, pickle.dumps(doc))

    assert execute(db, settings, rec["job"]["id"]) == "succeeded"
    rec = client.get(f"/api/v1/recordings/{rec['id']}").json()
    assert rec["status"] == "ready", rec["error"]
    assert rec["report"]["upload_check_marker"] == {"kept": True}
    assert store.exists(cache)  # kept for the solve jobs

    run = json.loads((sim_dir / "run.json").read_text())
    with db.session() as s:
        daq_sha = s.scalar(select(RecordingFile.sha256).where(
            RecordingFile.recording_id == rec["id"], RecordingFile.name == run["daq_file"]))
    assert daq_sha is not None
    store.delete(keys.blob(daq_sha))  # a relinked folder would miss it
    r = client.post(f"/api/v1/recordings/{rec['id']}/solutions",
                    json={"name": "cached", "config": {"update": {"every_s": 2}}})
    assert r.status_code == 202, r.text
    sol = r.json()
    assert execute(db, settings, sol["job"]["id"]) == "succeeded"
    sol = client.get(f"/api/v1/solutions/{sol['id']}").json()
    assert sol["status"] == "succeeded" and sol["metrics"]["n_updates"] > 10
    assert not list(settings.tmp_dir.glob("job-*"))


def test_upload_without_check_is_processed_by_the_job(
        client: TestClient, settings: Settings, db: Database, sim_dir: Path) -> None:
    off = settings.model_copy(update={"UPLOAD_PREPROCESS_CHECK": False})
    from backend.main import create_app

    with TestClient(create_app(off, db)) as c:
        r = c.post("/api/v1/recordings", files=folder_files(sim_dir))
        assert r.status_code == 201, r.text
        rec = r.json()
        assert not get_store(off).exists(cache_key(rec["id"]))
        assert execute(db, off, rec["job"]["id"]) == "succeeded"
        assert c.get(f"/api/v1/recordings/{rec['id']}").json()["status"] == "ready"
        assert get_store(off).exists(cache_key(rec["id"]))


def test_job_kind_filter_takes_the_job_kinds(client: TestClient, sim_dir: Path) -> None:
    r = client.post("/api/v1/recordings", files=folder_files(sim_dir))
    assert r.status_code == 201, r.text
    got = client.get("/api/v1/jobs", params={"kind": "process"}).json()
    assert [j["kind"] for j in got["items"]] == ["process"]
    assert client.get("/api/v1/jobs", params={"kind": "solve"}).json()["items"] == []
    bad = client.get("/api/v1/jobs", params={"kind": "bake"})
    assert bad.status_code == 422
    assert "kind" in json.dumps(bad.json())
    schema = client.get("/api/v1/openapi.json").json()["components"]["schemas"]
    assert schema["JobKind"]["enum"] == [k.value for k in JobKind]


def _doc_with(key: str, value: object) -> dict:
    """A configuration document setting one dotted key (augmented keys with the model)."""
    doc: dict = {"model": "augmented"} if key.startswith("augmented.") else {}
    cur = doc
    parts = key.split(".")
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = value
    return doc


def test_config_keys_are_the_parsers_rules(client: TestClient) -> None:
    """GET /config/defaults lists each key's choices and range; the core's parser refuses just
    outside them and accepts the edges (the dashboard takes them from here, the API's 422 is
    the parser's message)."""
    from fusion.config import parse_config
    from fusion.errors import ConfigError

    body = client.get("/api/v1/config/defaults").json()
    keys = {k["key"]: k for k in body["keys"]}
    assert {"model", "update.every_s", "noise.q_position_m", "augmented.nhc"} <= set(keys)
    assert all(k["description"] for k in keys.values())
    checked = 0
    for key, k in keys.items():
        if k["type"] == "number" and not key.startswith("update."):
            hi, lo = k["maximum"], k["minimum"]
            parse_config(_doc_with(key, hi))
            with pytest.raises(ConfigError) as e:
                parse_config(_doc_with(key, hi * 1.5 + 1))
            assert e.value.key == key
            if k["exclusive_minimum"]:
                with pytest.raises(ConfigError):
                    parse_config(_doc_with(key, lo))
            else:
                parse_config(_doc_with(key, lo))
            checked += 1
        elif k["type"] == "choice":
            for c in k["choices"]:
                parse_config(_doc_with(key, c))
            with pytest.raises(ConfigError):
                parse_config(_doc_with(key, "no-such-choice"))
            checked += 1
    assert checked > 30
    every = keys["update.every_s"]
    parse_config({"update": {"every_s": every["maximum"]}})
    with pytest.raises(ConfigError) as e:
        parse_config({"update": {"every_s": every["maximum"] + 1}})
    assert e.value.key == "update.every_s"
