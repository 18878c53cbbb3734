"""The store the settings name: ``STORAGE_URL`` empty = the local data folder."""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

from backend.storage.base import ObjectStore

_lock = threading.Lock()
_stores: OrderedDict[tuple[Any, ...], ObjectStore] = OrderedDict()
MAX_STORES = 8  # a service has one configuration; tests make many (a bucket each)


def parse_storage_url(url: str) -> tuple[str, str]:
    """``s3://bucket/prefix`` -> (bucket, prefix); ValueError naming what is wrong."""
    if not url.startswith("s3://"):
        raise ValueError(f"STORAGE_URL: {url!r} is not s3://<bucket>[/<prefix>] (leave it "
                         "empty for the local data folder)")
    bucket, _, prefix = url[len("s3://"):].partition("/")
    if not bucket:
        raise ValueError(f"STORAGE_URL: {url!r} names no bucket")
    return bucket, prefix.strip("/")


def get_store(settings: Any) -> ObjectStore:
    """One store per configuration and process (the S3 client is thread-safe and reused)."""
    key = (settings.STORAGE_URL, str(settings.DATA_DIR), settings.S3_ENDPOINT_URL,
           settings.S3_REGION, settings.S3_ACCESS_KEY_ID, settings.S3_SECRET_ACCESS_KEY,
           settings.S3_MULTIPART_MB, settings.S3_CACHE_MB)
    with _lock:
        store = _stores.get(key)
        if store is None:
            store = _make(settings)
            _stores[key] = store
            while len(_stores) > MAX_STORES:
                _stores.popitem(last=False)
        _stores.move_to_end(key)
        return store


def _make(settings: Any) -> ObjectStore:
    if not settings.STORAGE_URL:
        from backend.storage.local import LocalStore

        return LocalStore(settings.DATA_DIR)
    from backend.storage.s3 import S3Store

    bucket, prefix = parse_storage_url(settings.STORAGE_URL)
    return S3Store(bucket, prefix, settings.DATA_DIR / "cache", settings.S3_ENDPOINT_URL,
                   settings.S3_REGION, settings.S3_ACCESS_KEY_ID,
                   settings.S3_SECRET_ACCESS_KEY, settings.S3_MULTIPART_MB,
                   settings.S3_TIMEOUT_S, settings.S3_ATTEMPTS, settings.S3_CACHE_MB)
