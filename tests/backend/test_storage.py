"""The storage interface against both implementations: the local folder and an S3 bucket on
a real S3-compatible server (moto's standalone server on loopback; production uses MinIO or
AWS S3, these tests check the protocol). Uploads through the API, multipart uploads, a store
that disappears mid-upload (503, nothing visible, nothing left after the garbage collector)."""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from backend_testutil import folder_files
from conftest import s3_settings_env
from fastapi.testclient import TestClient
from s3_server import MotoServer
from sqlalchemy import func, select
from tcp_proxy import Proxy

from backend.config import Settings
from backend.db import Database
from backend.main import create_app
from backend.models import Recording, RecordingFile
from backend.storage import ObjectStore, StorageUnavailableError, get_store, keys
from backend.storage.s3 import S3Store
from backend.storage_gc import collect


@pytest.fixture(params=["local", "s3"])
def store_settings(request: pytest.FixtureRequest, settings: Settings) -> Settings:
    if request.param == "local" or settings.STORAGE_URL:
        return settings.model_copy(update={"STORAGE_URL": ""}) if request.param == "local" \
            else settings
    env = s3_settings_env(request.getfixturevalue("s3_server"))
    return settings.model_copy(update=env)


@pytest.fixture
def store(store_settings: Settings) -> ObjectStore:
    return get_store(store_settings)


def _file(tmp_path: Path, name: str, size: int, seed: int = 0) -> Path:
    p = tmp_path / name
    p.write_bytes(os.urandom(size) if seed == 0 else bytes([seed % 256]) * size)
    return p


def test_put_read_list_delete(store: ObjectStore, tmp_path: Path) -> None:
    src = _file(tmp_path, "a.bin", 1000)
    data = src.read_bytes()
    sha = hashlib.sha256(data).hexdigest()
    key = keys.blob(sha)
    assert not store.exists(key)
    with pytest.raises(FileNotFoundError):
        store.local_path(key)
    store.put_file(key, src, move=True)
    assert store.exists(key)
    assert store.local_path(key).read_bytes() == data
    assert store.get_bytes(key) == data
    store.put_bytes(keys.result("sol1", "x.parquet"), b"xyz")
    listed = {o.key: o for top in keys.TOP_LEVEL for o in store.iter_objects(top + "/")}
    assert set(listed) == {key, "results/sol1/x.parquet"}
    assert listed[key].size_bytes == 1000
    assert abs(listed[key].modified_s - time.time()) < 120
    store.delete(key)
    assert not store.exists(key)
    store.delete(key)  # deleting what is gone is no error
    assert [o.key for o in store.iter_objects("blobs/")] == []


def test_put_tree_replaces_the_prefix(store: ObjectStore, tmp_path: Path) -> None:
    for gen, names in ((1, ["a.parquet", "b.parquet"]), (2, ["b.parquet", "c.parquet"])):
        d = tmp_path / f"gen{gen}"
        d.mkdir()
        for n in names:
            (d / n).write_bytes(f"{gen}:{n}".encode())
        store.put_tree(keys.result("s1"), d)
    got = sorted(o.key for o in store.iter_objects("results/s1/"))
    assert got == ["results/s1/b.parquet", "results/s1/c.parquet"]
    # a rewritten object is read fresh (a bucket's host cache is checked against the ETag)
    assert store.local_path("results/s1/b.parquet").read_bytes() == b"2:b.parquet"
    assert store.delete_prefix(keys.result("s1")) == 2
    assert list(store.iter_objects("results/")) == []


def test_multipart_upload(s3_server: MotoServer, settings: Settings, tmp_path: Path) -> None:
    """A 12 MB file with 5 MB parts goes up as a 3-part multipart upload, byte for byte."""
    env = s3_settings_env(s3_server)
    st = get_store(settings.model_copy(update={**env, "S3_MULTIPART_MB": 5.0}))
    assert isinstance(st, S3Store)
    src = _file(tmp_path, "big.bin", 12 * 1024 * 1024)
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    st.put_file(keys.blob(sha), src)
    head = st.client.head_object(Bucket=st.bucket, Key=st.prefix + keys.blob(sha))
    assert head["ETag"].strip('"').endswith("-3")  # S3's ETag of a 3-part upload
    st._drop_cached(keys.blob(sha))
    got = st.local_path(keys.blob(sha))
    assert hashlib.sha256(got.read_bytes()).hexdigest() == sha


