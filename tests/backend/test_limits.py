"""Limits of one upload (MAX_UPLOAD_MB, MAX_UPLOAD_FILES, MAX_NAME_CHARS, MAX_TAGS,
MAX_TAG_CHARS): configurable from the environment, enforced before the body is read (size, by
Content-Length) or while it streams in (file count, fields), refused with a message that gives
the limit, and nothing stored. The ASGI app is driven directly here to count how much of the
body the server consumed before answering."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import pytest
from backend_testutil import folder_files, stored_files
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.db import Database
from backend.main import create_app

BOUNDARY = "LIMITSBOUNDARY"


def _part(name: str, content: bytes, filename: str | None = None) -> bytes:
    disp = f'form-data; name="{name}"' + (f'; filename="{filename}"' if filename else "")
    return (f"--{BOUNDARY}\r\nContent-Disposition: {disp}\r\n\r\n").encode() + content + b"\r\n"


def _drive(app: Any, chunks: list[bytes], headers: dict[str, str]) -> tuple[int, dict, int]:
    """POST /api/v1/recordings with the body in ``chunks``; (status, JSON, chunks consumed)."""
    consumed = 0
    out: dict[str, Any] = {"body": b""}

    async def receive() -> dict[str, Any]:
        nonlocal consumed
        if consumed < len(chunks):
            consumed += 1
            return {"type": "http.request", "body": chunks[consumed - 1],
                    "more_body": consumed < len(chunks)}
        await asyncio.sleep(3600)  # the client would wait: never reached in these tests
        return {"type": "http.disconnect"}

    async def send(msg: dict[str, Any]) -> None:
        if msg["type"] == "http.response.start":
            out["status"] = msg["status"]
        elif msg["type"] == "http.response.body":
            out["body"] += msg.get("body", b"")

    hdrs = [(k.lower().encode(), v.encode()) for k, v in headers.items()]
    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "POST",
             "scheme": "http", "path": "/api/v1/recordings", "raw_path": b"/api/v1/recordings",
             "query_string": b"", "root_path": "", "headers": hdrs,
             "client": ("127.0.0.1", 5000), "server": ("127.0.0.1", 8000)}

    async def main() -> None:
        await asyncio.wait_for(app(scope, receive, send), 60)

    asyncio.run(main())
    return int(out["status"]), json.loads(out["body"]), consumed


def test_size_limit_refused_before_reading_the_body(settings: Settings, db: Database) -> None:
    app = create_app(settings, db)
    chunks = [b"x" * 65536] * 10
    status, body, consumed = _drive(app, chunks, {
        "content-type": f"multipart/form-data; boundary={BOUNDARY}",
        "content-length": str(int(settings.MAX_UPLOAD_MB * 1024 * 1024) + 1)})
    assert status == 413
    assert body["error"]["code"] == "payload_too_large"
    assert f"{settings.MAX_UPLOAD_MB:g} MB" in body["error"]["message"]
    assert "MAX_UPLOAD_MB" in body["error"]["message"]
    assert consumed == 0  # not one byte of the body was read
    assert stored_files(settings) == []


def test_name_checked_before_the_files_are_read(settings: Settings, db: Database) -> None:
    app = create_app(settings, db)
    head = _part("name", b"n" * (settings.MAX_NAME_CHARS + 1))
    chunks = [head] + [_part("files", b"0.1 " * 16000, f"f{i}.txt") for i in range(40)]
    chunks.append(f"--{BOUNDARY}--\r\n".encode())
    status, body, consumed = _drive(app, chunks, {
        "content-type": f"multipart/form-data; boundary={BOUNDARY}"})
    assert status == 422, body
    assert body["error"]["details"][0]["field"] == "name"
    assert str(settings.MAX_NAME_CHARS) in body["error"]["message"]
    assert consumed <= 3  # refused as soon as the field ended, not after 40 files
    assert stored_files(settings) == []


def test_file_count_refused_while_streaming(settings: Settings, db: Database) -> None:
    app = create_app(settings.model_copy(update={"MAX_UPLOAD_FILES": 5}), db)
    chunks = [_part("files", b"x", f"f{i}.txt") for i in range(50)]
    chunks.append(f"--{BOUNDARY}--\r\n".encode())
    status, body, consumed = _drive(app, chunks, {
        "content-type": f"multipart/form-data; boundary={BOUNDARY}"})
    assert status == 413 and "5 files" in body["error"]["message"], body
    assert consumed <= 7
    assert stored_files(settings) == []


def test_limits_come_from_the_environment(monkeypatch: pytest.MonkeyPatch, db: Database,
                                          db_url: str, tmp_path: Path, sim_dir: Path) -> None:
    for k, v in {"MAX_UPLOAD_FILES": "20", "MAX_NAME_CHARS": "10", "MAX_TAGS": "2",
                 "MAX_TAG_CHARS": "5", "MAX_UPLOAD_MB": "20", "DATABASE_URL": db_url,
                 "DATA_DIR": str(tmp_path / "data"), "JOB_BACKEND": "none"}.items():
        monkeypatch.setenv(k, v)
    s = Settings()
    assert (s.MAX_UPLOAD_FILES, s.MAX_NAME_CHARS, s.MAX_TAGS, s.MAX_TAG_CHARS) == (20, 10, 2, 5)
    files = folder_files(sim_dir)
    with TestClient(create_app(s, db)) as c:
        r = c.post("/api/v1/recordings", files=files, data={"name": "eleven chrs"})
        assert r.status_code == 422 and "at most 10" in r.json()["error"]["message"]
        r = c.post("/api/v1/recordings", files=files, data={"tags": "a,b,c"})
        assert r.status_code == 422 and "at most 2" in r.json()["error"]["message"]
        r = c.post("/api/v1/recordings", files=files, data={"tags": "a,sixsix"})
        assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "tags[1]"
        r = c.post("/api/v1/recordings", files=files + [
            ("files", (f"x{i}.txt", b"1")) for i in range(20)])
        assert r.status_code == 413 and "20 files" in r.json()["error"]["message"]
        assert stored_files(s) == []
        # at the limits: accepted
        r = c.post("/api/v1/recordings", files=files, data={"name": "ten chars!",
                                                            "tags": "fivec,abcde"})
        assert r.status_code == 201, r.text
        assert r.json()["name"] == "ten chars!" and r.json()["tags"] == ["abcde", "fivec"]
        # PATCH keeps the same limits (tags trimmed and de-duplicated before counting)
        rid = r.json()["id"]
        url = f"/api/v1/recordings/{rid}"
        r = c.patch(url, json={"tags": ["a", "b", "c"]})
        assert r.status_code == 422 and "at most 2" in r.json()["error"]["message"]
        r = c.patch(url, json={"tags": ["ok", "sixsix"]})
        assert r.status_code == 422 and r.json()["error"]["details"][0]["field"] == "tags[1]"
        r = c.patch(url, json={"name": "eleven chrs"})
        assert r.status_code == 422 and "at most 10" in r.json()["error"]["message"]
        r = c.patch(url, json={"tags": [" x ", "x", "yy", " "]})
        assert r.status_code == 200 and r.json()["tags"] == ["x", "yy"]
        assert c.get(url).json()["name"] == "ten chars!"


def test_nul_in_a_raw_file_name_is_refused(settings: Settings, db: Database) -> None:
    app = create_app(settings, db)
    chunks = [_part("files", b"{}", "run\x00.json"), f"--{BOUNDARY}--\r\n".encode()]
    status, body, _ = _drive(app, chunks, {
        "content-type": f"multipart/form-data; boundary={BOUNDARY}"})
    assert status == 422 and "invalid file name" in body["error"]["message"], body
    assert stored_files(settings) == []


def test_query_limits(client: TestClient) -> None:
    """Huge offsets were a 500 (SQLite: int too large); now a 422 naming the parameter."""
    for url in ("/api/v1/recordings?offset=99999999999999999999",
                "/api/v1/solutions?offset=9223372036854775808",
                "/api/v1/recordings?limit=100000", "/api/v1/recordings?sort=;drop"):
        r = client.get(url)
        assert r.status_code == 422, (url, r.text)
        assert r.json()["error"]["code"] == "validation_error"
    assert client.get("/api/v1/recordings?offset=2147483647").status_code == 200


def test_patch_name_length(client: TestClient, sim_dir: Path) -> None:
    rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    r = client.patch(f"/api/v1/recordings/{rec['id']}", json={"name": "n" * 201})
    assert r.status_code == 422 and r.json()["error"]["details"][0]["field"].endswith("name")
    r = client.patch(f"/api/v1/recordings/{rec['id']}", json={"name": "n" * 200})
    assert r.status_code == 200
