"""An S3-compatible bucket as the store (AWS S3, MinIO, Ceph RGW, Garage), through boto3.

Large files go up as multipart uploads streamed from their local file (boto3's transfer
manager: parts of ``S3_MULTIPART_MB``, never the whole file in memory); an upload that fails
is aborted, so no half-written object ever becomes visible (a multipart upload is invisible
until it is completed). Reads go through a local cache folder (``DATA_DIR/cache``): readers
(pyarrow, the fusion readers) need a seekable local file, and a host keeps what it has read.
Cached copies are checked against the object's ETag, so a rewritten object is fetched again.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from backend.storage.base import ObjectInfo, ObjectStore, StorageUnavailableError


def _unavailable(exc: BaseException, what: str) -> StorageUnavailableError:
    return StorageUnavailableError(f"object store not reachable while {what}: "
                                   f"{type(exc).__name__}: {exc}")


class S3Store(ObjectStore):
    kind = "s3"

    #: copies used within this many seconds are never pruned from the cache (a reader may be
    #: about to open one)
    CACHE_KEEP_S = 600.0

    def __init__(self, bucket: str, prefix: str, cache_dir: Path, endpoint_url: str | None,
                 region: str | None, access_key_id: str | None, secret_access_key: str | None,
                 multipart_mb: float = 8.0, timeout_s: float = 10.0, attempts: int = 3,
                 cache_mb: float = 4096.0) -> None:
        import boto3
        from boto3.s3.transfer import TransferConfig
        from botocore.config import Config

        self.bucket = bucket
        self.prefix = prefix.strip("/") + "/" if prefix.strip("/") else ""
        self.cache_dir = cache_dir
        part = max(5 * 1024 * 1024, int(multipart_mb * 1024 * 1024))  # S3's minimum part
        self.transfer = TransferConfig(multipart_threshold=part, multipart_chunksize=part,
                                       max_concurrency=2, use_threads=True)
        cfg = Config(connect_timeout=timeout_s, read_timeout=timeout_s,
                     retries={"max_attempts": attempts, "mode": "standard"},
                     s3={"addressing_style": "path"},
                     request_checksum_calculation="when_required",
                     response_checksum_validation="when_required")
        self.client: Any = boto3.session.Session().client(
            "s3", endpoint_url=endpoint_url or None, region_name=region or None,
            aws_access_key_id=access_key_id or None,
            aws_secret_access_key=secret_access_key or None, config=cfg)
        self.endpoint_url = endpoint_url
        self.cache_bytes = int(cache_mb * 1024 * 1024)
        self._cache_lock = threading.Lock()
        self._cached_since_prune = 0

    # --- helpers ---------------------------------------------------------------------------
    def _k(self, key: str) -> str:
        if not key or key.startswith("/") or ".." in key.split("/"):
            raise ValueError(f"not a store key: {key!r}")
        return self.prefix + key

    def _call(self, what: str, fn: Any, *args: Any, **kw: Any) -> Any:
        from botocore.exceptions import (
            BotoCoreError,
            ClientError,
            ConnectionError,
            EndpointConnectionError,
        )

        try:
            return fn(*args, **kw)
        except ClientError as exc:
            code = exc.response.get("Error", {}).get("Code", "")
            status = exc.response.get("ResponseMetadata", {}).get("HTTPStatusCode", 0)
            if code in ("404", "NoSuchKey", "NotFound"):
                raise FileNotFoundError(what) from exc
            if status >= 500 or code in ("SlowDown", "ServiceUnavailable", "InternalError"):
                raise _unavailable(exc, what) from exc
            raise
        except (EndpointConnectionError, ConnectionError, BotoCoreError) as exc:
            raise _unavailable(exc, what) from exc

    def ensure_bucket(self) -> bool:
        """Create the bucket when it does not exist; True when it was created."""
        from botocore.exceptions import ClientError

        try:
            self._call("checking the bucket", self.client.head_bucket, Bucket=self.bucket)
            return False
        except (FileNotFoundError, ClientError):
            pass
        try:
            self._call("creating the bucket", self.client.create_bucket, Bucket=self.bucket)
        except ClientError as exc:
            if exc.response.get("Error", {}).get("Code") not in (
                    "BucketAlreadyOwnedByYou", "BucketAlreadyExists"):
                raise
            return False
        return True

    # --- writes ----------------------------------------------------------------------------
    def put_file(self, key: str, src: Path, move: bool = False) -> None:
        from boto3.exceptions import S3UploadFailedError

        try:
            self._call(f"storing {key}", self.client.upload_file, str(src), self.bucket,
                       self._k(key), Config=self.transfer)
        except S3UploadFailedError as exc:  # the transfer manager wraps the cause
            raise _unavailable(exc, f"storing {key}") from exc
        if move:
            self._keep_in_cache(key, src)

    def _keep_in_cache(self, key: str, src: Path) -> None:
        """The file just uploaded becomes this host's cached copy (no download to read it)."""
        with contextlib.suppress(OSError, StorageUnavailableError, FileNotFoundError):
            etag = self._head(key)["ETag"]
            dst = self._cache_path(key)
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, dst)
            dst.with_name(dst.name + ".etag").write_text(etag)
            self._added_to_cache()

    def put_bytes(self, key: str, data: bytes) -> None:
        self._call(f"storing {key}", self.client.put_object, Bucket=self.bucket,
                   Key=self._k(key), Body=data)

    # --- reads -----------------------------------------------------------------------------
    def _head(self, key: str) -> dict[str, Any]:
        out: dict[str, Any] = self._call(key, self.client.head_object, Bucket=self.bucket,
                                         Key=self._k(key))
        return out

    def exists(self, key: str) -> bool:
        try:
            self._head(key)
        except FileNotFoundError:
            return False
        return True

    def _cache_path(self, key: str) -> Path:
        return self.cache_dir / key

    def local_path(self, key: str) -> Path:
        etag = self._head(key)["ETag"]
        dst = self._cache_path(key)
        tag = dst.with_name(dst.name + ".etag")
        with contextlib.suppress(OSError):
            if dst.is_file() and tag.read_text() == etag:
                os.utime(dst)  # recently used: pruned last
                return dst
        dst.parent.mkdir(parents=True, exist_ok=True)
        tmp = dst.with_name(f".{dst.name}.{uuid.uuid4().hex}.part")
        try:
            self._call(f"reading {key}", self.client.download_file, self.bucket, self._k(key),
                       str(tmp), Config=self.transfer)
            os.replace(tmp, dst)
            tag.write_text(etag)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._added_to_cache()
        return dst

    def _added_to_cache(self) -> None:
        with self._cache_lock:
            self._cached_since_prune += 1
            if self._cached_since_prune < 16:
                return
            self._cached_since_prune = 0
        with contextlib.suppress(OSError):
            self.prune_cache()

    def prune_cache(self) -> int:
        """Keep this host's cache under ``S3_CACHE_MB``: remove the least recently used copies
        (never one used in the last CACHE_KEEP_S); returns the bytes freed."""
        files = []
        for p in self.cache_dir.rglob("*"):
            if p.is_file() and not p.name.endswith((".etag", ".part")):
                with contextlib.suppress(OSError):
                    st = p.stat()
                    files.append((st.st_mtime, st.st_size, p))
        total = sum(f[1] for f in files)
        freed = 0
        cutoff = time.time() - self.CACHE_KEEP_S
        for mtime, size, p in sorted(files, key=lambda f: f[0]):
            if total - freed <= self.cache_bytes or mtime >= cutoff:
                break
            p.unlink(missing_ok=True)
            p.with_name(p.name + ".etag").unlink(missing_ok=True)
            freed += size
        return freed

    def get_bytes(self, key: str) -> bytes:
        resp = self._call(key, self.client.get_object, Bucket=self.bucket, Key=self._k(key))
        data: bytes = self._call(f"reading {key}", resp["Body"].read)
        return data

    # --- deletes and listing ---------------------------------------------------------------
    def _drop_cached(self, key: str) -> None:
        p = self._cache_path(key)
        p.unlink(missing_ok=True)
        p.with_name(p.name + ".etag").unlink(missing_ok=True)

    def delete(self, key: str) -> None:
        self._call(f"deleting {key}", self.client.delete_object, Bucket=self.bucket,
                   Key=self._k(key))
        self._drop_cached(key)

    def delete_prefix(self, prefix: str) -> int:
        keys = [o.key for o in self.iter_objects(prefix)]
        for i in range(0, len(keys), 1000):  # DeleteObjects takes at most 1000 keys
            batch = [{"Key": self._k(k)} for k in keys[i:i + 1000]]
            self._call(f"deleting {prefix}", self.client.delete_objects, Bucket=self.bucket,
                       Delete={"Objects": batch, "Quiet": True})
        for k in keys:
            self._drop_cached(k)
        return len(keys)

    def iter_objects(self, prefix: str = "") -> Iterator[ObjectInfo]:
        paginator = self.client.get_paginator("list_objects_v2")
        pages = iter(paginator.paginate(Bucket=self.bucket, Prefix=self.prefix + prefix))
        while True:  # page by page (1000 keys each), not the whole listing in memory
            page = self._call(f"listing {prefix}", next, pages, None)
            if page is None:
                return
            for o in page.get("Contents", []):
                key = o["Key"][len(self.prefix):]
                yield ObjectInfo(key, int(o["Size"]), o["LastModified"].timestamp())

    def abort_stale_uploads(self, older_than_s: float) -> int:
        cutoff = datetime.now(UTC) - timedelta(seconds=older_than_s)
        resp = self._call("listing multipart uploads", self.client.list_multipart_uploads,
                          Bucket=self.bucket, Prefix=self.prefix)
        n = 0
        for u in resp.get("Uploads", []):
            if u["Initiated"] < cutoff:
                self._call("aborting an upload", self.client.abort_multipart_upload,
                           Bucket=self.bucket, Key=u["Key"], UploadId=u["UploadId"])
                n += 1
        return n

    def describe(self) -> str:
        where = f" at {self.endpoint_url}" if self.endpoint_url else ""
        return f"bucket s3://{self.bucket}/{self.prefix}{where}"


def wait_until_reachable(store: S3Store, attempts: int, backoff_s: float) -> None:
    """A few tries to reach the bucket at start (the store may start after the service)."""
    for i in range(attempts):
        try:
            store.ensure_bucket()
            return
        except StorageUnavailableError:
            if i == attempts - 1:
                raise
            time.sleep(backoff_s * 2 ** i)