def test_host_cache_is_pruned(s3_server: MotoServer, settings: Settings,
                              tmp_path: Path) -> None:
    """A bucket's local copies are only a cache: beyond S3_CACHE_MB the least recently used
    go (read again from the bucket when needed)."""
    env = s3_settings_env(s3_server)
    st = get_store(settings.model_copy(update={**env, "S3_CACHE_MB": 1.0}))
    assert isinstance(st, S3Store)
    st.CACHE_KEEP_S = 0.0
    data = {f"results/s/{i}.bin": os.urandom(600 * 1024) for i in range(4)}
    for i, (k, b) in enumerate(data.items()):
        st.put_bytes(k, b)
        p = st.local_path(k)
        os.utime(p, (time.time() - 100 + i, time.time() - 100 + i))  # read in this order
    cached = [p for p in st.cache_dir.rglob("*.bin")]
    assert len(cached) == 4
    assert st.prune_cache() == 3 * 600 * 1024
    assert [p.name for p in st.cache_dir.rglob("*.bin")] == ["3.bin"]  # the newest kept
    assert st.local_path("results/s/0.bin").read_bytes() == data["results/s/0.bin"]


def test_upload_and_download_through_the_api(store_settings: Settings, db: Database,
                                             sim_dir: Path) -> None:
    with TestClient(create_app(store_settings, db)) as client:
        r = client.post("/api/v1/recordings", files=folder_files(sim_dir))
        assert r.status_code == 201, r.text
        rec = r.json()
        st = get_store(store_settings)
        blobs = sorted(o.key for o in st.iter_objects("blobs/"))
        assert blobs == sorted(keys.blob(f["sha256"]) for f in rec["files"])
        assert st.exists(keys.processed(rec["id"], "preprocessed.pkl"))
        for f in rec["files"][:3]:
            got = client.get(f"/api/v1/recordings/{rec['id']}/files/{f['name']}")
            assert got.status_code == 200
            assert got.content == (sim_dir / f["name"]).read_bytes()
        if store_settings.STORAGE_URL:  # nothing stored in the host's folder
            assert not (store_settings.DATA_DIR / "blobs").exists()
        assert client.delete(f"/api/v1/recordings/{rec['id']}").status_code == 204
        assert list(st.iter_objects("blobs/")) == []
        assert list(st.iter_objects("processed/")) == []


def test_gc_removes_only_old_unreferenced_objects(store_settings: Settings, db: Database,
                                                  sim_dir: Path, tmp_path: Path) -> None:
    with TestClient(create_app(store_settings, db)) as client:
        rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
    st = get_store(store_settings)

    def stored() -> list[str]:
        return sorted(o.key for top in keys.TOP_LEVEL for o in st.iter_objects(top + "/"))

    kept = stored()
    orphan = keys.blob("0" * 64)
    st.put_bytes(orphan, b"left by a failed upload")
    st.put_bytes(keys.result("gone", "series.parquet"), b"of a deleted solution")
    young = collect(db, store_settings, grace_s=3600)
    assert young.removed == [] and young.kept_young == 2
    rep = collect(db, store_settings, grace_s=0)
    assert sorted(rep.removed) == sorted([orphan, "results/gone/series.parquet"])
    assert stored() == kept
    assert all(k.startswith(("blobs/", f"processed/{rec['id']}/")) for k in kept)
    if not store_settings.STORAGE_URL:  # the database file beside the store is not touched
        assert (store_settings.DATA_DIR / "tmp").is_dir()


def _bucket_objects(st: S3Store) -> list[str]:
    resp = st.client.list_objects_v2(Bucket=st.bucket)
    return [o["Key"] for o in resp.get("Contents", [])]


def _multipart_uploads(st: S3Store) -> list[str]:
    return [u["Key"] for u in st.client.list_multipart_uploads(Bucket=st.bucket)
            .get("Uploads", [])]


