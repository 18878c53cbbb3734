"""The request boundary (backend/security.py BoundaryCheck, ingest's file-name and JSON checks,
schemas' configuration bounds): what no endpoint can store or handle is a 4xx naming the field,
the same on SQLite and PostgreSQL (where NUL in text used to be a 500)."""

from __future__ import annotations

import json
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from backend_testutil import stored_files
from fastapi.testclient import TestClient
from test_access_matrix import accounts_settings

from backend.config import Settings
from backend.db import Database
from backend.main import create_app
from backend.models import Recording, Solution
from backend.schemas import MAX_OUTAGE_INTERVALS

API = "/api/v1"


def _field(r: object, status: int = 422) -> str:
    assert r.status_code == status, (r.status_code, r.text[:400])  # type: ignore[attr-defined]
    err = r.json()["error"]  # type: ignore[attr-defined]
    assert err["details"], err
    return str(err["details"][0]["field"] or err["details"][0]["file"])


def _solution_rows(db: Database) -> tuple[str, list[str]]:
    with db.session() as s:
        rec = Recording(name="r", tags=[], bundle_sha256=uuid.uuid4().hex * 2, run_json={},
                        series_names=[])
        s.add(rec)
        s.flush()
        sols = [Solution(recording_id=rec.id, name=f"s{i}", config={}, code_version="t",
                         status="succeeded", metrics=m)
                for i, m in enumerate([{"horizontal_rms_m": 0.3, "reference": {"kind": "truth"}},
                                       {"horizontal_rms_m": 0.1, "reference": "carrier"},
                                       {"horizontal_rms_m": 0.2}, None])]
        s.add_all(sols)
        s.flush()
        return rec.id, [x.id for x in sols]


@pytest.mark.parametrize("path", [
    "/recordings/%00", "/recordings/a%00b", "/solutions/%00/series", "/jobs/%01",
    "/recordings/x/files/a%00b.txt", "/teams/%00", "/comparisons/%1f",
])
def test_control_characters_in_path_ids_are_422(client: TestClient, path: str) -> None:
    r = client.get(f"{API}{path}")
    assert _field(r) == "path"
    assert "U+00" in r.json()["error"]["message"]
    assert client.delete(f"{API}{path}").status_code == 422


@pytest.mark.parametrize("query", ["q=%00", "recording_id=%00", "tag=a%00", "status=%0a"])
def test_control_characters_in_query_parameters_are_422(client: TestClient, query: str) -> None:
    key = query.split("=")[0]
    for path in ("/recordings", "/jobs", "/solutions"):
        assert _field(client.get(f"{API}{path}?{query}")) == f"query.{key}"


@pytest.mark.parametrize("value", ["\u0000", "a\u0000b", "\u0007", "x\ud800"])
def test_control_characters_in_json_strings_are_422(client: TestClient, db: Database,
                                                    value: str) -> None:
    rec_id, sol_ids = _solution_rows(db)
    body = json.dumps({"name": value}).encode()  # json.dumps escapes it as \\u0000
    h = {"Content-Type": "application/json"}
    assert _field(client.patch(f"{API}/recordings/{rec_id}", content=body,
                               headers=h)) == "body.name"
    assert _field(client.post(f"{API}/recordings/{rec_id}/solutions", content=body,
                              headers=h)) == "body.name"
    assert _field(client.post(f"{API}/teams", content=body, headers=h)) == "body.name"
    ids = json.dumps({"solution_ids": [sol_ids[0], value]}).encode()
    assert _field(client.post(f"{API}/comparisons", content=ids,
                              headers=h)) == "body.solution_ids[1]"
    key = json.dumps({"config": {value: 1}}).encode()
    assert _field(client.post(f"{API}/recordings/{rec_id}/solutions", content=key,
                              headers=h)).startswith("body.config.")
    with db.session() as s:  # nothing was renamed
        assert s.get(Recording, rec_id).name == "r"  # type: ignore[union-attr]


