"""Content-addressed files: key blobs/ab/abcdef... (sha256 of the content) in the store
(backend.storage: DATA_DIR/blobs/... locally, or the same keys in a bucket).

Storage names never come from the client; original names live only in database rows.
"""

from __future__ import annotations

from pathlib import Path

from backend.storage import ObjectStore, keys


def blob_path(blobs_dir: Path, sha256: str) -> Path:
    """Where the local folder keeps a blob (DATA_DIR/blobs/ab/<sha256>)."""
    return blobs_dir.parent / keys.blob(sha256)


def put(store: ObjectStore, src: Path, sha256: str) -> bool:
    """Move ``src`` into the store under its hash; True when the blob was new."""
    key = keys.blob(sha256)
    if store.exists(key):
        src.unlink(missing_ok=True)
        return False
    store.put_file(key, src, move=True)
    return True


def remove(store: ObjectStore, sha256: str) -> None:
    store.delete(keys.blob(sha256))


def local_path(store: ObjectStore, sha256: str) -> Path:
    """A local file with the blob's content (FileNotFoundError when it is not stored)."""
    return store.local_path(keys.blob(sha256))
