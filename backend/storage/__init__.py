"""Where stored files live: the local data folder (the embedded default) or an S3-compatible
bucket (``STORAGE_URL=s3://bucket/prefix``). Everything that reads or writes a stored file goes
through ``get_store(settings)``; the keys are in ``backend.storage.keys``."""

from backend.storage.base import ObjectInfo, ObjectStore, StorageUnavailableError
from backend.storage.factory import get_store

__all__ = ["ObjectInfo", "ObjectStore", "StorageUnavailableError", "get_store"]
