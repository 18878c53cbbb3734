"""Content-addressed file store: DATA_DIR/blobs/ab/abcdef... (sha256 of the content).

Storage names never come from the client; original names live only in database rows.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

_SHA = re.compile(r"^[0-9a-f]{64}$")


def blob_path(blobs_dir: Path, sha256: str) -> Path:
    if not _SHA.match(sha256):
        raise ValueError(f"not a sha256 hex digest: {sha256!r}")
    return blobs_dir / sha256[:2] / sha256


def put(blobs_dir: Path, src: Path, sha256: str) -> bool:
    """Move ``src`` into the store under its hash; True when the blob was new."""
    dst = blob_path(blobs_dir, sha256)
    if dst.exists():
        src.unlink(missing_ok=True)
        return False
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{sha256}.{os.getpid()}.part")
    os.replace(src, tmp)
    os.replace(tmp, dst)  # atomic within the store's file system
    return True


def remove(blobs_dir: Path, sha256: str) -> None:
    p = blob_path(blobs_dir, sha256)
    p.unlink(missing_ok=True)
    with contextlib.suppress(OSError):
        p.parent.rmdir()