def test_nul_in_sign_in_and_token_names_is_422(settings: Settings, db: Database) -> None:
    with TestClient(create_app(accounts_settings(settings), db)) as c:
        r = c.post(f"{API}/auth/login", json={"email": "a\u0000@example.org",
                                              "password": "x" * 12})
        assert _field(r) == "body.email"
        r = c.post(f"{API}/auth/login", json={"email": "admin@example.org",
                                              "password": "admin-password-1"})
        h = {"X-CSRF-Token": r.json()["csrf_token"]}
        assert _field(c.post(f"{API}/auth/tokens", json={"name": "t\u0000"},
                             headers=h)) == "body.name"
        assert _field(c.post(f"{API}/auth/users", json={"email": "\u0000b@example.org",
                                                        "password": "a long password"},
                             headers=h)) == "body.email"


def test_json_bodies_bounded_in_depth_size_and_encoding(client: TestClient, db: Database,
                                                        settings: Settings) -> None:
    rec_id, _ = _solution_rows(db)
    url = f"{API}/recordings/{rec_id}/solutions"
    h = {"Content-Type": "application/json"}
    deep = b'{"config": {"x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}}"
    r = client.post(url, content=deep, headers=h)
    assert _field(r) == "body" and "nested deeper than 64" in r.json()["error"]["message"]
    ok_depth = b'{"config": {"x": ' + b"[" * 60 + b"]" * 60 + b"}}"  # within: the core decides
    assert client.post(url, content=ok_depth, headers=h).json()["error"]["code"] \
        == "config_error"
    huge = json.dumps({"name": "x" * (settings.MAX_JSON_KB * 1024)}).encode()
    assert _field(client.post(url, content=huge, headers=h), 413) == "body"
    assert _field(client.post(url, content=b'{"name": "\xff\xfe"}', headers=h)) == "body"


def test_list_parameters_bounded(client: TestClient, db: Database) -> None:
    _, sol_ids = _solution_rows(db)
    r = client.get(f"{API}/solutions/{sol_ids[0]}/series", params={"fields": ",".join(
        ["north_m"] * 5000)})
    assert _field(r) == "query.fields" and "named twice" in r.json()["error"]["message"]
    r = client.get(f"{API}/recordings/x/series/imu", params={"fields": ",".join(
        f"c{i}" for i in range(300))})
    assert _field(r) == "query.fields" and "at most 256" in r.json()["error"]["message"]
    r = client.get(f"{API}/comparisons/report.html", params={"solution_ids": ",".join(
        [sol_ids[0]] * 60)})
    assert r.status_code == 422


def test_sort_by_a_non_numeric_metric_is_not_a_500(client: TestClient, db: Database) -> None:
    _, sol_ids = _solution_rows(db)
    for key in ("metrics.reference", "-metrics.reference", "metrics.while_driving",
                "metrics.nothing_here"):
        r = client.get(f"{API}/solutions", params={"sort": key})
        assert r.status_code == 200, (key, r.text)
        assert r.json()["total"] == 4
    r = client.get(f"{API}/solutions", params={"sort": "metrics.horizontal_rms_m"})
    assert [x["id"] for x in r.json()["items"]] == [sol_ids[1], sol_ids[2], sol_ids[0],
                                                    sol_ids[3]]
    r = client.get(f"{API}/solutions", params={"sort": "metrics.a'b"})
    assert _field(r) == "sort"


def test_configuration_sizes_bounded(client: TestClient, db: Database) -> None:
    rec_id, _ = _solution_rows(db)
    url = f"{API}/recordings/{rec_id}/solutions"
    many = [[381800.0 + 2 * i, 381801.0 + 2 * i] for i in range(100_000)]
    r = client.post(url, json={"config": {"outages_gps_sow": many}})
    assert _field(r) == "body.config"
    assert f"at most {MAX_OUTAGE_INTERVALS}" in r.json()["error"]["message"]
    r = client.post(url, json={"config": {"update": {"every_s": 1e-9}}})
    assert _field(r) == "body.config" and "update.every_s" in r.json()["error"]["message"]
    r = client.post(f"{url}:batch", json={"configs": [
        {"config": {}}, {"config": {"update": {"random_sigma_s": 1e-6}}}]})
    assert _field(r) == "body.configs.1.config"
    with db.session() as s:
        assert s.query(Solution).count() == 4  # nothing new


# --- uploads ----------------------------------------------------------------------------------

def _raw_multipart(parts: list[tuple[bytes, bytes]]) -> tuple[bytes, str]:
    """A multipart body with file names exactly as given (httpx would percent-escape NUL)."""
    boundary = uuid.uuid4().hex
    out = b""
    for fname, data in parts:
        out += (f"--{boundary}\r\n".encode()
                + b'Content-Disposition: form-data; name="files"; filename="' + fname + b'"\r\n'
                + b"Content-Type: application/octet-stream\r\n\r\n" + data + b"\r\n")
    out += f"--{boundary}--\r\n".encode()
    return out, f"multipart/form-data; boundary={boundary}"