@pytest.fixture
def proxied(s3_server: MotoServer, settings: Settings) -> Iterator[tuple[Settings, Proxy]]:
    """Settings whose store is reached through a proxy that can disappear (1 attempt, short
    timeouts: the failure is seen at once)."""
    proxy = Proxy(s3_server.port)
    env = s3_settings_env(s3_server)
    env["S3_ENDPOINT_URL"] = proxy.endpoint
    yield settings.model_copy(update={**env, "S3_MULTIPART_MB": 5.0, "S3_ATTEMPTS": 1,
                                      "S3_TIMEOUT_S": 3.0}), proxy
    proxy.close()


def test_store_down_before_an_upload_is_503(proxied: tuple[Settings, Proxy], db: Database,
                                            sim_dir: Path) -> None:
    cfg, proxy = proxied
    with TestClient(create_app(cfg, db)) as client:
        proxy.down()
        r = client.post("/api/v1/recordings", files=folder_files(sim_dir))
        assert r.status_code == 503, r.text
        assert r.json()["error"]["code"] == "storage_unavailable"
        with db.session() as s:
            assert s.scalar(select(func.count()).select_from(Recording)) == 0
        proxy.up()
        assert client.post("/api/v1/recordings", files=folder_files(sim_dir)).status_code \
            == 201


def test_store_disappears_mid_upload(proxied: tuple[Settings, Proxy], db: Database,
                                     sim_dir: Path, tmp_path: Path) -> None:
    """The store goes away while a 12 MB file is half uploaded (after the recording's other
    files were stored): 503, no rows; the files stored before and the unfinished multipart
    upload stay in the bucket (the clean-up could not reach it) until the collector runs."""
    cfg, proxy = proxied
    st = get_store(cfg)
    assert isinstance(st, S3Store)
    big = _file(tmp_path, "zz_attachment.bin", 12 * 1024 * 1024)
    files = [*folder_files(sim_dir), ("files", (big.name, big.read_bytes()))]
    with TestClient(create_app(cfg, db)) as client:
        small = sum(p.stat().st_size for p in sim_dir.iterdir() if p.is_file())
        proxy.cut_after(small + 7 * 1024 * 1024)  # inside the big file's second part
        r = client.post("/api/v1/recordings", files=files)
        assert r.status_code == 503, r.text
        assert r.json()["error"]["code"] == "storage_unavailable"
        with db.session() as s:
            assert s.scalar(select(func.count()).select_from(Recording)) == 0
            assert s.scalar(select(func.count()).select_from(RecordingFile)) == 0
        proxy.up()
        left = _bucket_objects(st)
        n_small = sum(1 for p in sim_dir.iterdir() if p.is_file())
        assert len(left) == n_small, "the files stored before the failure stay (orphans)"
        assert not any(k.endswith(hashlib.sha256(big.read_bytes()).hexdigest())
                       for k in left), "the half-uploaded file never became visible"
        assert _multipart_uploads(st), "the cut was inside the multipart upload"
        assert client.get("/api/v1/recordings").json()["total"] == 0
        rep = collect(db, cfg, grace_s=0)
        assert sorted(st.prefix + k for k in rep.removed) == sorted(left)
        assert _bucket_objects(st) == [] and _multipart_uploads(st) == []


def test_reads_while_the_store_is_down_are_503(proxied: tuple[Settings, Proxy], db: Database,
                                              sim_dir: Path) -> None:
    cfg, proxy = proxied
    with TestClient(create_app(cfg, db)) as client:
        rec = client.post("/api/v1/recordings", files=folder_files(sim_dir)).json()
        proxy.down()
        r = client.get(f"/api/v1/recordings/{rec['id']}/files/run.json")
        assert r.status_code == 503, r.text
        assert r.json()["error"]["code"] == "storage_unavailable"
        assert r.headers["Retry-After"]
        proxy.up()
        assert client.get(f"/api/v1/recordings/{rec['id']}/files/run.json").status_code == 200


def test_storage_url_is_validated() -> None:
    with pytest.raises(ValueError, match="STORAGE_URL"):
        Settings(STORAGE_URL="http://bucket")
    with pytest.raises(ValueError, match="names no bucket"):
        Settings(STORAGE_URL="s3:///prefix")
    # an OSError, so the upload path's I/O error handling (503) applies
    assert issubclass(StorageUnavailableError, OSError)