@pytest.fixture
def upload_of(sim_dir: Path) -> Iterator[list[tuple[bytes, bytes]]]:
    yield [(p.name.encode(), p.read_bytes()) for p in sorted(sim_dir.iterdir()) if p.is_file()]


@pytest.mark.parametrize("fname", [b"a\x00b.txt", b"x\x1fy.txt",
                                   ("\u00e9" * 200 + ".txt").encode()])
def test_uploaded_file_names_checked(client: TestClient, settings: Settings,
                                     upload_of: list[tuple[bytes, bytes]], fname: bytes) -> None:
    body, ctype = _raw_multipart([*upload_of, (fname, b"note")])
    r = client.post(f"{API}/recordings", content=body, headers={"Content-Type": ctype})
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["details"][0]["field"] == "files" and "invalid file name" in err["message"]
    if len(fname) > 255:
        assert "404 bytes in UTF-8, at most 255" in err["message"]
    assert stored_files(settings) == []  # staging removed, nothing stored
    assert client.get(f"{API}/recordings").json()["total"] == 0


def test_deeply_nested_run_json_is_422(client: TestClient, settings: Settings,
                                       upload_of: list[tuple[bytes, bytes]]) -> None:
    deep = b"[" * 100_000 + b"]" * 100_000
    parts = [(n, deep if n == b"run.json" else d) for n, d in upload_of]
    body, ctype = _raw_multipart(parts)
    r = client.post(f"{API}/recordings", content=body, headers={"Content-Type": ctype})
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["details"][0]["file"] == "run.json" and "nested deeper" in err["message"]
    r = client.post(f"{API}/recordings", files=[("files", ("calibration.json", b"{}"))],
                    data={"run_json": "[" * 70 + "]" * 70})
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "run_json"
    assert stored_files(settings) == []


@pytest.mark.parametrize("field,value", [("name", "a\u0000b"), ("tags", '["ok", "a\\u0000"]')])
def test_control_characters_in_upload_fields(client: TestClient, upload_of: list,
                                             field: str, value: str) -> None:
    r = client.post(f"{API}/recordings", files=[("files", (n.decode(), d)) for n, d in upload_of],
                    data={field: value})
    assert r.status_code == 422, r.text
    assert r.json()["error"]["details"][0]["field"] in ("name", "tags[0]")


# --- methods --------------------------------------------------------------------------------

def test_options_and_405_list_every_method_of_the_path(client: TestClient) -> None:
    r = client.options(f"{API}/recordings")
    assert r.status_code == 204 and r.headers["Allow"] == "GET, OPTIONS, POST"
    r = client.options(f"{API}/recordings/abc")
    assert r.status_code == 204 and r.headers["Allow"] == "DELETE, GET, OPTIONS, PATCH"
    r = client.put(f"{API}/recordings", json={})
    assert r.status_code == 405 and r.headers["Allow"] == "GET, OPTIONS, POST"
    assert r.json()["error"]["code"] == "method_not_allowed"
    r = client.request("TRACE", f"{API}/info")
    assert r.status_code == 405 and r.headers["Allow"] == "GET, OPTIONS"
    assert r.headers["X-Content-Type-Options"] == "nosniff"  # the security headers too
    r = client.options(f"{API}/no-such-thing")
    assert r.status_code == 404 and r.json()["error"]["code"] == "not_found"
    r = client.head(f"{API}/info")  # FastAPI routes answer GET only
    assert r.status_code == 405 and r.headers["Allow"] == "GET, OPTIONS"


def test_body_that_cannot_be_parsed_is_a_422_envelope(client: TestClient) -> None:
    """FastAPI's undocumented 400 "There was an error parsing the body" (a body without a
    content type that is not UTF-8) is a 422 validation_error naming the body."""
    r = client.post(f"{API}/teams", content=b'{"name": "\xff"}', headers={"Content-Type": ""})
    assert r.status_code == 422, r.text
    assert r.json()["error"]["code"] == "validation_error"
    assert r.json()["error"]["details"][0]["field"] == "body"
